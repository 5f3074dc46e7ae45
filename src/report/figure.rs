//! One figure of the report: a complete SVG element (so that `trial plot` can write it alone),
//! its caption, and the numbers it draws. The page shows the numbers as a table, rounded for
//! reading, each cell also carrying every digit in `data-v` (the browser test reads those);
//! `trial plot --numbers FILE.csv` writes the same table as CSV.

use crate::table::{ColumnData, Table, csv_out};
use std::fmt::Write;

pub struct Figure {
    /// The SVG element's id (`fig-...`), unique in a page.
    pub id: String,
    pub svg: String,
    pub caption: String,
    /// The numbers drawn, one row per mark or point.
    pub numbers: Table,
    /// Per column of `numbers`: its header in the page and the decimals shown.
    pub format: Vec<(String, usize)>,
    /// Cells without the `data-` attributes (for the long tables of the patients' traces,
    /// where they would double the page's size).
    pub compact: bool,
}

impl Figure {
    pub fn new(id: &str, svg: String, caption: &str) -> Figure {
        Figure {
            id: id.to_string(),
            svg,
            caption: caption.to_string(),
            numbers: Table::default(),
            format: Vec::new(),
            compact: false,
        }
    }

    pub fn text_column(&mut self, name: &str, header: &str, values: Vec<String>) {
        self.numbers.push(name, ColumnData::Text(values));
        self.format.push((header.to_string(), 0));
    }

    pub fn float_column(&mut self, name: &str, header: &str, decimals: usize, values: Vec<f64>) {
        let values = values
            .into_iter()
            .map(|v| v.is_finite().then_some(v))
            .collect();
        self.numbers.push(name, ColumnData::Float(values));
        self.format.push((header.to_string(), decimals));
    }

    /// Figures of one kind (the same columns) as one: their SVGs stacked top to bottom in one
    /// of `width` and `part_height` per part, their numbers one after the other.
    pub fn stacked(
        id: &str,
        title: &str,
        parts: Vec<Figure>,
        width: f64,
        part_height: f64,
    ) -> Figure {
        let mut svg = svg_open(id, width, part_height * parts.len() as f64, title);
        for (i, part) in parts.iter().enumerate() {
            let y = part_height * i as f64;
            svg.push_str(&part.svg.replacen("<svg ", &format!("<svg y=\"{y}\" "), 1));
        }
        svg.push_str("</svg>");
        let caption = parts
            .iter()
            .map(|p| p.caption.as_str())
            .collect::<Vec<_>>()
            .join(" ");
        let mut f = Figure::new(id, svg, &caption);
        f.take_numbers_of(parts);
        f
    }

    /// Takes the numbers of `parts` (figures of one kind), one after the other, as this
    /// figure's.
    pub fn take_numbers_of(&mut self, parts: Vec<Figure>) {
        for part in parts {
            if self.numbers.columns.is_empty() {
                self.numbers = part.numbers;
                self.format = part.format;
                continue;
            }
            for (into, from) in self.numbers.columns.iter_mut().zip(part.numbers.columns) {
                match (&mut into.data, from.data) {
                    (ColumnData::Text(a), ColumnData::Text(b)) => a.extend(b),
                    (ColumnData::Int(a), ColumnData::Int(b)) => a.extend(b),
                    (ColumnData::Float(a), ColumnData::Float(b)) => a.extend(b),
                    _ => unreachable!("parts of one kind share their columns"),
                }
            }
        }
    }

    /// The numbers as CSV (every digit, empty cells for none).
    pub fn numbers_csv(&self) -> Vec<u8> {
        csv_out::to_bytes(&self.numbers)
    }

    /// The figure with its caption, then its numbers (folded when `fold_after` rows or more).
    pub fn html(&self, fold_after: usize) -> String {
        let table = self.numbers_html();
        let rows = self.numbers.rows();
        let table = if rows >= fold_after {
            format!(
                "<details><summary>the figure's numbers ({rows} rows)</summary>{table}</details>"
            )
        } else {
            table
        };
        format!(
            "<figure>{}<figcaption>{}</figcaption></figure>{table}",
            self.svg,
            esc(&self.caption)
        )
    }

