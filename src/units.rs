//! Unit conversions shared by every model, with the constants of the OHSU code so that our
//! numbers can be compared with the authors'.

/// mg/dL per mmol/L of glucose (the OHSU code uses 18, not 18.016).
pub(crate) const MG_DL_PER_MMOL_L: f64 = 18.0;
/// Grams of carbohydrate per mmol of glucose (OHSU: 0.18 g/mmol).
pub(crate) const G_PER_MMOL_GLUCOSE: f64 = 0.18;
/// mU per U of insulin.
pub(crate) const MU_PER_U: f64 = 1000.0;
/// pg per mcg of pramlintide (forgetting it makes the drug do nothing).
pub(crate) const PG_PER_MCG: f64 = 1.0e6;
/// Minutes per control period: the CGM sample and pump command interval.
pub const CONTROL_PERIOD_MIN: u32 = 5;
/// Minutes per day.
pub(crate) const MIN_PER_DAY: u32 = 1440;
