//! The demo's report: sections of text, tables of numbers and figures, written as
//! `report.json` (every figure, by key), `report.md` and a self-contained `index.html`.

use std::fmt::Write as _;

use serde::Serialize;

/// One table cell: a row label or a number.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Cell {
    /// A label (the first column of a row).
    Text(String),
    /// A measured or quoted figure.
    Number(f64),
}

/// A table: a caption, column names, and rows whose first cell is a label and whose other
/// cells are numbers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table {
    /// What the table shows.
    pub caption: String,
    /// Column names; the first names the label column.
    pub columns: Vec<String>,
    /// The rows, as many cells as columns.
    pub rows: Vec<Vec<Cell>>,
    /// Significant digits shown per column in Markdown and HTML (JSON keeps full precision).
    #[serde(skip)]
    pub digits: Vec<usize>,
}

impl Table {
    /// A table with these columns (the first is the label column) and no rows.
    pub fn new(caption: &str, columns: &[&str]) -> Table {
        Table {
            caption: caption.to_string(),
            columns: columns.iter().map(|c| c.to_string()).collect(),
            rows: Vec::new(),
            digits: vec![4; columns.len()],
        }
    }

    /// Adds a row: a label and one number per value column.
    pub fn row(&mut self, label: &str, values: &[f64]) -> &mut Table {
        debug_assert_eq!(values.len() + 1, self.columns.len(), "row {label:?} has the wrong width");
        let mut r = vec![Cell::Text(label.to_string())];
        r.extend(values.iter().map(|&v| Cell::Number(v)));
        self.rows.push(r);
        self
    }
}

/// An image written beside the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Figure {
    /// File name inside the output folder (PNG or SVG).
    pub file: String,
    /// What it shows.
    pub caption: String,
}

/// One part of the report (a paper section or one of our own checks).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Section {
    /// A short identifier, also the prefix of this section's keys in [`Report::figures`].
    pub id: String,
    /// The heading.
    pub title: String,
    /// Paragraphs of explanation (plain text).
    pub text: Vec<String>,
    /// The tables.
    pub tables: Vec<Table>,
    /// The pictures and plots.
    pub figures: Vec<Figure>,
}

impl Section {
    /// An empty section.
    pub fn new(id: &str, title: &str) -> Section {
        Section { id: id.into(), title: title.into(), text: Vec::new(), tables: Vec::new(), figures: Vec::new() }
    }
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// The octex version that ran.
    pub octex_version: String,
    /// When it ran (UTC, RFC 3339).
    pub date: String,
    /// Whether this was the `--quick` run (smaller scenes, fewer rounds).
    pub quick: bool,
    /// What it ran on.
    pub machine: crate::Machine,
    /// Seconds the whole demo took.
    pub seconds: f64,
    /// The sections, in order.
    pub sections: Vec<Section>,
    /// Every number of every table, keyed `SECTION.TABLE.ROW.COLUMN` (lower case, words
    /// joined by `_`), for scripts that track figures across runs.
    pub figures: serde_json::Map<String, serde_json::Value>,
}

