//! Writing time series as OpenSim storage (`.mot`/`.sto`) and CSV text.

use std::fmt::Write as _;

/// Columns over time, ready to be written: OpenSim labels, CSV headers with units and signs,
/// rows of numbers (time first).
#[derive(Debug, Clone, Default)]
pub struct TimeSeries {
    /// OpenSim column labels (no spaces), `time` first.
    pub labels: Vec<String>,
    /// CSV header cells with units and signs, e.g. `knee_anterior_drawer_N (+anterior)`.
    pub csv_header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
    /// Decimals per column; columns beyond the list get 6.
    pub decimals: Vec<usize>,
}

impl TimeSeries {
    /// A series whose CSV header is its labels.
    pub fn new(labels: Vec<String>) -> TimeSeries {
        TimeSeries {
            csv_header: labels.clone(),
            labels,
            ..TimeSeries::default()
        }
    }

    fn cell(&self, j: usize, x: f64, s: &mut String) {
        let d = self.decimals.get(j).copied().unwrap_or(6);
        let _ = write!(s, "{x:.d$}");
    }

    fn write_rows(&self, separator: char, s: &mut String) {
        for r in &self.rows {
            for (j, &x) in r.iter().enumerate() {
                if j > 0 {
                    s.push(separator);
                }
                self.cell(j, x, s);
            }
            s.push('\n');
        }
    }

    /// OpenSim storage text: `name`, `version=1`, `nRows`, `nColumns` (time included),
    /// `inDegrees`, free comment lines (an `=` in them reads " is ", since OpenSim takes
    /// `key=value` lines for settings), `endheader`, tab-separated columns.
    pub fn opensim(&self, name: &str, in_degrees: bool, comments: &[String]) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{name}");
        let _ = writeln!(s, "version=1");
        let _ = writeln!(s, "nRows={}", self.rows.len());
        let _ = writeln!(s, "nColumns={}", self.labels.len());
        let _ = writeln!(s, "inDegrees={}", if in_degrees { "yes" } else { "no" });
        for c in comments {
            let _ = writeln!(s, "{}", c.replace('=', " is "));
        }
        let _ = writeln!(s, "endheader");
        let _ = writeln!(s, "{}", self.labels.join("\t"));
        self.write_rows('\t', &mut s);
        s
    }

    /// CSV text: the quoted headers, then the rows.
    pub fn csv(&self) -> String {
        let quote = |h: &String| {
            if h.contains([',', '"']) {
                format!("\"{}\"", h.replace('"', "\"\""))
            } else {
                h.clone()
            }
        };
        let mut s = String::new();
        let header: Vec<String> = self.csv_header.iter().map(quote).collect();
        let _ = writeln!(s, "{}", header.join(","));
        self.write_rows(',', &mut s);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::table::Table;

    #[test]
    fn written_storage_reads_back() {
        let mut ts = TimeSeries::new(vec!["time".into(), "knee_angle".into()]);
        ts.csv_header = vec!["time_s".into(), "knee_deg (+ extension, \"a\")".into()];
        ts.rows = vec![vec![0.0, -20.5], vec![0.001, -20.25]];
        ts.decimals = vec![3];
        let text = ts.opensim("ik", true, &["units: a=b".into()]);
        assert!(text.contains("units: a is b\n"), "{text}");
        assert!(text.contains("0.001\t-20.250000\n"), "{text}");
        let back = Table::parse(&text, "ik.mot").unwrap();
        assert_eq!(back.names, ["time", "knee_angle"]);
        assert_eq!(back.columns[1], [-20.5, -20.25]);
        assert_eq!(back.in_degrees, Some(true));
        let csv = ts.csv();
        assert!(
            csv.starts_with("time_s,\"knee_deg (+ extension, \"\"a\"\")\"\n"),
            "{csv}"
        );
    }
}
