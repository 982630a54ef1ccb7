//! Markdown tables for the report: a generic builder and the analogue of the paper's Table 1.

use crate::MetricsError;

/// Horizontal alignment of a Markdown column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Align {
    /// `:---`
    #[default]
    Left,
    /// `:---:`
    Center,
    /// `---:` (numbers)
    Right,
}

/// A Markdown (GitHub pipe) table: a header, one alignment per column and rows of cells.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkdownTable {
    header: Vec<String>,
    align: Vec<Align>,
    rows: Vec<Vec<String>>,
}

impl MarkdownTable {
    /// A table with these column titles: the first column left-aligned, the others right-aligned
    /// (labels then numbers, the usual report layout).
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        let header: Vec<String> = header.into_iter().map(Into::into).collect();
        let align = (0..header.len())
            .map(|i| if i == 0 { Align::Left } else { Align::Right })
            .collect();
        Self {
            header,
            align,
            rows: Vec::new(),
        }
    }

    /// Sets every column's alignment; refuses a count that is not the number of columns.
    pub fn with_align(mut self, align: &[Align]) -> Result<Self, MetricsError> {
        if align.len() != self.header.len() {
            return Err(MetricsError::lengths(
                "alignments vs columns",
                align.len(),
                self.header.len(),
            ));
        }
        self.align = align.to_vec();
        Ok(self)
    }

    /// Appends a row; refuses one with a cell count other than the header's.
    pub fn push_row<S: Into<String>>(
        &mut self,
        cells: impl IntoIterator<Item = S>,
    ) -> Result<(), MetricsError> {
        let cells: Vec<String> = cells.into_iter().map(Into::into).collect();
        if cells.len() != self.header.len() {
            return Err(MetricsError::RowWidth {
                row: self.rows.len(),
                cells: cells.len(),
                columns: self.header.len(),
            });
        }
        self.rows.push(cells);
        Ok(())
    }

    /// Appends a row of a label followed by numbers with `decimals` digits ([`fmt_num`]).
    pub fn push_numbers(
        &mut self,
        label: impl Into<String>,
        values: &[f64],
        decimals: usize,
    ) -> Result<(), MetricsError> {
        let cells =
            std::iter::once(label.into()).chain(values.iter().map(|&v| fmt_num(v, decimals)));
        self.push_row(cells)
    }

    /// Number of rows (header excluded).
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True when no row was added.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The table as Markdown, columns padded to a common width so the source reads as a table
    /// too. Ends with a newline.
    pub fn render(&self) -> String {
        let cell = |s: &str| escape(s);
        let header: Vec<String> = self.header.iter().map(|s| cell(s)).collect();
        let rows: Vec<Vec<String>> = self
            .rows
            .iter()
            .map(|r| r.iter().map(|s| cell(s)).collect())
            .collect();
        // Width in characters (not bytes), at least 3 so that the rule `:-:` fits.
        let width: Vec<usize> = (0..header.len())
            .map(|c| {
                rows.iter()
                    .map(|r| r[c].chars().count())
                    .chain(std::iter::once(header[c].chars().count()))
                    .max()
                    .unwrap_or(0)
                    .max(3)
            })
            .collect();
        let line = |cells: &[String]| {
            let mut s = String::from("|");
            for (c, text) in cells.iter().enumerate() {
                let pad = width[c] - text.chars().count();
                let (l, r) = match self.align[c] {
                    Align::Left => (0, pad),
                    Align::Right => (pad, 0),
                    Align::Center => (pad / 2, pad - pad / 2),
                };
                s.push(' ');
                s.push_str(&" ".repeat(l));
                s.push_str(text);
                s.push_str(&" ".repeat(r));
                s.push_str(" |");
            }
            s.push('\n');
            s
        };
        let mut out = line(&header);
        out.push('|');
        for (c, &w) in width.iter().enumerate() {
            let rule = match self.align[c] {
                Align::Left => format!(":{}", "-".repeat(w - 1)),
                Align::Right => format!("{}:", "-".repeat(w - 1)),
                Align::Center => format!(":{}:", "-".repeat(w - 2)),
            };
            out.push_str(&format!(" {rule} |"));
        }
        out.push('\n');
        for r in &rows {
            out.push_str(&line(r));
        }
        out
    }
}

