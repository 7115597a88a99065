//! Plain tables (cycle statistics, torque envelopes, group tables) written as Parquet, CSV and
//! Markdown.
//!
//! A [`Table`] is a list of equally long named columns, each text, integer or 64-bit float.
//! Units live in the column names (`cycle_time_s`, `tau_max_nm`, `push_percent`), so a CSV or
//! Parquet reader needs nothing else to know them. Missing numbers are NaN in memory and in
//! Parquet, and empty cells in CSV and Markdown.
//!
//! * Parquet (polars, zstd): one column per table column (Utf8, Int64, Float64), with the
//!   file-level key-value metadata `propel.format` = `"propel-table/1"`, `propel.title` and any
//!   extra pairs given in [`Table::meta`]. [`Table::read_parquet`] reads such files back (any
//!   Parquet file with only those column types, in fact).
//! * CSV: a header row, comma-separated, LF line ends; text cells holding a comma, a quote or a
//!   line break are quoted (`"` doubled inside); floats are written in Rust's shortest
//!   round-trip form (`0.1`, `1e-7`), so reading the CSV back gives the same numbers.
//! * Markdown: a GitHub pipe table, floats rounded to a chosen number of decimals, `|` in text
//!   escaped.

use polars::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// Format tag in the Parquet metadata of a table file.
pub const TABLE_FORMAT_TAG: &str = "propel-table/1";

/// Values of one column.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnData {
    Text(Vec<String>),
    Int(Vec<i64>),
    /// NaN = missing.
    Float(Vec<f64>),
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

/// One named column; the unit is part of the name (`cycle_time_s`).
#[derive(Debug, Clone, PartialEq)]
pub struct TableColumn {
    pub name: String,
    pub data: ColumnData,
}

/// Errors of table I/O, with the path.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    #[error("{path}: {source}")]
    Polars { path: String, source: PolarsError },
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{0}")]
    Shape(String),
}

/// A plain table: equally long named columns.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// A short title (Markdown heading, Parquet `propel.title`).
    pub title: String,
    pub columns: Vec<TableColumn>,
    /// Extra Parquet key-value metadata (written with a `propel.` prefix added when missing).
    pub meta: BTreeMap<String, String>,
}

impl Table {
    pub fn new(title: impl Into<String>) -> Table {
        Table { title: title.into(), columns: Vec::new(), meta: BTreeMap::new() }
    }

