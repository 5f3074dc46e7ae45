//! Output tables: one in-memory [`Table`] per file, written as CSV, Parquet or Markdown by the
//! writers beside it, so that every format carries the same columns and values. The schemas
//! of the run tables (patients, summary, traces) are defined once, in [`schema`]. A table too
//! large to copy (a run's patients: one row per result) is written from its source rows
//! through [`Cells`] instead, by the same writers, so both routes give the same bytes.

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

/// One value of a table, borrowed from wherever the table's rows live.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell<'a> {
    Text(&'a str),
    Int(i64),
    Float(Option<f64>),
}

/// What a column holds (every cell of a column is of its kind).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Text,
    Int,
    Float,
}

/// A table read cell by cell: what the CSV and Parquet writers take. [`Table`] is one; a
/// run's patients table is another that reads each cell from its result
/// ([`schema::Patients`]): CSV is written without a copy, Parquet through the one DataFrame
/// its encoder needs.
pub trait Cells {
    fn names(&self) -> Vec<&str>;
    fn kinds(&self) -> Vec<Kind>;
    fn rows(&self) -> usize;
    fn cell(&self, row: usize, column: usize) -> Cell<'_>;
}

impl Cells for Table {
    fn names(&self) -> Vec<&str> {
        self.columns.iter().map(|c| c.name.as_str()).collect()
    }
    fn kinds(&self) -> Vec<Kind> {
        self.columns
            .iter()
            .map(|c| match c.data {
                ColumnData::Text(_) => Kind::Text,
                ColumnData::Int(_) => Kind::Int,
                ColumnData::Float(_) => Kind::Float,
            })
            .collect()
    }
    fn rows(&self) -> usize {
        Table::rows(self)
    }
    fn cell(&self, row: usize, column: usize) -> Cell<'_> {
        match &self.columns[column].data {
            ColumnData::Text(v) => Cell::Text(&v[row]),
            ColumnData::Int(v) => Cell::Int(v[row]),
            ColumnData::Float(v) => Cell::Float(v[row]),
        }
    }
}
