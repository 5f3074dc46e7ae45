//! What a calibration's predictions say about the paper's question, member by member: each
//! arm's gain in time in range over its table's first arm (insulin-only in the paper's
//! tables, the control arm in the validation suite's; the best setting's gain and the band
//! over the members run, beside the published gain and the clinical direction), and
//! which insulin-only cells separate the members in which pramlintide helps from those in
//! which it does not (calibration/README.md, "Reading a report").

use super::{Outcome, Prediction};

/// The cell a gain is measured on.
pub(crate) const GAIN_CELL: &str = crate::metrics::columns::TIR;
/// The arm whose gain splits the members into "helps" and "does not" (the paper's headline:
/// the 6:1 co-formulation with a pramlintide-aware MPC).
pub(crate) const SPLIT_ARM: (&str, &str) = ("table3", "fixed_ratio_6_aware");

/// One arm's time-in-range gain over insulin-only, percentage points.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Gain {
    pub table: String,
    pub arm: String,
    pub best: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
    /// The paper's gain (its two published cells' difference).
    pub published: f64,
}

/// The arm every gain in `table` is taken against: the table's first arm (the predictions
/// come in the published table's arm order).
pub fn baseline<'a>(o: &'a Outcome, table: &str) -> Option<&'a str> {
    o.predictions
        .iter()
        .find(|p| p.table == table)
        .map(|p| p.arm.as_str())
}

fn find<'a>(o: &'a Outcome, table: &str, arm: &str, cell: &str) -> Option<&'a Prediction> {
    o.predictions
        .iter()
        .find(|p| p.table == table && p.arm == arm && p.cell == cell)
}

/// Per member, `arm`'s gain over its table's first arm (`None` where either is unknown).
fn member_gains(o: &Outcome, table: &str, arm: &str) -> Option<(Vec<Option<f64>>, f64)> {
    let base = find(o, table, baseline(o, table)?, GAIN_CELL)?;
    let with = find(o, table, arm, GAIN_CELL)?;
    let gains = with
        .per_member
        .iter()
        .zip(&base.per_member)
        .map(|(a, b)| Some((*a)? - (*b)?))
        .collect();
    Some((gains, with.published - base.published))
}

/// The gain of every predicted arm but insulin-only, in table order.
pub(crate) fn gains(o: &Outcome) -> Vec<Gain> {
    // The best setting's position among the members run.
    let best_member = o
        .best
        .and_then(|b| o.predicted_members.iter().position(|&m| m == b));
    let mut arms: Vec<(&str, &str)> = Vec::new();
    for p in &o.predictions {
        if p.cell == GAIN_CELL && Some(p.arm.as_str()) != baseline(o, &p.table) {
            arms.push((&p.table, &p.arm));
        }
    }
    arms.into_iter()
        .filter_map(|(table, arm)| {
            let (g, published) = member_gains(o, table, arm)?;
            let known: Vec<f64> = g.iter().flatten().copied().collect();
            Some(Gain {
                table: table.into(),
                arm: arm.into(),
                best: best_member.and_then(|k| g.get(k).copied().flatten()),
                min: known.iter().copied().reduce(f64::min),
                max: known.iter().copied().reduce(f64::max),
                published,
            })
        })
        .collect()
}

/// The sign every member's gain agrees on: "+", "-", "0", or "mixed" (also with no member).
pub(crate) fn agreed_sign(g: &Gain) -> &'static str {
    match (g.min, g.max) {
        (Some(lo), _) if lo > 0.0 => "+",
        (_, Some(hi)) if hi < 0.0 => "-",
        (Some(lo), Some(hi)) if lo == 0.0 && hi == 0.0 => "0",
        _ => "mixed",
    }
}

/// One insulin-only cell's mean over the members where pramlintide helps and where it does
/// not.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Discriminant {
    pub cell: String,
    pub anchor: bool,
    pub helps: Option<f64>,
    pub does_not: Option<f64>,
    pub published: f64,
}

/// Members split by the sign of [`SPLIT_ARM`]'s gain: (members where it helps, where it does
/// not), and each insulin-only cell of that table in both groups.
pub(crate) fn discriminants(o: &Outcome) -> Option<((usize, usize), Vec<Discriminant>)> {
    let (gains, _) = member_gains(o, SPLIT_ARM.0, SPLIT_ARM.1)?;
    let helps: Vec<bool> = gains.iter().map(|g| g.is_some_and(|g| g > 0.0)).collect();
    let n_helps = helps.iter().filter(|h| **h).count();
    let groups = (n_helps, helps.len() - n_helps);
    let mean = |v: &[f64]| (!v.is_empty()).then(|| crate::stats::mean(v));
    let rows = o
        .predictions
        .iter()
        .filter(|p| p.table == SPLIT_ARM.0 && Some(p.arm.as_str()) == baseline(o, SPLIT_ARM.0))
        .map(|p| {
            let pick = |want: bool| -> Vec<f64> {
                p.per_member
                    .iter()
                    .zip(&helps)
                    .filter(|(_, h)| **h == want)
                    .filter_map(|(v, _)| *v)
                    .collect()
            };
            Discriminant {
                cell: p.cell.clone(),
                anchor: p.anchor,
                helps: mean(&pick(true)),
                does_not: mean(&pick(false)),
                published: p.published,
            }
        })
        .collect();
    Some((groups, rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pred(table: &str, arm: &str, cell: &str, published: f64, v: &[f64]) -> Prediction {
        Prediction {
            table: table.into(),
            arm: arm.into(),
            cell: cell.into(),
            published,
            best: v.first().copied(),
            min: None,
            max: None,
            members: v.len(),
            anchor: false,
            per_member: v.iter().map(|x| Some(*x)).collect(),
        }
    }

    fn outcome(predictions: Vec<Prediction>) -> Outcome {
        Outcome {
            screen: Vec::new(),
            evaluations: Vec::new(),
            ensemble: Vec::new(),
            best: Some(1),
            predicted_members: vec![1, 2, 3],
            predictions,
            sensitivity: Vec::new(),
        }
    }

    #[test]
    fn gains_are_member_by_member_differences_and_split_the_members() {
        let o = outcome(vec![
            pred(
                "table3",
                "insulin_only",
                "pct_70_180",
                64.0,
                &[60.0, 70.0, 66.0],
            ),
            pred(
                "table3",
                "insulin_only",
                "pct_below_70",
                0.1,
                &[0.5, 0.1, 0.2],
            ),
            pred(
                "table3",
                "fixed_ratio_6_aware",
                "pct_70_180",
                91.0,
                &[68.0, 65.0, 67.0],
            ),
        ]);
        let g = gains(&o);
        assert_eq!(g.len(), 1);
        assert_eq!(
            (g[0].best, g[0].min, g[0].max),
            (Some(8.0), Some(-5.0), Some(8.0))
        );
        assert!((g[0].published - 27.0).abs() < 1e-12);
        let ((helps, not), rows) = discriminants(&o).unwrap();
        assert_eq!((helps, not), (2, 1));
        let tir = rows.iter().find(|r| r.cell == "pct_70_180").unwrap();
        assert_eq!((tir.helps, tir.does_not), (Some(63.0), Some(70.0)));
        let low = rows.iter().find(|r| r.cell == "pct_below_70").unwrap();
        assert_eq!(low.does_not, Some(0.1));
    }
}
