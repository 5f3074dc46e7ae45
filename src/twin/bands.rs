//! `trial twin bands RUN`: the credible bands of a run on a twin's draws (docs/twin.md,
//! "What-if"). Each draw is one patient of the run, so an outcome's band is its 5, 50 and
//! 95 % across the patients of an arm, and an arm's effect is the draw-by-draw difference
//! from the baseline arm (paired by patient id: the same draw under both arms), with the
//! share of draws in which it is positive.

use crate::compare::Run;
use crate::table::{ColumnData, Table};

/// One row per (arm, outcome) and, with a baseline, per (other arm, outcome) of the change:
/// `arm,outcome,quantity,draws,p05,p50,p95,pct_draws_above_0` (the last empty for an outcome).
pub(crate) fn table(run: &Run, metrics: &[&str], baseline: Option<&str>) -> Table {
    let (mut arm, mut outcome, mut quantity, mut draws) = (vec![], vec![], vec![], vec![]);
    let (mut p05, mut p50, mut p95, mut above) = (vec![], vec![], vec![], vec![]);
    let mut push = |a: &str, m: &str, q: String, mut v: Vec<f64>, share: Option<f64>| {
        if v.is_empty() {
            return;
        }
        let [lo, mid, hi] = crate::stats::p05_p50_p95(&mut v);
        arm.push(a.to_string());
        outcome.push(m.to_string());
        quantity.push(q);
        draws.push(v.len() as i64);
        p05.push(Some(lo));
        p50.push(Some(mid));
        p95.push(Some(hi));
        above.push(share);
    };
    for a in &run.arms {
        for m in metrics {
            let v: Vec<f64> = run.arm_values(m, a).into_iter().map(|(_, x)| x).collect();
            push(a, m, "value".into(), v, None);
        }
    }
    if let Some(b) = baseline {
        for a in run.arms.iter().filter(|a| *a != b) {
            for m in metrics {
                let d: Vec<f64> = run
                    .paired_with(b, run, a, m)
                    .into_iter()
                    .map(|(x, y)| y - x)
                    .collect();
                let share =
                    100.0 * d.iter().filter(|x| **x > 0.0).count() as f64 / d.len().max(1) as f64;
                push(a, m, format!("change from {b}"), d, Some(share));
            }
        }
    }
    let mut t = Table::default();
    t.push("arm", ColumnData::Text(arm));
    t.push("outcome", ColumnData::Text(outcome));
    t.push("quantity", ColumnData::Text(quantity));
    t.push("draws", ColumnData::Int(draws));
    t.push("p05", ColumnData::Float(p05));
    t.push("p50", ColumnData::Float(p50));
    t.push("p95", ColumnData::Float(p95));
    t.push("pct_draws_above_0", ColumnData::Float(above));
    t
}

/// The table as Markdown, `p50 (p05 to p95)` per row.
pub(crate) fn markdown(t: &Table) -> String {
    let text = |n: &str| match t.column(n) {
        Some(ColumnData::Text(v)) => v.clone(),
        _ => unreachable!("the bands table has text column {n}"),
    };
    let num = |n: &str| match t.column(n) {
        Some(ColumnData::Float(v)) => v.clone(),
        _ => unreachable!("the bands table has number column {n}"),
    };
    let (arm, outcome, quantity) = (text("arm"), text("outcome"), text("quantity"));
    let (p05, p50, p95, above) = (num("p05"), num("p50"), num("p95"), num("pct_draws_above_0"));
    let header: Vec<String> = [
        "arm",
        "outcome",
        "",
        "median (90 % credible interval)",
        "draws above 0",
    ]
    .map(String::from)
    .to_vec();
    let rows: Vec<Vec<String>> = (0..arm.len())
        .map(|i| {
            vec![
                arm[i].clone(),
                outcome[i].clone(),
                quantity[i].clone(),
                format!(
                    "{:.2} ({:.2} to {:.2})",
                    p50[i].unwrap_or(f64::NAN),
                    p05[i].unwrap_or(f64::NAN),
                    p95[i].unwrap_or(f64::NAN)
                ),
                above[i].map_or(String::new(), |x| format!("{x:.1} %")),
            ]
        })
        .collect();
    crate::table::markdown::table(&header, &rows)
}
