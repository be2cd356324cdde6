//! CSV data with a header, columns selected by name. Every error names the file, the line
//! and the column.

use crate::datasets::Dataset;
use crate::error::{Error, Result};
use std::path::Path;

/// A numeric table read from CSV: column names and row-major values.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Table {
    /// Where it was read from (for error messages).
    pub source: String,
    /// Column names, in file order.
    pub names: Vec<String>,
    /// Values, row-major, `names.len()` per row.
    pub data: Vec<f64>,
}

impl Table {
    /// Reads a CSV file with a header line. Every cell must parse as a finite number and
    /// every row must have as many cells as the header.
    pub fn from_csv_path(path: impl AsRef<Path>) -> Result<Table> {
        let path = path.as_ref();
        let file = std::fs::File::open(path)
            .map_err(|e| Error::Io { path: path.display().to_string(), reason: e.to_string() })?;
        Table::from_reader(std::io::BufReader::new(file), &path.display().to_string())
    }

    /// Reads CSV text from any reader; `source` names it in error messages.
    ///
    /// ```
    /// let t = lwl::Table::from_reader("a,b\n1,2\n3,4\n".as_bytes(), "inline").unwrap();
    /// assert_eq!(t.rows(), 2);
    /// assert_eq!(t.select(&["b"]).unwrap(), vec![2.0, 4.0]);
    /// let bad = lwl::Table::from_reader("a,b\n1,x\n".as_bytes(), "inline").unwrap_err();
    /// assert!(bad.to_string().contains("line 2, column b"));
    /// ```
    pub fn from_reader(reader: impl std::io::Read, source: &str) -> Result<Table> {
        let err = |line: usize, column: &str, reason: String| Error::DataFile {
            path: source.to_owned(),
            line,
            column: column.to_owned(),
            reason,
        };
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(reader);
        let names: Vec<String> = rdr
            .headers()
            .map_err(|e| err(1, "", format!("cannot read header: {e}")))?
            .iter()
            .map(str::to_owned)
            .collect();
        if names.is_empty() || names.iter().all(String::is_empty) {
            return Err(err(1, "", "empty header".into()));
        }
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(err(1, n, "duplicate column name".into()));
            }
        }
        let mut data = Vec::new();
        for (r, rec) in rdr.records().enumerate() {
            let line = r + 2;
            let rec = rec.map_err(|e| err(line, "", format!("cannot read row: {e}")))?;
            if rec.len() != names.len() {
                return Err(err(
                    line,
                    "",
                    format!("row has {} cells, header has {}", rec.len(), names.len()),
                ));
            }
            for (cell, name) in rec.iter().zip(&names) {
                let v: f64 =
                    cell.parse().map_err(|_| err(line, name, format!("not a number: {cell:?}")))?;
                if !v.is_finite() {
                    return Err(err(line, name, format!("not a finite number: {cell:?}")));
                }
                data.push(v);
            }
        }
        Ok(Table { source: source.to_owned(), names, data })
    }

    /// Number of data rows.
    pub fn rows(&self) -> usize {
        if self.names.is_empty() { 0 } else { self.data.len() / self.names.len() }
    }

    /// Index of a column by name.
    pub fn column_index(&self, name: &str) -> Result<usize> {
        self.names.iter().position(|n| n == name).ok_or_else(|| Error::DataFile {
            path: self.source.clone(),
            line: 1,
            column: name.to_owned(),
            reason: format!("no such column (columns: {})", self.names.join(",")),
        })
    }

    /// The named columns, row-major.
    pub fn select<S: AsRef<str>>(&self, columns: &[S]) -> Result<Vec<f64>> {
        let idx: Vec<usize> =
            columns.iter().map(|c| self.column_index(c.as_ref())).collect::<Result<_>>()?;
        let w = self.names.len();
        let mut out = Vec::with_capacity(self.rows() * idx.len());
        for r in 0..self.rows() {
            out.extend(idx.iter().map(|&j| self.data[r * w + j]));
        }
        Ok(out)
    }

    /// A data set of the named input and target columns.
    pub fn dataset<S: AsRef<str>>(&self, inputs: &[S], targets: &[S]) -> Result<Dataset> {
        Ok(Dataset {
            n_in: inputs.len(),
            n_out: targets.len(),
            x: self.select(inputs)?,
            y: self.select(targets)?,
        })
    }
}
