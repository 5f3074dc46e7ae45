//! CSV writer. Floats use Rust's shortest round-trip formatting (deterministic, and exactly
//! the value written to Parquet); missing values are empty cells.

use super::{Cell, Cells, Table};

pub(crate) fn to_bytes(table: &Table) -> Vec<u8> {
    let mut bytes = Vec::new();
    write(&mut bytes, table).expect("writing to memory cannot fail");
    bytes
}

/// Writes `table` as CSV into `out`, a row at a time (nothing of the table is copied).
pub(crate) fn write(out: impl std::io::Write, table: &dyn Cells) -> std::io::Result<()> {
    let mut w = csv::WriterBuilder::new().from_writer(out);
    w.write_record(table.names())?;
    let columns = table.names().len();
    let mut record: Vec<String> = Vec::with_capacity(columns);
    for row in 0..table.rows() {
        record.clear();
        for c in 0..columns {
            record.push(match table.cell(row, c) {
                Cell::Text(v) => v.to_string(),
                Cell::Int(v) => v.to_string(),
                Cell::Float(v) => v.map_or_else(String::new, |x| x.to_string()),
            });
        }
        w.write_record(&record)?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::super::{ColumnData, Table};

    #[test]
    fn writes_header_values_and_empty_missing() {
        let mut t = Table::default();
        t.push("arm", ColumnData::Text(vec!["a,b".into(), "c".into()]));
        t.push("x", ColumnData::Float(vec![Some(0.1), None]));
        t.push("n", ColumnData::Int(vec![3, 4]));
        let s = String::from_utf8(super::to_bytes(&t)).unwrap();
        assert_eq!(s, "arm,x,n\n\"a,b\",0.1,3\nc,,4\n");
    }
}