    /// Number of rows (that of the first column; 0 without columns).
    pub fn n_rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.data.len())
    }

    fn push(&mut self, name: &str, data: ColumnData) -> Result<(), TableError> {
        if !self.columns.is_empty() && data.len() != self.n_rows() {
            return Err(TableError::Shape(format!(
                "table {:?}: column {name:?} has {} rows, the others {}",
                self.title,
                data.len(),
                self.n_rows()
            )));
        }
        if self.columns.iter().any(|c| c.name == name) {
            return Err(TableError::Shape(format!("table {:?}: column {name:?} appears twice", self.title)));
        }
        self.columns.push(TableColumn { name: name.to_string(), data });
        Ok(())
    }

    /// Adds a text column; it must have as many rows as the columns before it.
    pub fn add_text(&mut self, name: &str, v: Vec<String>) -> Result<(), TableError> {
        self.push(name, ColumnData::Text(v))
    }
    /// Adds an integer column.
    pub fn add_int(&mut self, name: &str, v: Vec<i64>) -> Result<(), TableError> {
        self.push(name, ColumnData::Int(v))
    }
    /// Adds a float column (NaN = missing); the unit belongs in `name`.
    pub fn add_float(&mut self, name: &str, v: Vec<f64>) -> Result<(), TableError> {
        self.push(name, ColumnData::Float(v))
    }

    pub fn column(&self, name: &str) -> Option<&ColumnData> {
        self.columns.iter().find(|c| c.name == name).map(|c| &c.data)
    }
    /// A float column by name (an integer column is converted).
    pub fn floats(&self, name: &str) -> Option<Vec<f64>> {
        match self.column(name)? {
            ColumnData::Float(v) => Some(v.clone()),
            ColumnData::Int(v) => Some(v.iter().map(|&x| x as f64).collect()),
            ColumnData::Text(_) => None,
        }
    }
    /// Value of float column `col` in the first row whose text column `key_col` equals `key`
    /// (NaN when either is missing): a keyed lookup, e.g. `t.cell("joint", "elbow_flex_r",
    /// "mean_tau_min_nm")`.
    pub fn cell(&self, key_col: &str, key: &str, col: &str) -> f64 {
        let row = self.texts(key_col).and_then(|v| v.iter().position(|x| x == key));
        row.and_then(|r| self.floats(col).and_then(|v| v.get(r).copied())).unwrap_or(f64::NAN)
    }

    /// A text column by name.
    pub fn texts(&self, name: &str) -> Option<&[String]> {
        match self.column(name)? {
            ColumnData::Text(v) => Some(v),
            _ => None,
        }
    }
    /// Column names, in order.
    pub fn names(&self) -> Vec<&str> {
        self.columns.iter().map(|c| c.name.as_str()).collect()
    }

    /// The table as CSV text (see the module docs).
    pub fn to_csv(&self) -> String {
        let mut s = String::new();
        let header: Vec<String> = self.columns.iter().map(|c| csv_text(&c.name)).collect();
        s.push_str(&header.join(","));
        s.push('\n');
        for r in 0..self.n_rows() {
            let row: Vec<String> = self
                .columns
                .iter()
                .map(|c| match &c.data {
                    ColumnData::Text(v) => v.get(r).map_or(String::new(), |t| csv_text(t)),
                    ColumnData::Int(v) => v.get(r).map_or(String::new(), |x| x.to_string()),
                    ColumnData::Float(v) => {
                        v.get(r).filter(|x| !x.is_nan()).map_or(String::new(), |x| format!("{x:?}"))
                    }
                })
                .collect();
            s.push_str(&row.join(","));
            s.push('\n');
        }
        s
    }

    /// The table as a Markdown pipe table under a `### title` heading (none when the title is
    /// empty), floats with `decimals` decimals.
    pub fn to_markdown(&self, decimals: usize) -> String {
        let mut s = String::new();
        if !self.title.is_empty() {
            s.push_str(&format!("### {}\n\n", self.title));
        }
        let cell = |t: &str| t.replace('|', "\\|").replace('\n', " ");
        let header: Vec<String> = self.columns.iter().map(|c| cell(&c.name)).collect();
        s.push_str(&format!("| {} |\n", header.join(" | ")));
        let rule: Vec<&str> =
            self.columns.iter().map(|c| if matches!(c.data, ColumnData::Text(_)) { "---" } else { "---:" }).collect();
        s.push_str(&format!("|{}|\n", rule.join("|")));
        for r in 0..self.n_rows() {
            let row: Vec<String> = self
                .columns
                .iter()
                .map(|c| match &c.data {
                    ColumnData::Text(v) => v.get(r).map_or(String::new(), |t| cell(t)),
                    ColumnData::Int(v) => v.get(r).map_or(String::new(), |x| x.to_string()),
                    ColumnData::Float(v) => {
                        v.get(r).filter(|x| x.is_finite()).map_or(String::new(), |x| format!("{x:.decimals$}"))
                    }
                })
                .collect();
            s.push_str(&format!("| {} |\n", row.join(" | ")));
        }
        s
    }

    /// The polars frame of the table (no metadata).
    pub fn to_dataframe(&self) -> PolarsResult<DataFrame> {
        let cols: Vec<Column> = self
            .columns
            .iter()
            .map(|c| match &c.data {
                ColumnData::Text(v) => Column::new(c.name.as_str().into(), v.as_slice()),
                ColumnData::Int(v) => Column::new(c.name.as_str().into(), v.as_slice()),
                ColumnData::Float(v) => Column::new(c.name.as_str().into(), v.as_slice()),
            })
            .collect();
        DataFrame::new(self.n_rows(), cols)
    }

    /// Writes the table as zstd Parquet with its metadata. Not atomic by itself: write to a
    /// temporary path (stage [`crate::stages::Outputs`], [`crate::atomic::write_with`]).
    pub fn write_parquet(&self, path: &Path) -> Result<(), TableError> {
        let p = path.display().to_string();
        let mut df = self.to_dataframe().map_err(|source| TableError::Polars { path: p.clone(), source })?;
        let mut kv = vec![
            ("propel.format".to_string(), TABLE_FORMAT_TAG.to_string()),
            ("propel.title".to_string(), self.title.clone()),
        ];
        for (k, v) in &self.meta {
            let k = if k.starts_with("propel.") { k.clone() } else { format!("propel.{k}") };
            kv.push((k, v.clone()));
        }
        let file = std::fs::File::create(path).map_err(|source| TableError::Io { path: p.clone(), source })?;
        ParquetWriter::new(file)
            .with_compression(ParquetCompression::Zstd(None))
            .with_key_value_metadata(Some(KeyValueMetadata::from_static(kv)))
            .finish(&mut df)
            .map_err(|source| TableError::Polars { path: p, source })?;
        Ok(())
    }

    /// Reads a Parquet file of text, integer and float columns (e.g. one written by
    /// [`Table::write_parquet`]); the title and metadata come from its `propel.*` pairs.
    /// Nulls read as NaN (floats), 0 (integers) or "" (text); other column types are an error.
    pub fn read_parquet(path: &Path) -> Result<Table, TableError> {
        let p = path.display().to_string();
        let kv = crate::parquet_io::read_metadata(path).map_err(|e| TableError::Shape(e.to_string()))?;
        let file = std::fs::File::open(path).map_err(|source| TableError::Io { path: p.clone(), source })?;
        let df = ParquetReader::new(file).finish().map_err(|source| TableError::Polars { path: p.clone(), source })?;
        let mut t = Table::new(kv.get("propel.title").cloned().unwrap_or_default());
        for (k, v) in kv {
            if k != "propel.format" && k != "propel.title" {
                t.meta.insert(k, v);
            }
        }
        for c in df.columns() {
            let name = c.name().to_string();
            let pe = |source| TableError::Polars { path: p.clone(), source };
            let data = match c.dtype() {
                DataType::Float64 => {
                    ColumnData::Float(c.f64().map_err(pe)?.iter().map(|v| v.unwrap_or(f64::NAN)).collect())
                }
                DataType::Int64 => ColumnData::Int(c.i64().map_err(pe)?.iter().map(|v| v.unwrap_or(0)).collect()),
                DataType::String => {
                    ColumnData::Text(c.str().map_err(pe)?.iter().map(|v| v.unwrap_or("").to_string()).collect())
                }
                other => {
                    return Err(TableError::Shape(format!(
                        "{p}: column {name:?} has type {other}, not text/int/float"
                    )));
                }
            };
            t.columns.push(TableColumn { name, data });
        }
        Ok(t)
    }

    /// Writes `<stem>.parquet`, `<stem>.csv` and, when `markdown` is given (decimals),
    /// `<stem>.md` next to each other, each atomically (temporary file + rename).
    pub fn write_all(&self, stem: &Path, markdown: Option<usize>) -> Result<Vec<std::path::PathBuf>, TableError> {
        let with = |ext: &str| {
            let mut s = stem.as_os_str().to_owned();
            s.push(ext);
            std::path::PathBuf::from(s)
        };
        let io = |path: &Path, e: std::io::Error| TableError::Io { path: path.display().to_string(), source: e };
        let pq = with(".parquet");
        crate::atomic::write_with(&pq, |tmp| self.write_parquet(tmp)).map_err(|e| match e {
            crate::atomic::AtomicError::Io(e) => io(&pq, e),
            crate::atomic::AtomicError::Inner(e) => e,
        })?;
        let csv = with(".csv");
        crate::atomic::write_bytes(&csv, self.to_csv().as_bytes()).map_err(|e| io(&csv, e))?;
        let mut out = vec![pq, csv];
        if let Some(d) = markdown {
            let md = with(".md");
            crate::atomic::write_bytes(&md, self.to_markdown(d).as_bytes()).map_err(|e| io(&md, e))?;
            out.push(md);
        }
        Ok(out)
    }
}

