//! Parquet writer through polars (eager DataFrame only). Text columns are UTF-8 strings,
//! integers Int64, floats Float64 with nulls for missing values; Snappy compression, which
//! every Parquet reader supports. The Arrow schema embedded in the file (which pyarrow and
//! pandas use to restore types) is written at polars' oldest compatibility level: text as
//! `large_string`, not the newer `string_view`, which pyarrow cannot filter on and pyarrow 14
//! cannot open at all.

use super::{Cell, Cells, Kind, Table};
use polars::prelude::*;

pub(crate) fn to_bytes(table: &Table) -> PolarsResult<Vec<u8>> {
    let mut buf = Vec::new();
    write(&mut buf, table)?;
    Ok(buf)
}

/// Writes `table` as Parquet into `out`. The table is copied once, into the DataFrame the
/// encoder needs, a column at a time from its cells.
pub(crate) fn write(out: impl std::io::Write, table: &dyn Cells) -> PolarsResult<()> {
    let mut df = frame(table)?;
    writer(out, &df).finish(&mut df)?;
    Ok(())
}

/// The table as a one-chunk DataFrame.
pub(crate) fn frame(table: &dyn Cells) -> PolarsResult<DataFrame> {
    let rows = table.rows();
    let columns: Vec<Column> = table
        .names()
        .into_iter()
        .zip(table.kinds())
        .enumerate()
        .map(|(c, (name, kind))| {
            let name: PlSmallStr = name.into();
            match kind {
                Kind::Text => {
                    let v: Vec<&str> = (0..rows)
                        .map(|r| match table.cell(r, c) {
                            Cell::Text(s) => s,
                            other => unreachable!("a text column holds {other:?}"),
                        })
                        .collect();
                    Column::new(name, v)
                }
                Kind::Int => {
                    let v: Vec<i64> = (0..rows)
                        .map(|r| match table.cell(r, c) {
                            Cell::Int(x) => x,
                            other => unreachable!("an integer column holds {other:?}"),
                        })
                        .collect();
                    Column::new(name, v)
                }
                Kind::Float => {
                    let v: Vec<Option<f64>> = (0..rows)
                        .map(|r| match table.cell(r, c) {
                            Cell::Float(x) => x,
                            other => unreachable!("a float column holds {other:?}"),
                        })
                        .collect();
                    Column::new(name, v)
                }
            }
        })
        .collect();
    DataFrame::new(rows, columns)
}

/// Our Parquet writer's settings for tables shaped like `df`: Snappy, and the Arrow schema at
/// the oldest compatibility level (module header). Shared by [`to_bytes`] and the streamed
/// traces table (`run::traces_file`), so that both write the same bytes.
pub fn writer<W: std::io::Write>(w: W, df: &DataFrame) -> ParquetWriter<W> {
    let arrow = df.schema().to_arrow(CompatLevel::oldest());
    let schema = polars_parquet::arrow::write::schema_to_metadata_key(&arrow);
    ParquetWriter::new(w)
        .with_compression(ParquetCompression::Snappy)
        .with_key_value_metadata(Some(polars::io::parquet::write::KeyValueMetadata::Static(
            vec![schema],
        )))
}

/// A Parquet table read whole, with column access whose errors name the file and column
/// (shared by every reader of our own outputs: compare, plot, the detector's datasets).
pub struct ParquetFile {
    path: std::path::PathBuf,
    df: DataFrame,
}

impl ParquetFile {
    /// Reads `path`; `hint` is appended to a missing-file message (e.g. how to make the file).
    pub fn read(path: &std::path::Path, hint: &str) -> Result<Self, crate::error::InputError> {
        use crate::error::InputError;
        let df = ParquetReader::new(open(path, hint)?)
            .finish()
            .map_err(|e| InputError::new(path, "(parquet)", format!("not a Parquet file: {e}")))?;
        Ok(ParquetFile {
            path: path.to_path_buf(),
            df,
        })
    }

    fn column(&self, name: &str) -> Result<&Column, crate::error::InputError> {
        self.df
            .column(name)
            .map_err(|_| crate::error::InputError::new(&self.path, name, "column is missing"))
    }

