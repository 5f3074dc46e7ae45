//! A record's own inputs given to a twin: on the 5-minute grid, the carbohydrate of each
//! bin eaten at its start and the bin's insulin (its basal for 5 minutes plus its boluses)
//! delivered across it, and the twin's CGM-site glucose read at the start of each bin, where
//! the record's reading sits (docs/twin.md, "Replay").

use super::record::Record;
use crate::plant::pramlintide::GutSlowing;
use crate::plant::uva_padova::{UvaPadovaParams, UvaPadovaPlant};
use crate::plant::{CarbRoute, Plant, PlantError};
use crate::units::CONTROL_PERIOD_MIN;

/// What the twin is given, per 5-minute bin.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Inputs {
    pub carbs_g: Vec<f64>,
    pub insulin_u: Vec<f64>,
    /// The basal rate at the record's start, U/h (the twin's steady state holds at it).
    pub start_basal_u_per_h: f64,
}

impl Inputs {
    /// The record's inputs; `None` when it gives no basal rate (a twin needs one).
    pub(crate) fn of(record: &Record) -> Option<Inputs> {
        let basal = record.basal_u_per_h.as_ref()?;
        let period_h = f64::from(CONTROL_PERIOD_MIN) / 60.0;
        Some(Inputs {
            carbs_g: record.carbs_g.clone(),
            insulin_u: basal
                .iter()
                .zip(&record.bolus_u)
                .map(|(b, bolus)| b * period_h + bolus)
                .collect(),
            start_basal_u_per_h: basal[0],
        })
    }

    pub(crate) fn bins(&self) -> usize {
        self.carbs_g.len()
    }
}

/// The twin's CGM-site glucose at the start of every bin, mg/dL.
pub(crate) fn replay(params: &UvaPadovaParams, inputs: &Inputs) -> Result<Vec<f64>, PlantError> {
    let mut plant = UvaPadovaPlant::new(params.clone(), GutSlowing::Paper, 1.0);
    let mut glucose = Vec::with_capacity(inputs.bins());
    for k in 0..inputs.bins() {
        // The integrator can overshoot a glucose mass at zero by a hair; none is below 0.
        glucose.push(plant.sensed_glucose_mg_dl().max(0.0));
        if inputs.carbs_g[k] > 0.0 {
            plant.eat(inputs.carbs_g[k], CarbRoute::Meal);
        }
        plant.advance(
            k as u32 * CONTROL_PERIOD_MIN,
            CONTROL_PERIOD_MIN,
            inputs.insulin_u[k],
            0.0,
        )?;
    }
    Ok(glucose)
}
