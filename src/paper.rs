//! `trial paper`: our run beside the seed's published tables. For each cell: ours (mean and
//! SD), the paper's, and the difference; per arm, a one-line verdict on the direction and rank
//! of its TIR relative to the table's first (reference) arm. Published numbers are data
//! (`scenarios/published/jacobs2025.toml`), never constants in code.

use crate::csv_input::CsvFile;
use crate::error::{InputError, line_column};
use crate::table::markdown;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Clone, Debug, serde::Deserialize)]
pub struct PublishedTable {
    pub arms: Vec<String>,
    /// Column -> per arm [mean, SD].
    pub cells: BTreeMap<String, Vec<[f64; 2]>>,
}

#[derive(Clone, Debug, serde::Deserialize)]
pub struct Published {
    pub source: String,
    #[serde(flatten)]
    pub tables: BTreeMap<String, PublishedTable>,
}

pub fn load_published(path: &Path) -> Result<Published, InputError> {
    let text = crate::error::read_to_string(path, "(file)")?;
    let p: Published = toml::from_str(&text).map_err(|e| {
        let err = InputError::new(path, "(syntax)", e.message().to_string());
        match e.span() {
            Some(s) => {
                let (l, c) = line_column(&text, s.start);
                err.at(l, c)
            }
            None => err,
        }
    })?;
    for (name, t) in &p.tables {
        for (col, v) in &t.cells {
            if v.len() != t.arms.len() {
                return Err(InputError::new(
                    path,
                    format!("{name}.cells.{col}"),
                    format!("{} cells for {} arms", v.len(), t.arms.len()),
                ));
            }
            if !crate::metrics::COLUMNS.contains(&col.as_str()) {
                return Err(InputError::new(
                    path,
                    format!("{name}.cells.{col}"),
                    "not an outcome column",
                ));
            }
        }
    }
    Ok(p)
}

/// Our summary: arm -> column -> (mean, SD).
/// Per arm, per outcome column: (mean, SD).
type ArmSummaries = BTreeMap<String, BTreeMap<String, (f64, f64)>>;

fn ours(run: &Path) -> Result<ArmSummaries, InputError> {
    let csv = CsvFile::read(&run.join("summary.csv"))?;
    let arm = csv.require("arm")?;
    let mut out = BTreeMap::new();
    for row in &csv.rows {
        let mut cols = BTreeMap::new();
        for c in crate::metrics::COLUMNS {
            let (m, s) = (
                csv.column(&format!("{c}_mean")),
                csv.column(&format!("{c}_sd")),
            );
            if let (Some(m), Some(s)) = (m, s) {
                let get = |i: usize| row.fields[i].parse::<f64>().unwrap_or(f64::NAN);
                cols.insert(c.to_string(), (get(m), get(s)));
            }
        }
        out.insert(row.fields[arm].clone(), cols);
    }
    Ok(out)
}

/// The Markdown report for one published table.
pub fn report(run: &Path, published: &Published, table: &str) -> Result<String, InputError> {
    let t = published.tables.get(table).ok_or_else(|| {
        InputError::arg(
            "--table",
            format!(
                "the published file has no table `{table}` (it has {})",
                published
                    .tables
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )
    })?;
    let ours = ours(run)?;
    if let Some(missing) = t.arms.iter().find(|a| !ours.contains_key(*a)) {
        return Err(InputError::new(
            &run.join("summary.csv"),
            "arm",
            format!("the run has no arm `{missing}` that {table} needs"),
        ));
    }
    let mut header = vec!["".to_string()];
    for a in &t.arms {
        header.push(format!("{a}: ours"));
        header.push("paper".into());
        header.push("diff".into());
    }
    let mut rows = Vec::new();
    for (col, cells) in &t.cells {
        let mut r = vec![format!("{} `{col}`", crate::table::schema::label(col))];
        for (a, [pm, ps]) in t.arms.iter().zip(cells) {
            let (m, s) = ours[a].get(col).copied().unwrap_or((f64::NAN, f64::NAN));
            r.push(markdown::mean_sd(m, s));
            r.push(markdown::mean_sd(*pm, *ps));
            r.push(if m.is_finite() {
                format!("{:+.2}", m - pm)
            } else {
                "-".into()
            });
        }
        rows.push(r);
    }
    let tir = |a: &str| ours[a].get("pct_70_180").map_or(f64::NAN, |v| v.0);
    let paper_tir: Vec<f64> = t
        .cells
        .get("pct_70_180")
        .map(|v| v.iter().map(|c| c[0]).collect())
        .unwrap_or_default();
    let rank = |xs: &[f64], i: usize| 1 + xs.iter().filter(|x| **x > xs[i]).count();
    let our_tir: Vec<f64> = t.arms.iter().map(|a| tir(a)).collect();
    let mut verdicts = String::new();
    if paper_tir.len() == t.arms.len() {
        for (i, a) in t.arms.iter().enumerate().skip(1) {
            let (dp, dq) = (paper_tir[i] - paper_tir[0], our_tir[i] - our_tir[0]);
            let direction = if dp.signum() == dq.signum() {
                "same direction"
            } else {
                "opposite direction"
            };
            verdicts.push_str(&format!(
                "- `{a}`: TIR vs `{}` paper {dp:+.1}, ours {dq:+.1} points ({direction}); TIR rank among the arms paper {}, ours {}.\n",
                t.arms[0],
                rank(&paper_tir, i),
                rank(&our_tir, i)
            ));
        }
    }
    Ok(format!(
        "# {table}: ours against the paper\n\nRun `{}`; paper: {}. Cells are mean (SD) across patients; diff = ours - paper.\n\n{}\n## Verdicts on ordering\n\n{verdicts}",
        run.display(),
        published.source,
        markdown::table(&header, &rows)
    ))
}