    /// A text column (nulls as empty strings).
    pub fn text(&self, name: &str) -> Result<Vec<String>, crate::error::InputError> {
        let s = self
            .column(name)?
            .str()
            .map_err(|_| crate::error::InputError::new(&self.path, name, "column is not text"))?;
        Ok(s.iter().map(|v| v.unwrap_or("").to_string()).collect())
    }

    /// A numeric column as f64 (`None` for nulls and non-finite values).
    pub fn numbers(&self, name: &str) -> Result<Vec<Option<f64>>, crate::error::InputError> {
        let bad = || crate::error::InputError::new(&self.path, name, "column is not numeric");
        let c = self
            .column(name)?
            .cast(&DataType::Float64)
            .map_err(|_| bad())?;
        Ok(c.f64()
            .map_err(|_| bad())?
            .iter()
            .map(|v| v.filter(|x| x.is_finite()))
            .collect())
    }

    /// A numeric column that must be complete and finite.
    pub fn complete_numbers(&self, name: &str) -> Result<Vec<f64>, crate::error::InputError> {
        self.numbers(name)?
            .into_iter()
            .map(|v| {
                v.ok_or_else(|| {
                    crate::error::InputError::new(&self.path, name, "missing or non-finite value")
                })
            })
            .collect()
    }
}

/// A Parquet file read in parts: its metadata parsed once, then any columns of any run of
/// rows (only the row groups that hold them are decoded), each as a [`ParquetFile`].
pub(crate) struct ParquetParts {
    path: std::path::PathBuf,
    metadata: polars::io::parquet::metadata::FileMetadataRef,
    columns: Vec<String>,
}

impl ParquetParts {
    /// Opens `path`; `hint` is appended to a missing-file message.
    pub fn open(path: &std::path::Path, hint: &str) -> Result<Self, crate::error::InputError> {
        use crate::error::InputError;
        let bad =
            |e: PolarsError| InputError::new(path, "(parquet)", format!("not a Parquet file: {e}"));
        let mut reader = ParquetReader::new(open(path, hint)?);
        let metadata = reader.get_metadata().map_err(bad)?.clone();
        let columns = reader
            .schema()
            .map_err(bad)?
            .iter_names()
            .map(|n| n.to_string())
            .collect();
        Ok(ParquetParts {
            path: path.to_path_buf(),
            metadata,
            columns,
        })
    }

    /// The rows of each row group, in file order.
    pub fn row_groups(&self) -> Vec<usize> {
        self.metadata
            .row_groups
            .iter()
            .map(|g| g.num_rows())
            .collect()
    }

    pub fn has_column(&self, name: &str) -> bool {
        self.columns.iter().any(|c| c == name)
    }

    /// Columns `columns` (those the file has) of rows `offset..offset + len`.
    pub fn rows(
        &self,
        columns: &[&str],
        offset: usize,
        len: usize,
    ) -> Result<ParquetFile, crate::error::InputError> {
        let wanted: Vec<String> = columns
            .iter()
            .filter(|c| self.has_column(c))
            .map(|c| c.to_string())
            .collect();
        let mut reader = ParquetReader::new(open(&self.path, "")?);
        reader.set_metadata(self.metadata.clone());
        let df = reader
            .with_columns(Some(wanted))
            .with_slice(Some((offset, len)))
            .read_parallel(ParallelStrategy::RowGroups)
            .finish()
            .map_err(|e| {
                crate::error::InputError::new(&self.path, "(parquet)", format!("cannot read: {e}"))
            })?;
        Ok(ParquetFile {
            path: self.path.clone(),
            df,
        })
    }
}

/// `path` opened for reading, or an error naming it (`hint` appended).
fn open(path: &std::path::Path, hint: &str) -> Result<std::fs::File, crate::error::InputError> {
    use crate::error::InputError;
    if let Some(why) =
        crate::input_file::why_not_readable(path, crate::input_file::Accept::RegularFile)
    {
        return Err(InputError::new(path, "(file)", format!("{why}{hint}")));
    }
    std::fs::File::open(path)
        .map_err(|e| InputError::new(path, "(file)", format!("cannot read: {e}{hint}")))
}