/// `text` as a key: lower case ASCII letters and digits, other runs of characters as `_`.
pub(crate) fn key(text: &str) -> String {
    let mut out = String::new();
    for ch in text.chars() {
        if ch.is_ascii_alphanumeric() {
            out.push(ch.to_ascii_lowercase());
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    out.trim_matches('_').to_string()
}

/// `v` with `digits` significant digits, without exponents for everyday magnitudes and with
/// thousands separators for large integers.
pub(crate) fn format_number(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == v.trunc() && v.abs() < 1e15 {
        let s = format!("{}", v.abs() as u64);
        let mut grouped = String::new();
        for (i, ch) in s.chars().enumerate() {
            if i > 0 && (s.len() - i) % 3 == 0 {
                grouped.push(',');
            }
            grouped.push(ch);
        }
        return if v < 0.0 { format!("-{grouped}") } else { grouped };
    }
    let mag = if v == 0.0 { 0 } else { v.abs().log10().floor() as i32 };
    let decimals = (digits as i32 - 1 - mag).clamp(0, 12) as usize;
    format!("{v:.decimals$}")
}

fn escape_html(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

impl Report {
    /// Fills [`Report::figures`] from the tables.
    pub(crate) fn index_figures(&mut self) {
        let mut map = serde_json::Map::new();
        for s in &self.sections {
            for t in &s.tables {
                for r in &t.rows {
                    let label = match r.first() {
                        Some(Cell::Text(l)) => key(l),
                        _ => continue,
                    };
                    for (c, cell) in r.iter().enumerate().skip(1) {
                        if let Cell::Number(v) = cell {
                            let k = format!("{}.{}.{}.{}", s.id, key(&t.caption), label, key(&t.columns[c]));
                            map.insert(k, serde_json::json!(v));
                        }
                    }
                }
            }
        }
        self.figures = map;
    }

    fn cell_text(t: &Table, col: usize, cell: &Cell) -> String {
        match cell {
            Cell::Text(s) => s.clone(),
            Cell::Number(v) => format_number(*v, t.digits.get(col).copied().unwrap_or(4)),
        }
    }

    /// The report as Markdown (the same tables as the HTML page).
    pub fn to_markdown(&self) -> String {
        let mut md = String::new();
        let _ = writeln!(md, "# octex demo: the paper reproduced\n");
        let _ = writeln!(
            md,
            "octex {} on {} ({} cores, {}, load average {:.1} at the start), {}{}; {:.0} s in all. Figures are \
             relative to this machine.\n",
            self.octex_version,
            self.machine.cpu,
            self.machine.cores,
            self.machine.os,
            self.machine.load_average,
            self.date,
            if self.quick { ", `--quick` (smaller scenes, fewer rounds)" } else { "" },
            self.seconds
        );
        for s in &self.sections {
            let _ = writeln!(md, "## {}\n", s.title);
            for p in &s.text {
                let _ = writeln!(md, "{p}\n");
            }
            for t in &s.tables {
                let _ = writeln!(md, "**{}**\n", t.caption);
                let _ = writeln!(md, "| {} |", t.columns.join(" | "));
                let seps: Vec<&str> = (0..t.columns.len()).map(|i| if i == 0 { "---" } else { "---:" }).collect();
                let _ = writeln!(md, "| {} |", seps.join(" | "));
                for r in &t.rows {
                    let cells: Vec<String> = r.iter().enumerate().map(|(c, x)| Self::cell_text(t, c, x)).collect();
                    let _ = writeln!(md, "| {} |", cells.join(" | "));
                }
                md.push('\n');
            }
            for f in &s.figures {
                let _ = writeln!(md, "![{}]({})\n", f.caption, f.file);
            }
        }
        md
    }

    /// The report as one HTML page (no scripts, no network: images are files beside it).
    pub fn to_html(&self) -> String {
        let mut h = String::new();
        h.push_str(
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
             <title>octex demo</title>\n<style>\n\
             body{font:15px/1.5 system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}\n\
             table{border-collapse:collapse;margin:.5em 0 1.5em}\n\
             th,td{border:1px solid #ccc;padding:.2em .6em}\ntd.n{text-align:right;font-variant-numeric:tabular-nums}\n\
             caption{text-align:left;font-weight:600;padding:.3em 0}\n\
             figure{display:inline-block;margin:0 1em 1em 0;vertical-align:top}\n\
             figure img{max-width:520px;border:1px solid #ddd}\nfigcaption{font-size:13px;color:#555;max-width:520px}\n\
             </style>\n</head>\n<body>\n",
        );
        let _ = writeln!(h, "<h1>octex demo: the paper reproduced</h1>");
        let _ = writeln!(
            h,
            "<p>octex {} on {} ({} cores, {}, load average {:.1} at the start), {}{}; {:.0} s in all. Figures are \
             relative to this machine.</p>",
            escape_html(&self.octex_version),
            escape_html(&self.machine.cpu),
            self.machine.cores,
            escape_html(&self.machine.os),
            self.machine.load_average,
            escape_html(&self.date),
            if self.quick { ", <code>--quick</code> (smaller scenes, fewer rounds)" } else { "" },
            self.seconds
        );
        for s in &self.sections {
            let _ = writeln!(h, "<h2 id=\"{}\">{}</h2>", escape_html(&s.id), escape_html(&s.title));
            for p in &s.text {
                let _ = writeln!(h, "<p>{}</p>", escape_html(p));
            }
            for t in &s.tables {
                let _ = writeln!(h, "<table>\n<caption>{}</caption>", escape_html(&t.caption));
                h.push_str("<tr>");
                for c in &t.columns {
                    let _ = write!(h, "<th>{}</th>", escape_html(c));
                }
                h.push_str("</tr>\n");
                for r in &t.rows {
                    h.push_str("<tr>");
                    for (c, cell) in r.iter().enumerate() {
                        let class = if matches!(cell, Cell::Number(_)) { " class=\"n\"" } else { "" };
                        let _ = write!(h, "<td{class}>{}</td>", escape_html(&Self::cell_text(t, c, cell)));
                    }
                    h.push_str("</tr>\n");
                }
                h.push_str("</table>\n");
            }
            for f in &s.figures {
                let _ = writeln!(
                    h,
                    "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
                    escape_html(&f.file),
                    escape_html(&f.caption),
                    escape_html(&f.caption)
                );
            }
        }
        h.push_str("</body>\n</html>\n");
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_and_numbers() {
        assert_eq!(key("Render time, octex / 2D"), "render_time_octex_2d");
        assert_eq!(format_number(935089.0, 4), "935,089");
        assert_eq!(format_number(-1200.0, 4), "-1,200");
        assert_eq!(format_number(1.6789, 3), "1.68");
        assert_eq!(format_number(0.012345, 3), "0.0123");
        assert_eq!(format_number(41.234, 3), "41.2");
    }
}