/// A CSV cell: quoted when it holds a comma, a quote or a line break.
fn csv_text(t: &str) -> String {
    if t.contains([',', '"', '\n', '\r']) { format!("\"{}\"", t.replace('"', "\"\"")) } else { t.to_string() }
}

/// `m ± s` with `d` decimals (`m` alone without a finite SD, `–` without a finite mean): the one
/// mean ± SD format of every table and page.
pub fn fmt_pm(m: f64, s: f64, d: usize) -> String {
    match (m.is_finite(), s.is_finite()) {
        (true, true) => format!("{m:.d$} ± {s:.d$}"),
        (true, false) => format!("{m:.d$}"),
        _ => "–".into(),
    }
}

/// Mean and sample standard deviation of the finite values ([`crate::stats::mean_sd`]).
pub use crate::stats::mean_sd;

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Table {
        let mut t = Table::new("demo");
        t.add_text("trial", vec!["a".into(), "b,c".into(), "say \"hi\"|x".into()]).unwrap();
        t.add_int("index", vec![0, 1, 2]).unwrap();
        t.add_float("cycle_time_s", vec![0.9, f64::NAN, 1e-7]).unwrap();
        t
    }

    #[test]
    fn csv_quotes_and_round_trips_floats() {
        let csv = sample().to_csv();
        let want = "trial,index,cycle_time_s\na,0,0.9\n\"b,c\",1,\n\"say \"\"hi\"\"|x\",2,1e-7\n";
        assert_eq!(csv, want);
        assert_eq!("1e-7".parse::<f64>().unwrap(), 1e-7);
    }

    #[test]
    fn markdown_layout() {
        let md = sample().to_markdown(2);
        let want = "### demo\n\n| trial | index | cycle_time_s |\n|---|---:|---:|\n| a | 0 | 0.90 |\n| b,c | 1 |  |\n\
                    | say \"hi\"\\|x | 2 | 0.00 |\n";
        assert_eq!(md, want);
    }

    #[test]
    fn shape_errors() {
        let mut t = sample();
        assert!(t.add_float("x", vec![1.0]).is_err());
        assert!(t.add_int("index", vec![1, 2, 3]).is_err());
        assert_eq!(Table::new("e").n_rows(), 0);
    }

    #[test]
    fn parquet_round_trip() {
        let dir = std::env::temp_dir().join(format!("propel-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut t = sample();
        t.meta.insert("subject".into(), "S01".into());
        let files = t.write_all(&dir.join("t"), Some(3)).unwrap();
        assert_eq!(files.len(), 3);
        let back = Table::read_parquet(&dir.join("t.parquet")).unwrap();
        assert_eq!(back.title, "demo");
        assert_eq!(back.meta.get("propel.subject").map(String::as_str), Some("S01"));
        assert_eq!(back.names(), vec!["trial", "index", "cycle_time_s"]);
        assert_eq!(back.texts("trial").unwrap(), t.texts("trial").unwrap());
        let f = back.floats("cycle_time_s").unwrap();
        assert!(f[0] == 0.9 && f[1].is_nan() && f[2] == 1e-7);
        assert_eq!(back.floats("index").unwrap(), vec![0.0, 1.0, 2.0]);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn mean_and_sample_sd() {
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, sample variance 32 / 7.
        let (m, s) = mean_sd(&[2.0, 4.0, 4.0, f64::NAN, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert!((m - 5.0).abs() < 1e-12 && (s - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        let (m, s) = mean_sd(&[3.0]);
        assert!(m == 3.0 && s.is_nan());
        assert!(mean_sd(&[]).0.is_nan());
    }
}
