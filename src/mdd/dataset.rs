//! `trial mdd dataset`: labelled windows from simulated patients. One row per patient and
//! 5-min step: the detector's features at that step (`closed_loop::meal_detector::features`,
//! from the CGM and delivered insulin of the run), and two labels: `label_meal` = 1 when an
//! eating event started in the last 45 minutes (t - 45 <= meal < t, the scoring window), and
//! `label_carbs_g`, the grams of those events (0 otherwise).

use crate::closed_loop::Trace;
use crate::closed_loop::meal_detector::features::{self, N_FEATURES, NAMES, WINDOW};
use crate::meals::MealEvent;
use crate::table::{ColumnData, Table};
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};

pub(crate) const LABEL_WINDOW_MIN: u32 = 45;

/// The rows of one patient's run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Rows {
    pub patient_id: Vec<String>,
    pub minutes: Vec<i64>,
    pub features: Vec<[f64; N_FEATURES]>,
    pub label_meal: Vec<f64>,
    pub label_carbs_g: Vec<f64>,
}

impl Rows {
    pub fn len(&self) -> usize {
        self.minutes.len()
    }
    pub fn is_empty(&self) -> bool {
        self.minutes.is_empty()
    }

    /// Appends the rows of one run.
    pub fn add(
        &mut self,
        patient_id: &str,
        trace: &Trace,
        meals: &[MealEvent],
        tdi_u_per_day: f64,
    ) {
        for k in 0..trace.cgm_mg_dl.len() {
            let t = k as u32 * CONTROL_PERIOD_MIN;
            let lo = k.saturating_sub(WINDOW - 1);
            let x = features::features(
                &trace.cgm_mg_dl[lo..=k],
                &trace.insulin_u[..k],
                t % MIN_PER_DAY,
                tdi_u_per_day,
            );
            let carbs: f64 = meals
                .iter()
                .filter(|m| m.minutes < t && m.minutes + LABEL_WINDOW_MIN >= t)
                .map(|m| m.carbs_g)
                .sum();
            self.patient_id.push(patient_id.to_string());
            self.minutes.push(i64::from(t));
            self.features.push(x);
            self.label_meal.push(if carbs > 0.0 { 1.0 } else { 0.0 });
            self.label_carbs_g.push(carbs);
        }
    }

    pub fn to_table(&self) -> Table {
        let mut t = Table::default();
        t.push("patient_id", ColumnData::Text(self.patient_id.clone()));
        t.push("minutes", ColumnData::Int(self.minutes.clone()));
        for (j, name) in NAMES.iter().enumerate() {
            t.push(
                name,
                ColumnData::Float(self.features.iter().map(|f| Some(f[j])).collect()),
            );
        }
        t.push(
            "label_meal",
            ColumnData::Float(self.label_meal.iter().map(|&v| Some(v)).collect()),
        );
        t.push(
            "label_carbs_g",
            ColumnData::Float(self.label_carbs_g.iter().map(|&v| Some(v)).collect()),
        );
        t
    }
}

/// Reads a dataset written by `trial mdd dataset` (features and labels only).
pub(crate) fn read_parquet(path: &std::path::Path) -> Result<Rows, crate::error::InputError> {
    let file = crate::table::parquet::ParquetFile::read(path, "")?;
    let column = |name: &str| file.complete_numbers(name);
    let cols: Vec<Vec<f64>> = NAMES.iter().map(|n| column(n)).collect::<Result<_, _>>()?;
    let label_meal = column("label_meal")?;
    let label_carbs_g = column("label_carbs_g")?;
    let n = label_meal.len();
    Ok(Rows {
        patient_id: vec![String::new(); n],
        minutes: vec![0; n],
        features: (0..n)
            .map(|i| std::array::from_fn(|j| cols[j][i]))
            .collect(),
        label_meal,
        label_carbs_g,
    })
}