/// A pipe or a line break would break the table: escape the one, flatten the other.
fn escape(s: &str) -> String {
    s.replace('|', "\\|").replace(['\n', '\r'], " ")
}

/// `v` with `decimals` digits after the point; `n/a` for NaN and `∞`/`−∞` for infinities, so a
/// missing number is visible instead of printing as `NaN`. Negative zero prints as `0`.
pub fn fmt_num(v: f64, decimals: usize) -> String {
    if v.is_nan() {
        return "n/a".into();
    }
    if v.is_infinite() {
        return if v > 0.0 {
            "∞".into()
        } else {
            "−∞".into()
        };
    }
    let s = format!("{v:.decimals$}");
    // "-0.00" reads as a sign where there is none.
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_owned()
    } else {
        s
    }
}

/// One row of the analogue of the paper's Table 1: RMSE of both models on one test run, m/s.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1Row {
    /// Run (or driver) label.
    pub label: String,
    /// Speed RMSE of the LSTM encoder-decoder, m/s.
    pub speed_lstm: f64,
    /// Speed RMSE of the EDM, m/s.
    pub speed_edm: f64,
    /// Tracking-error RMSE of the LSTM encoder-decoder, m/s.
    pub error_lstm: f64,
    /// Tracking-error RMSE of the EDM, m/s.
    pub error_edm: f64,
}

/// A published row of Table 1 (static, so it can live in a constant).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperTable1Row {
    /// Driver label as printed.
    pub driver: &'static str,
    /// Speed RMSE, LSTM, m/s.
    pub speed_lstm: f64,
    /// Speed RMSE, EDM, m/s.
    pub speed_edm: f64,
    /// Tracking-error RMSE, LSTM, m/s.
    pub error_lstm: f64,
    /// Tracking-error RMSE, EDM, m/s.
    pub error_edm: f64,
}

impl From<PaperTable1Row> for Table1Row {
    fn from(p: PaperTable1Row) -> Self {
        Self {
            label: p.driver.to_owned(),
            speed_lstm: p.speed_lstm,
            speed_edm: p.speed_edm,
            error_lstm: p.error_lstm,
            error_edm: p.error_edm,
        }
    }
}

/// The paper's published Table 1 (three of its five test drivers), m/s, as printed.
///
/// The EDM's tracking-error RMSE equals its speed RMSE in every row of the published table.
pub const PAPER_TABLE1: [PaperTable1Row; 3] = [
    PaperTable1Row {
        driver: "Driver 1",
        speed_lstm: 2.46,
        speed_edm: 2.84,
        error_lstm: 1.61,
        error_edm: 2.84,
    },
    PaperTable1Row {
        driver: "Driver 2",
        speed_lstm: 3.35,
        speed_edm: 3.19,
        error_lstm: 1.43,
        error_edm: 3.19,
    },
    PaperTable1Row {
        driver: "Driver 3",
        speed_lstm: 1.72,
        speed_edm: 3.04,
        error_lstm: 1.93,
        error_edm: 3.04,
    },
];

/// Column titles of Table 1.
const TABLE1_HEADER: [&str; 5] = [
    "Run",
    "Speed RMSE LSTM (m/s)",
    "Speed RMSE EDM (m/s)",
    "Tracking-error RMSE LSTM (m/s)",
    "Tracking-error RMSE EDM (m/s)",
];

