//! CSV writer. Floats use Rust's shortest round-trip formatting (deterministic, and exactly
//! the value written to Parquet); missing values are empty cells.

use super::{ColumnData, Table};

pub(crate) fn to_bytes(table: &Table) -> Vec<u8> {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    w.write_record(table.columns.iter().map(|c| c.name.as_str()))
        .expect("writing to memory cannot fail");
    let mut record: Vec<String> = Vec::with_capacity(table.columns.len());
    for row in 0..table.rows() {
        record.clear();
        for c in &table.columns {
            record.push(match &c.data {
                ColumnData::Text(v) => v[row].clone(),
                ColumnData::Int(v) => v[row].to_string(),
                ColumnData::Float(v) => v[row].map_or_else(String::new, |x| x.to_string()),
            });
        }
        w.write_record(&record)
            .expect("writing to memory cannot fail");
    }
    w.into_inner().expect("flushing memory cannot fail")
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
