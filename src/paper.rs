//! `trial paper`: our run beside the paper's published tables. For each cell: ours (mean and
//! SD), the paper's, and the difference; per arm, a one-line verdict on the direction and rank
//! of its TIR relative to the table's first (reference) arm. Published numbers are data
//! (`scenarios/published/jacobs2025.toml`), never constants in code.

use crate::csv_input::CsvFile;
use crate::error::InputError;
use crate::table::markdown;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Clone, Debug)]
pub struct PublishedTable {
    pub arms: Vec<String>,
    /// Column -> per arm [mean, SD].
    pub cells: BTreeMap<String, Vec<[f64; 2]>>,
}

#[derive(Clone, Debug)]
pub struct Published {
    pub source: String,
    pub tables: BTreeMap<String, PublishedTable>,
}

impl Published {
    /// The table names, for messages.
    pub fn table_names(&self) -> String {
        self.tables.keys().cloned().collect::<Vec<_>>().join(", ")
    }
}

/// Reads a published-cells file. It is read table by table rather than in one serde pass
/// (whose flattened map loses every position), so that each error names the line and the
/// dotted key of the value at fault.
pub(crate) fn load_published(path: &Path) -> Result<Published, InputError> {
    use crate::toml_input::{TomlSource, key_offset};
    let text = crate::input_file::read_to_string(path, "(file)")?;
    let src = TomlSource::new(path, &text);
    let doc: toml::Table = src.parse()?;
    let refuse = |table: &str, key: &str, m: String| {
        let field = if table.is_empty() {
            key.to_string()
        } else {
            format!("{table}.{key}")
        };
        let span = key_offset(&text, table, key).map_or(0..0, |o| o..o + key.len());
        src.error_in(span, &field, m)
    };
    let source = match doc.get("source") {
        Some(toml::Value::String(s)) => s.clone(),
        Some(_) => return Err(refuse("", "source", "expected a string".into())),
        None => {
            return Err(refuse(
                "",
                "source",
                "missing: say where the numbers come from".into(),
            ));
        }
    };
    let mut tables = BTreeMap::new();
    for (name, value) in doc.iter().filter(|(k, _)| k.as_str() != "source") {
        let toml::Value::Table(t) = value else {
            return Err(refuse(
                "",
                name,
                "expected a table [name] with arms and cells".into(),
            ));
        };
        if let Some(k) = t.keys().find(|k| !["arms", "cells"].contains(&k.as_str())) {
            return Err(refuse(
                name,
                k,
                format!("unknown key `{k}`: a table has arms and cells"),
            ));
        }
        let arms: Vec<String> = match t.get("arms").cloned().map(|v| v.try_into()) {
            Some(Ok(a)) => a,
            Some(Err(e)) => return Err(refuse(name, "arms", format!("expected arm names: {e}"))),
            None => {
                return Err(refuse(
                    name,
                    "arms",
                    "missing: arms = [\"...\", ...]".into(),
                ));
            }
        };
        let Some(toml::Value::Table(raw_cells)) = t.get("cells") else {
            return Err(refuse(
                name,
                "cells",
                format!("missing: a [{name}.cells] table"),
            ));
        };
        let cells_table = format!("{name}.cells");
        let mut cells = BTreeMap::new();
        for (col, v) in raw_cells {
            let at = |m: String| refuse(&cells_table, col, m);
            let pairs: Vec<[f64; 2]> = v
                .clone()
                .try_into()
                .map_err(|e| at(format!("expected [[mean, SD], ...] per arm: {e}")))?;
            if pairs.len() != arms.len() {
                return Err(at(format!("{} cells for {} arms", pairs.len(), arms.len())));
            }
            if !crate::metrics::COLUMNS.contains(&col.as_str()) {
                return Err(at(format!(
                    "`{col}` is not an outcome column; one of {}",
                    crate::metrics::COLUMNS.join(", ")
                )));
            }
            cells.insert(col.clone(), pairs);
        }
        tables.insert(name.clone(), PublishedTable { arms, cells });
    }
    Ok(Published { source, tables })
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

/// The Markdown report for one published table. Rows follow the paper's order (our outcome
/// columns' order); arms the run lacks are named and left out.
pub fn report(run: &Path, published: &Published, table: &str) -> Result<String, InputError> {
    let t = published_table(published, table)?;
    let ours = ours(run)?;
    let arms: Vec<(usize, &String)> = t
        .arms
        .iter()
        .enumerate()
        .filter(|(_, a)| ours.contains_key(*a))
        .collect();
    if arms.is_empty() {
        return Err(InputError::new(
            &run.join("summary.csv"),
            "arm",
            format!(
                "the run has none of the arms of {table} ({})",
                t.arms.join(", ")
            ),
        ));
    }
    let missing: Vec<&String> = t.arms.iter().filter(|a| !ours.contains_key(*a)).collect();
    let mut header = vec!["".to_string()];
    for (_, a) in &arms {
        header.push(format!("{a}: ours"));
        header.push("paper".into());
        header.push("diff".into());
    }
    let mut rows = Vec::new();
    for (col, cells) in paper_order(t) {
        let mut r = vec![format!("{} `{col}`", crate::table::schema::label(col))];
        for &(i, a) in &arms {
            let [pm, ps] = cells[i];
            let (m, s) = ours[a].get(col).copied().unwrap_or((f64::NAN, f64::NAN));
            r.push(markdown::mean_sd(m, s));
            r.push(markdown::mean_sd(pm, ps));
            r.push(if m.is_finite() {
                format!("{:+.2}", m - pm)
            } else {
                "-".into()
            });
        }
        rows.push(r);
    }
    let tir = |a: &str| {
        ours[a]
            .get(crate::metrics::columns::TIR)
            .map_or(f64::NAN, |v| v.0)
    };
    let paper_tir: Vec<f64> = t
        .cells
        .get(crate::metrics::columns::TIR)
        .map(|v| arms.iter().map(|&(i, _)| v[i][0]).collect())
        .unwrap_or_default();
    let rank = |xs: &[f64], i: usize| 1 + xs.iter().filter(|x| **x > xs[i]).count();
    let our_tir: Vec<f64> = arms.iter().map(|(_, a)| tir(a)).collect();
    let mut verdicts = String::new();
    if paper_tir.len() == arms.len() && arms.len() > 1 {
        for k in 1..arms.len() {
            let (dp, dq) = (paper_tir[k] - paper_tir[0], our_tir[k] - our_tir[0]);
            let direction = if dp.signum() == dq.signum() {
                "same direction"
            } else {
                "opposite direction"
            };
            verdicts.push_str(&format!(
                "- `{}`: TIR vs `{}` paper {dp:+.1}, ours {dq:+.1} points ({direction}); TIR rank among the arms paper {}, ours {}.\n",
                arms[k].1,
                arms[0].1,
                rank(&paper_tir, k),
                rank(&our_tir, k)
            ));
        }
    }
    let absent = if missing.is_empty() {
        String::new()
    } else {
        format!(
            "The run has no arm {}: {} of {}'s {} arms are reported.\n\n",
            missing
                .iter()
                .map(|a| format!("`{a}`"))
                .collect::<Vec<_>>()
                .join(", "),
            arms.len(),
            table,
            t.arms.len()
        )
    };
    Ok(format!(
        "# {table}: ours against the paper\n\nRun `{}`; paper: {}. Cells are mean (SD) across patients; diff = ours - paper. Our glucose rows on {}; the paper's on CGM.\n\n{absent}{}\n## Verdicts on ordering\n\n{verdicts}",
        run.display(),
        published.source,
        crate::run::recorded_outcome_signal(run).label(),
        markdown::table(&header, &rows)
    ))
}

fn published_table<'a>(
    published: &'a Published,
    table: &str,
) -> Result<&'a PublishedTable, InputError> {
    published.tables.get(table).ok_or_else(|| {
        InputError::arg(
            "--table",
            format!(
                "the published file has no table `{table}` (it has {})",
                published.table_names()
            ),
        )
    })
}

