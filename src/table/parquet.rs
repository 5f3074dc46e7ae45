//! Parquet writer through polars (eager DataFrame only). Text columns are UTF-8 strings,
//! integers Int64, floats Float64 with nulls for missing values; Snappy compression, which
//! every Parquet reader supports.

use super::{ColumnData, Table};
use polars::prelude::*;

pub fn to_bytes(table: &Table) -> PolarsResult<Vec<u8>> {
    let columns: Vec<Column> = table
        .columns
        .iter()
        .map(|c| {
            let name: PlSmallStr = c.name.as_str().into();
            match &c.data {
                ColumnData::Text(v) => Column::new(name, v.as_slice()),
                ColumnData::Int(v) => Column::new(name, v.as_slice()),
                ColumnData::Float(v) => Column::new(name, v.as_slice()),
            }
        })
        .collect();
    let mut df = DataFrame::new(table.rows(), columns)?;
    let mut buf = Vec::new();
    ParquetWriter::new(&mut buf)
        .with_compression(ParquetCompression::Snappy)
        .finish(&mut df)?;
    Ok(buf)
}
