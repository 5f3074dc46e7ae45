//! Output tables: one in-memory [`Table`] per file, written as CSV, Parquet or Markdown by the
//! writers beside it, so that every format carries the same columns and values. The schemas
//! of the run tables (patients, summary, traces) are defined once, in [`schema`].

pub mod csv_out;
pub mod markdown;
pub mod parquet;
pub mod schema;

/// A column's values; `None` in a float column is an empty CSV cell and a Parquet null.
#[derive(Clone, Debug, PartialEq)]
pub enum ColumnData {
    Text(Vec<String>),
    Int(Vec<i64>),
    Float(Vec<Option<f64>>),
}

impl ColumnData {
    pub fn len(&self) -> usize {
        match self {
            ColumnData::Text(v) => v.len(),
            ColumnData::Int(v) => v.len(),
            ColumnData::Float(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    pub name: String,
    pub data: ColumnData,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    pub columns: Vec<Column>,
}

impl Table {
    pub fn push(&mut self, name: &str, data: ColumnData) {
        debug_assert!(
            self.columns
                .first()
                .is_none_or(|c| c.data.len() == data.len())
        );
        self.columns.push(Column {
            name: name.to_string(),
            data,
        });
    }

    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.data.len())
    }

    pub fn column(&self, name: &str) -> Option<&ColumnData> {
        self.columns
            .iter()
            .find(|c| c.name == name)
            .map(|c| &c.data)
    }
}