    fn numbers_html(&self) -> String {
        let mut out = format!("<table class=\"numbers\" data-figure=\"{}\"><tr>", self.id);
        for (header, _) in &self.format {
            let _ = write!(out, "<th>{}</th>", esc(header));
        }
        out.push_str("</tr>");
        for row in 0..self.numbers.rows() {
            out.push_str("<tr>");
            for (c, (_, decimals)) in self.numbers.columns.iter().zip(&self.format) {
                let name = &c.name;
                if self.compact {
                    let text = match &c.data {
                        ColumnData::Text(v) => esc(&v[row]),
                        ColumnData::Int(v) => v[row].to_string(),
                        ColumnData::Float(v) => v[row].map_or("-".into(), |x| cell(x, *decimals)),
                    };
                    let _ = write!(out, "<td>{text}</td>");
                    continue;
                }
                match &c.data {
                    ColumnData::Text(v) => {
                        let _ = write!(out, "<td data-col=\"{name}\">{}</td>", esc(&v[row]));
                    }
                    ColumnData::Int(v) => {
                        let _ = write!(out, "<td data-col=\"{name}\">{}</td>", v[row]);
                    }
                    ColumnData::Float(v) => match v[row] {
                        Some(x) => {
                            let _ = write!(
                                out,
                                "<td data-col=\"{name}\" data-v=\"{x}\">{}</td>",
                                cell(x, *decimals)
                            );
                        }
                        None => {
                            let _ = write!(out, "<td data-col=\"{name}\">-</td>");
                        }
                    },
                }
            }
            out.push_str("</tr>");
        }
        out.push_str("</table>");
        out
    }
}

/// An SVG figure's opening: its id, size, and the title that is its text alternative. The
/// namespace makes the element a valid SVG file on its own.
pub(crate) fn svg_open(id: &str, w: f64, h: f64, title: &str) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" id=\"{id}\" role=\"img\" \
         aria-labelledby=\"{id}-title\" viewBox=\"0 0 {w} {h}\" width=\"{w}\" height=\"{h}\" \
         font-family=\"sans-serif\" font-size=\"12\"><title id=\"{id}-title\">{}</title>\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>",
        esc(title)
    )
}

/// A right-aligned label at the left of a figure's row.
pub(crate) fn row_label(svg: &mut String, x: f64, y: f64, text: &str) {
    let _ = write!(
        svg,
        "<text x=\"{x}\" y=\"{y}\" text-anchor=\"end\">{}</text>",
        esc(text)
    );
}

/// A number for a table cell, `-` when there is none; a value that would round to zero but is
/// not (a small p) in scientific notation.
pub fn cell(v: f64, decimals: usize) -> String {
    if !v.is_finite() {
        "-".into()
    } else if v != 0.0 && v.abs() < 0.5 * 10f64.powi(-(decimals as i32)) {
        format!("{v:.1e}")
    } else {
        format!("{v:.decimals$}")
    }
}

/// Text for HTML and SVG, in an element or in a quoted attribute: the one escaping function
/// for every text that reaches the report's page or a figure's SVG (names from a cohort or a
/// run directory can hold anything but spaces and commas).
pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&#39;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_table_and_the_csv_hold_the_same_numbers() {
        let mut f = Figure::new("fig-x", svg_open("fig-x", 10.0, 10.0, "t") + "</svg>", "c");
        f.text_column("arm", "arm", vec!["a<b".into(), "c".into()]);
        f.float_column("v", "value", 1, vec![1.0 / 3.0, f64::NAN]);
        let csv = String::from_utf8(f.numbers_csv()).unwrap();
        assert_eq!(csv, "arm,v\na<b,0.3333333333333333\nc,\n");
        let html = f.html(10);
        assert!(
            html.contains("data-v=\"0.3333333333333333\">0.3</td>"),
            "{html}"
        );
        assert!(html.contains("<td data-col=\"arm\">a&lt;b</td>"), "{html}");
        assert!(html.contains("<td data-col=\"v\">-</td>"));
        assert!(!html.contains("<details>"));
        assert!(f.html(2).contains("<details>"));
    }
}