/// The Markdown analogue of Table 1: one row per run with `decimals` digits; with more than one
/// row, a final **mean** row (the plain mean of the rows' RMSEs). Refuses no rows.
pub fn table1_markdown(rows: &[Table1Row], decimals: usize) -> Result<String, MetricsError> {
    if rows.is_empty() {
        return Err(MetricsError::empty("Table 1 rows"));
    }
    let mut t = MarkdownTable::new(TABLE1_HEADER);
    let values = |r: &Table1Row| [r.speed_lstm, r.speed_edm, r.error_lstm, r.error_edm];
    for r in rows {
        t.push_numbers(r.label.clone(), &values(r), decimals)?;
    }
    if rows.len() > 1 {
        let mut mean = [0.0; 4];
        for r in rows {
            for (m, v) in mean.iter_mut().zip(values(r)) {
                *m += v / rows.len() as f64;
            }
        }
        t.push_numbers("mean", &mean, decimals)?;
    }
    Ok(t.render())
}

/// The paper's Table 1 ([`PAPER_TABLE1`]) as Markdown with its two published decimals.
pub fn paper_table1_markdown() -> String {
    let rows: Vec<Table1Row> = PAPER_TABLE1.iter().map(|&r| r.into()).collect();
    // Three rows and two decimals are always accepted.
    table1_markdown(&rows, 2).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    //! Exact renderings.

    use super::*;

    #[test]
    fn renders_padded_aligned_escaped() {
        let mut t = MarkdownTable::new(["model", "RMSE (m/s)"])
            .with_align(&[Align::Left, Align::Right])
            .unwrap();
        t.push_numbers("LSTM", &[1.234], 2).unwrap();
        t.push_row(["a|b", "x"]).unwrap();
        let expected = "\
| model | RMSE (m/s) |
| :---- | ---------: |
| LSTM  |       1.23 |
| a\\|b  |          x |
";
        assert_eq!(t.render(), expected);
        assert_eq!(t.len(), 2);
        assert_eq!(
            t.push_row(["only one"]),
            Err(MetricsError::RowWidth {
                row: 2,
                cells: 1,
                columns: 2
            })
        );
        assert!(MarkdownTable::new(["a"]).with_align(&[]).is_err());
    }

    #[test]
    fn centre_alignment_and_minimum_width() {
        let mut t = MarkdownTable::new(["k"])
            .with_align(&[Align::Center])
            .unwrap();
        t.push_row(["12345"]).unwrap();
        assert_eq!(t.render(), "|   k   |\n| :---: |\n| 12345 |\n");
    }

    #[test]
    fn number_formatting() {
        assert_eq!(fmt_num(2.456, 2), "2.46");
        assert_eq!(fmt_num(-0.001, 2), "0.00");
        assert_eq!(fmt_num(-1.5, 1), "-1.5");
        assert_eq!(fmt_num(3.0, 0), "3");
        assert_eq!(fmt_num(f64::NAN, 2), "n/a");
        assert_eq!(fmt_num(f64::NEG_INFINITY, 2), "−∞");
    }

    #[test]
    fn paper_table_is_the_published_one() {
        let md = paper_table1_markdown();
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines.len(), 2 + 3 + 1);
        assert!(lines[2].starts_with("| Driver 1 ") && lines[2].contains(" 2.46 "));
        assert!(lines[3].contains(" 3.35 ") && lines[3].contains(" 1.43 "));
        assert!(lines[4].contains(" 1.72 ") && lines[4].contains(" 1.93 "));
        // mean of LSTM speed RMSE: (2.46 + 3.35 + 1.72) / 3 = 2.51
        assert!(lines[5].starts_with("| mean ") && lines[5].contains(" 2.51 "));
        let sum: f64 = PAPER_TABLE1.iter().map(|r| r.error_edm - r.speed_edm).sum();
        assert_eq!(sum, 0.0);
        assert!(table1_markdown(&[], 2).is_err());
        let one = table1_markdown(&[PAPER_TABLE1[0].into()], 3).unwrap();
        assert_eq!(one.lines().count(), 3);
        assert!(one.contains(" 2.460 "));
    }
}
