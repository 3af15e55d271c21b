//! Time-series tables from OpenSim `.mot`/`.sto` files and plain CSV, validated on read.

use std::path::Path;

/// Columns of numbers with a strictly increasing `time` column.
#[derive(Debug, Clone)]
pub struct Table {
    /// The file it came from, for messages.
    pub file: String,
    pub names: Vec<String>,
    /// One vector per column; `columns[0]` is time, s.
    pub columns: Vec<Vec<f64>>,
    /// `inDegrees` from an OpenSim header; None for CSV or when absent.
    pub in_degrees: Option<bool>,
    /// What the reader accepted that a strict reader would not, one line each, naming the
    /// file: a header row or column count (`nRows`/`datarows`, `nColumns`/`datacolumns`)
    /// that disagrees with the data read (the lines are counted; the header's count is
    /// ignored). Empty for a file that is as its header says.
    pub notes: Vec<String>,
}

impl Table {
    pub fn time(&self) -> &[f64] {
        &self.columns[0]
    }

    pub fn rows(&self) -> usize {
        self.columns[0].len()
    }

    pub fn column(&self, name: &str) -> Result<&[f64], String> {
        match self.names.iter().position(|n| n == name) {
            Some(k) => Ok(&self.columns[k]),
            None => Err(format!(
                "{}: no column '{name}' (columns: {})",
                self.file,
                self.names.join(", ")
            )),
        }
    }

    /// Linear interpolation of column `k` at time `t` (clamped to the data's span).
    pub fn interpolate(&self, k: usize, t: f64) -> f64 {
        interpolate(self.time(), &self.columns[k], t)
    }

    /// Reads an OpenSim `.mot`/`.sto` (header up to `endheader`) or a CSV file whose first
    /// line names the columns. The first column must be time.
    pub fn read(path: &Path) -> crate::Result<Table> {
        let text =
            std::fs::read_to_string(path).map_err(|e| crate::Error::io(path, "cannot read", e))?;
        Table::parse(&text, &path.display().to_string())
    }

    /// A table from the text of a file named `file` (for messages).
    pub fn parse(text: &str, file: &str) -> crate::Result<Table> {
        Table::parse_text(text, file).map_err(crate::Error::Input)
    }

    fn parse_text(text: &str, file: &str) -> Result<Table, String> {
        let lines: Vec<&str> = text.lines().collect();
        let end = lines
            .iter()
            .position(|l| l.trim().eq_ignore_ascii_case("endheader"));
        let (header, first, csv) = match end {
            Some(e) => (&lines[..e], e + 1, false),
            None => (&lines[..0], 0, true),
        };
        // An OpenSim file whose header lacks `endheader` would otherwise be read as CSV and
        // refused for its first column, far from the real fault.
        let opensim_name = [".mot", ".sto"]
            .iter()
            .any(|x| file.to_ascii_lowercase().ends_with(x));
        let opensim_header = lines.iter().take(12).any(|l| {
            l.trim_start().starts_with("version=") || l.trim_start().starts_with("nRows=")
        });
        if csv && (opensim_name || opensim_header) {
            return Err(format!(
                "{file}: no 'endheader' line: an OpenSim .mot/.sto header (name, version=, nRows=, nColumns=, inDegrees=) must end with a line 'endheader' before the column names; add it, or give a CSV file whose first line names the columns"
            ));
        }
        let in_degrees = header.iter().find_map(|l| {
            let (k, v) = l.split_once('=')?;
            (k.trim() == "inDegrees").then(|| v.trim().eq_ignore_ascii_case("yes"))
        });
        let split = |l: &str| -> Vec<String> {
            if csv {
                l.split(',').map(|s| s.trim().to_string()).collect()
            } else {
                l.split_whitespace().map(str::to_string).collect()
            }
        };
        let Some(name_line) = lines.get(first).copied() else {
            return Err(format!(
                "{file}: no column-name line{}",
                if csv { "" } else { " after endheader" }
            ));
        };
        let names = split(name_line);
        if names.first().map(|n| n.to_ascii_lowercase()) != Some("time".into()) {
            return Err(format!(
                "{file}:{}: the first column must be 'time', found '{}'",
                first + 1,
                names.first().cloned().unwrap_or_default()
            ));
        }
        let mut columns = vec![Vec::new(); names.len()];
        let last = lines.iter().rposition(|l| !l.trim().is_empty());
        for (i, line) in lines.iter().enumerate().skip(first + 1) {
            if line.trim().is_empty() {
                continue;
            }
            let values = split(line);
            if Some(i) == last && values.len() < names.len() {
                return Err(format!(
                    "{file}:{}: {} values, but {} columns are named, in the last row: the file is cut mid-row (a truncated copy?); restore the whole file, or delete the partial row",
                    i + 1,
                    values.len(),
                    names.len()
                ));
            }
            if values.len() != names.len() {
                return Err(format!(
                    "{file}:{}: {} values, but {} columns are named",
                    i + 1,
                    values.len(),
                    names.len()
                ));
            }
            for (k, v) in values.iter().enumerate() {
                let x: f64 = v.parse().map_err(|_| {
                    format!(
                        "{file}:{}: column '{}': '{v}' is not a number",
                        i + 1,
                        names[k]
                    )
                })?;
                if !x.is_finite() {
                    return Err(format!(
                        "{file}:{}: column '{}' is {v}; remove or fill the gap before importing",
                        i + 1,
                        names[k]
                    ));
                }
                columns[k].push(x);
            }
            let t = &columns[0];
            if t.len() > 1 && t[t.len() - 1] <= t[t.len() - 2] {
                return Err(format!(
                    "{file}:{}: time {} does not increase (previous {})",
                    i + 1,
                    t[t.len() - 1],
                    t[t.len() - 2]
                ));
            }
        }
        if columns[0].len() < 2 {
            return Err(format!("{file}: fewer than two rows of data"));
        }
        let rows = columns[0].len();
        let (t0, t1) = (columns[0][0], columns[0][rows - 1]);
        let mut notes = vec![];
        for (keys, what, count) in [
            (&["nrows", "datarows"][..], "data rows", rows),
            (&["ncolumns", "datacolumns"][..], "columns", names.len()),
        ] {
            if let Some((key, n)) = header_count(header, keys) {
                if n != count {
                    notes.push(format!(
                        "{file}: the header says {key} {n}, but the file holds {count} {what} ({t0}-{t1} s): read as the file is, the header's count ignored"
                    ));
                }
            }
        }
        Ok(Table {
            file: file.into(),
            names,
            columns,
            in_degrees,
            notes,
        })
    }
}