/// The table's cells in the order of our outcome columns, which is the paper's row order.
fn paper_order(t: &PublishedTable) -> impl Iterator<Item = (&'static str, &Vec<[f64; 2]>)> {
    crate::metrics::COLUMNS
        .iter()
        .filter_map(|c| t.cells.get(*c).map(|v| (*c, v)))
}

/// The table under a calibration (its `predictions.csv`), as a Markdown section: per cell and
/// arm, the best setting's value and [min, max] over the ensemble, and whether the published
/// value falls inside; the protocol's anchors marked as such.
pub(crate) fn bands_section(
    calibration: &Path,
    published: &Published,
    table: &str,
) -> Result<String, InputError> {
    let t = published_table(published, table)?;
    let path = calibration.join("predictions.csv");
    let csv = CsvFile::read(&path)?;
    let col = |name: &str| csv.require(name);
    let (ct, ca, cc) = (col("table")?, col("arm")?, col("cell")?);
    let (cb, cmin, cmax, cin) = (
        col("best")?,
        col("min")?,
        col("max")?,
        col("published_inside")?,
    );
    let canchor = col("anchor")?;
    let mut cells: BTreeMap<(String, String), String> = BTreeMap::new();
    let (mut inside, mut known) = (0, 0);
    for row in csv.rows.iter().filter(|r| r.fields[ct] == table) {
        let f = |i: usize| row.fields[i].as_str();
        let text = if f(cb).is_empty() {
            "-".to_string()
        } else {
            let num = |s: &str| s.parse::<f64>().map_or("-".into(), |v| format!("{v:.2}"));
            let anchor = f(canchor) == "yes";
            let verdict = match f(cin) {
                _ if anchor => "(anchor)",
                "yes" => "inside",
                "no" => "**outside**",
                _ => "-",
            };
            known += usize::from(!anchor && f(cin) != "-");
            inside += usize::from(!anchor && f(cin) == "yes");
            format!(
                "{} [{}, {}] {verdict}",
                num(f(cb)),
                num(f(cmin)),
                num(f(cmax))
            )
        };
        cells.insert((f(ca).to_string(), f(cc).to_string()), text);
    }
    let name = calibration
        .file_name()
        .map_or("calibration".into(), |n| n.to_string_lossy().to_string());
    let mut header = vec!["".to_string()];
    header.extend(t.arms.iter().map(|a| format!("{a}: best [min, max]")));
    let rows: Vec<Vec<String>> = paper_order(t)
        .map(|(c, published_cells)| {
            let mut r = vec![format!("{} `{c}`", crate::table::schema::label(c))];
            for (i, a) in t.arms.iter().enumerate() {
                r.push(
                    cells
                        .get(&(a.clone(), c.to_string()))
                        .cloned()
                        .unwrap_or_else(|| format!("- (paper {:.2})", published_cells[i][0])),
                );
            }
            r
        })
        .collect();
    Ok(format!(
        "\n## Under calibration `{name}`\n\nFrom `{}`: every cell as that protocol's best setting's value and [min, max] over its ensemble, and whether the paper's value falls inside; cells marked (anchor) were fitted. {inside} of {known} predicted cells inside.\n\n{}{}",
        path.display(),
        markdown::table(&header, &rows),
        gains_section(calibration, table)?
    ))
}

