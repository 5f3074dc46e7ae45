//! The outcome columns, named once: each column's name in the tables (an interface users
//! script against), its label in the paper's Table 3 wording (summary.md, `make paper`,
//! calibration.md), its short label (the HTML report, `trial safety`) and its unit. The
//! definitions of the quantities are in the parent module's header.

/// One outcome column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutcomeColumn {
    pub name: &'static str,
    pub label: &'static str,
    pub short: &'static str,
    /// "" for a dimensionless index (LBGI, a sensitivity).
    pub unit: &'static str,
}

const fn col(
    name: &'static str,
    label: &'static str,
    short: &'static str,
    unit: &'static str,
) -> OutcomeColumn {
    OutcomeColumn {
        name,
        label,
        short,
        unit,
    }
}

/// Time in range, 70-180 mg/dL: the column most code asks for by name.
pub const TIR: &str = "pct_70_180";
pub(crate) const BELOW_54: &str = "pct_below_54";
pub(crate) const BELOW_70: &str = "pct_below_70";
pub(crate) const ABOVE_180: &str = "pct_above_180";
pub(crate) const ABOVE_250: &str = "pct_above_250";

/// Every outcome column, in the tables' order.
pub(crate) const OUTCOME_COLUMNS: [OutcomeColumn; 22] = [
    col(BELOW_54, "Very low (<54 mg/dL), %", "% < 54 mg/dL", "%"),
    col(BELOW_70, "Low (<70 mg/dL), %", "% < 70 mg/dL", "%"),
    col(
        TIR,
        "In range (70-180 mg/dL), %",
        "% 70-180 mg/dL (TIR)",
        "%",
    ),
    col(ABOVE_180, "High (>180 mg/dL), %", "% > 180 mg/dL", "%"),
    col(ABOVE_250, "Very high (>250 mg/dL), %", "% > 250 mg/dL", "%"),
    col("lbgi", "LBGI", "LBGI", ""),
    col("hbgi", "HBGI", "HBGI", ""),
    col(
        "mean_mg_dl",
        "Mean CGM, mg/dL",
        "mean glucose, mg/dL",
        "mg/dL",
    ),
    col("sd_mg_dl", "SD CGM, mg/dL", "SD, mg/dL", "mg/dL"),
    col("cv_pct", "CV, %", "CV, %", "%"),
    col("gmi_pct", "GMI, %", "GMI, %", "%"),
    col(
        "low_events_per_day",
        "Low events / day",
        "low events/day",
        "1/day",
    ),
    col(
        "rescues_per_day",
        "Rescue treatments / day",
        "rescues/day",
        "1/day",
    ),
    col(
        "insulin_u_per_day",
        "Total daily insulin, U",
        "insulin, U/day",
        "U/day",
    ),
    col(
        "pramlintide_mcg_per_day",
        "Total daily pramlintide, mcg",
        "pramlintide, mcg/day",
        "mcg/day",
    ),
    col(
        "controller_fallbacks_per_day",
        "Controller fallbacks / day",
        "fallbacks/day",
        "1/day",
    ),
    col("mdd_sensitivity", "MDD sensitivity", "MDD sensitivity", ""),
    col("mdd_fp_per_day", "MDD FP / day", "MDD FP/day", "1/day"),
    col("mdd_u_per_day", "MDD units / day", "MDD U/day", "U/day"),
    col(
        "mdd_delay_min",
        "MDD detection delay, min",
        "MDD delay, min",
        "min",
    ),
    col(
        "mdd_carb_error_g",
        "MDD carbohydrate error, g",
        "MDD carb error, g",
        "g",
    ),
    col(
        "mdd_carb_rel_rmse",
        "MDD carbohydrate relative RMS error",
        "MDD carb relative RMSE",
        "",
    ),
];

/// The columns' names, in order.
pub const COLUMNS: [&str; OUTCOME_COLUMNS.len()] = {
    let mut names = [""; OUTCOME_COLUMNS.len()];
    let mut i = 0;
    while i < names.len() {
        names[i] = OUTCOME_COLUMNS[i].name;
        i += 1;
    }
    names
};

/// The column named `name`, if it is an outcome column.
pub fn column(name: &str) -> Option<&'static OutcomeColumn> {
    OUTCOME_COLUMNS.iter().find(|c| c.name == name)
}

/// The Table 3 label of an outcome column ("" for another name).
pub fn label(name: &str) -> &'static str {
    column(name).map_or("", |c| c.label)
}

/// The short label of an outcome column (the name itself for another name).
pub(crate) fn short_label(name: &str) -> &str {
    column(name).map_or(name, |c| c.short)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_snake_case_and_every_column_is_labelled() {
        for (i, c) in OUTCOME_COLUMNS.iter().enumerate() {
            assert!(
                c.name
                    .chars()
                    .all(|ch| ch.is_ascii_lowercase() || ch.is_ascii_digit() || ch == '_'),
                "{}",
                c.name
            );
            assert!(!c.label.is_empty() && !c.short.is_empty(), "{}", c.name);
            assert!(
                OUTCOME_COLUMNS[..i].iter().all(|d| d.name != c.name),
                "{}",
                c.name
            );
        }
        // By position where a const needs one (`safety::MEASURES`).
        assert_eq!(
            [COLUMNS[0], COLUMNS[1], COLUMNS[2]],
            [BELOW_54, BELOW_70, TIR]
        );
        assert_eq!(label(TIR), "In range (70-180 mg/dL), %");
        assert_eq!(label("no_such_column"), "");
        assert_eq!(short_label("severe_events"), "severe_events");
    }
}