/// The first header line `key=N` or `key N` (OpenSim's two spellings) with `key` one of
/// `keys` (lower case; the match ignores case): the key as written and N.
fn header_count<'a>(header: &[&'a str], keys: &[&str]) -> Option<(&'a str, usize)> {
    header.iter().find_map(|l| {
        let l = l.trim();
        let (k, v) = l
            .split_once('=')
            .or_else(|| l.split_once(char::is_whitespace))?;
        let k = k.trim();
        if !keys.contains(&k.to_ascii_lowercase().as_str()) {
            return None;
        }
        Some((k, v.trim().parse().ok()?))
    })
}

/// Linear interpolation of `y(x)` at `t`, clamped to the ends; `x` strictly increasing.
pub fn interpolate(x: &[f64], y: &[f64], t: f64) -> f64 {
    if t <= x[0] {
        return y[0];
    }
    let n = x.len();
    if t >= x[n - 1] {
        return y[n - 1];
    }
    let k = x.partition_point(|&v| v <= t) - 1;
    let f = (t - x[k]) / (x[k + 1] - x[k]);
    y[k] + f * (y[k + 1] - y[k])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opensim_header_and_degrees_flag_are_read() {
        let t = Table::parse(
            "Coordinates\nversion=1\ninDegrees=yes\nendheader\ntime\ta\tb\n0\t1\t2\n0.5\t3\t4\n",
            "x.mot",
        )
        .unwrap();
        assert_eq!(t.in_degrees, Some(true));
        assert_eq!(t.names, ["time", "a", "b"]);
        assert_eq!(t.column("b").unwrap(), [2.0, 4.0]);
        assert!((t.interpolate(1, 0.25) - 2.0).abs() < 1e-15);
    }

    #[test]
    fn stale_header_counts_are_noted_not_refused() {
        let t = Table::parse(
            "g\ndatacolumns 2\ndatarows 3921\nrange 0.17 4.09\nendheader\ntime\ta\n0.5\t1\n0.6\t2\n",
            "grf.mot",
        )
        .unwrap();
        assert_eq!(t.rows(), 2);
        assert_eq!(
            t.notes,
            ["grf.mot: the header says datarows 3921, but the file holds 2 data rows (0.5-0.6 s): read as the file is, the header's count ignored"]
        );
        let t = Table::parse(
            "k\nnRows=2\nnColumns=2\nendheader\ntime\ta\n0\t1\n1\t2\n",
            "ik.mot",
        )
        .unwrap();
        assert!(t.notes.is_empty(), "{:?}", t.notes);
    }

    #[test]
    fn csv_is_read() {
        let t = Table::parse("time,knee\n0,1\n1,2\n", "x.csv").unwrap();
        assert_eq!(t.in_degrees, None);
        assert_eq!(t.column("knee").unwrap(), [1.0, 2.0]);
    }

    #[test]
    fn bad_tables_name_file_line_and_column() {
        let cases = [
            ("time,a\n0,1\n0,2\n", "x.csv:3: time 0 does not increase"),
            ("time,a\n0,1\n1,NaN\n", "x.csv:3: column 'a' is NaN"),
            ("time,a\n0,1\n1\n", "x.csv:3: 1 values, but 2 columns"),
            (
                "time,a\n0,1\n1,abc\n",
                "x.csv:3: column 'a': 'abc' is not a number",
            ),
            (
                "t,a\n0,1\n1,2\n",
                "x.csv:1: the first column must be 'time'",
            ),
        ];
        for (text, expect) in cases {
            let e = Table::parse(text, "x.csv").unwrap_err().to_string();
            assert!(e.starts_with(expect), "{e}");
        }
        let e = Table::parse(
            "x\nendheader\ntime\ta\tb\n0\t1\t2\n1\t3\t4\n2\t5\n",
            "x.mot",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("x.mot:6: 2 values, but 3 columns are named, in the last row: the file is cut mid-row"),
            "{e}"
        );
        let t = Table::parse("time,a\n0,1\n1,2\n", "x.csv").unwrap();
        assert!(t.notes.is_empty());
        assert!(t.column("knee").unwrap_err().contains("no column 'knee'"));
    }
}