/// Each arm's TIR gain over insulin-only under a calibration (its `gains.csv`, when it has
/// one), beside the paper's gain and the clinical direction (+).
fn gains_section(calibration: &Path, table: &str) -> Result<String, InputError> {
    let path = calibration.join("gains.csv");
    if !path.is_file() {
        return Ok(String::new());
    }
    let csv = CsvFile::read(&path)?;
    let col = |name: &str| csv.require(name);
    let (ct, ca, cb, cmin, cmax, cp, cs) = (
        col("table")?,
        col("arm")?,
        col("best")?,
        col("min")?,
        col("max")?,
        col("published")?,
        col("sign")?,
    );
    let num = |s: &str| s.parse::<f64>().map_or("-".into(), |v| format!("{v:+.2}"));
    let rows: Vec<Vec<String>> = csv
        .rows
        .iter()
        .filter(|r| r.fields[ct] == table)
        .map(|r| {
            let f = |i: usize| r.fields[i].as_str();
            vec![
                format!("`{}`", f(ca)),
                format!("{} [{}, {}]", num(f(cb)), num(f(cmin)), num(f(cmax))),
                num(f(cp)),
                f(cs).to_string(),
                "+".to_string(),
            ]
        })
        .collect();
    if rows.is_empty() {
        return Ok(String::new());
    }
    Ok(format!(
        "\nTIR gain over insulin-only, percentage points (`{}`):\n\n{}",
        path.display(),
        markdown::table(
            &[
                "arm".into(),
                "ours: best [min, max]".into(),
                "paper".into(),
                "sign (every member)".into(),
                "clinical direction".into(),
            ],
            &rows,
        )
    ))
}
