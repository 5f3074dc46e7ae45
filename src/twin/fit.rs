//! `trial twin fit`: a UVA/Padova twin of a person's record, found by maximum a posteriori
//! (Nelder-Mead) and sampled from its posterior by the ensemble sampler (docs/twin.md,
//! "Fitting"). The posterior is the population's prior ([`super::population::Prior`]) times
//! the record's likelihood: every CGM reading normal about the twin's CGM-site glucose with
//! the fitted SD.

use super::parameters::{MAX_RATE_PER_MIN, N, Theta, TwinError, twin_params};
use super::population::{Prior, SUPPORT_SD};
use super::record::Record;
use super::replay::{Agreement, Inputs, agreement, band, readings, replay};
use super::sampler::{self, Chains, Plan};
use crate::cohort::{Physiology, Therapy, VirtualPatient};
use crate::plant::uva_padova::UvaPadovaParams;
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};
use rayon::prelude::*;

/// How a fit goes.
#[derive(Clone, Debug)]
pub struct FitOptions {
    pub weight_kg: f64,
    /// Posterior draws kept (the twin cohort's patients).
    pub draws: usize,
    pub walkers: usize,
    pub burn_in: usize,
    pub iterations: usize,
    pub seed: u64,
}

impl FitOptions {
    pub const DEFAULT_DRAWS: usize = 1000;
    pub const DEFAULT_WALKERS: usize = 32;
    pub const DEFAULT_BURN_IN: usize = 1000;
    pub const DEFAULT_ITERATIONS: usize = 2000;
}

/// A fitted twin.
#[derive(Clone, Debug)]
pub(crate) struct Fit {
    pub base_id: String,
    pub base: UvaPadovaParams,
    pub prior: Prior,
    pub map: Theta,
    pub map_log_posterior: f64,
    pub map_evaluations: usize,
    pub draws: Vec<(Theta, f64)>,
    pub chains: Chains,
    /// The MAP twin's glucose at every bin, and the draws' 5, 50 and 95 % at every bin.
    pub map_glucose: Vec<f64>,
    pub band: Vec<[f64; 3]>,
    pub map_agreement: Agreement,
    pub median_agreement: Agreement,
    pub therapy: Therapy,
    pub inputs: Inputs,
}

/// The posterior of a twin of `base` for `record`.
struct Posterior<'a> {
    base: &'a UvaPadovaParams,
    prior: &'a Prior,
    inputs: &'a Inputs,
    readings: Vec<(usize, f64)>,
    weight_kg: f64,
}

impl Posterior<'_> {
    fn params(&self, theta: Theta) -> Result<UvaPadovaParams, TwinError> {
        twin_params(
            self.base,
            self.weight_kg,
            self.inputs.steady_basal_u_per_h,
            theta,
        )
    }

    /// Log posterior density at log coordinates `z`, up to a constant; -inf where the twin
    /// cannot be simulated.
    fn log_density(&self, z: &[f64]) -> f64 {
        let theta = Theta::from_log(z);
        let Ok(p) = self.params(theta) else {
            return f64::NEG_INFINITY;
        };
        let Ok(g) = replay(&p, self.inputs) else {
            return f64::NEG_INFINITY;
        };
        let sd = theta.cgm_sd_mg_dl;
        let sum_sq: f64 = self
            .readings
            .iter()
            .map(|&(k, y)| ((y - g[k]) / sd).powi(2))
            .sum();
        let ll = -0.5 * sum_sq - self.readings.len() as f64 * sd.ln();
        let lp = ll + self.prior.log_density(z);
        if lp.is_finite() {
            lp
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// The twin's patient at `theta`, as a cohort row.
pub(crate) fn patient(fit: &Fit, id: String, theta: Theta, weight_kg: f64) -> VirtualPatient {
    let p = twin_params(&fit.base, weight_kg, fit.inputs.steady_basal_u_per_h, theta)
        .expect("every kept draw made a patient");
    VirtualPatient {
        id,
        physiology: Physiology::UvaPadova(Box::new(p)),
        therapy: fit.therapy.clone(),
    }
}

/// The therapy the record shows: its mean basal rate, its total daily insulin, its
/// carbohydrate per bolus unit (or the 500 rule when it has no meal boluses) and the 1800
/// rule's correction factor.
pub(crate) fn record_therapy(inputs: &Inputs, record: &Record) -> Therapy {
    let days = inputs.bins() as f64 * f64::from(CONTROL_PERIOD_MIN) / f64::from(MIN_PER_DAY);
    let tdd = inputs.insulin_u.iter().sum::<f64>() / days;
    let carbs: f64 = record.carbs_g.iter().sum();
    let bolus: f64 = record.bolus_u.iter().sum();
    Therapy {
        tdir_u_per_day: tdd,
        basal_u_per_h: inputs.steady_basal_u_per_h,
        icr_g_per_u: if carbs > 0.0 && bolus > 0.0 {
            carbs / bolus
        } else {
            500.0 / tdd
        },
        cf_mg_dl_per_u: 1800.0 / tdd,
    }
}

/// Why a record cannot be fitted: the record's column (or `(record)`) and the reason.
pub(crate) type Refusal = (&'static str, String);

/// Fits a twin of `base` (a patient of the population behind `prior`) to `record`.
pub(crate) fn fit(
    record: &Record,
    base_id: &str,
    base: &UvaPadovaParams,
    prior: Prior,
    options: &FitOptions,
) -> Result<Fit, Refusal> {
    let inputs = Inputs::of(record).ok_or((
        "basal_u_per_h",
        "the record has no basal_u_per_h column: a twin needs the basal rate".to_string(),
    ))?;
    if inputs.steady_basal_u_per_h.is_nan() || inputs.steady_basal_u_per_h <= 0.0 {
        return Err((
            "basal_u_per_h",
            format!(
                "the record's mean basal rate is {} U/h; the twin's steady state \
             holds at it, so it must be positive",
                inputs.steady_basal_u_per_h
            ),
        ));
    }
    let readings = readings(record, 0);
    if readings.len() < 12 {
        return Err((
            "cgm_mg_dl",
            format!(
                "the record has {} CGM reading(s); a twin needs at least 12 (an hour)",
                readings.len()
            ),
        ));
    }
    let post = Posterior {
        base,
        prior: &prior,
        inputs: &inputs,
        readings,
        weight_kg: options.weight_kg,
    };
    // MAP: Nelder-Mead in the unit cube spanning the prior's support (its centre +-
    // SUPPORT_SD SDs), started at the prior's centre with basal glucose at the first
    // reading, and restarted once from its best point.
    let to_z = |u: &[f64]| -> Vec<f64> {
        (0..N)
            .map(|i| prior.mean[i] + prior.sd[i] * SUPPORT_SD * (2.0 * u[i] - 1.0))
            .collect()
    };
    let mut evaluations = 0usize;
    let mut objective = |u: &[f64]| {
        evaluations += 1;
        -post.log_density(&to_z(u))
    };
    let first = post.readings[0].1.ln();
    let to_u = |i: usize, z: f64| {
        (0.5 + (z - prior.mean[i]) / (2.0 * SUPPORT_SD * prior.sd[i])).clamp(0.0, 1.0)
    };
    let mut start = vec![0.5; N];
    start[3] = to_u(3, first);
    // A base whose own gut or stomach is faster than a twin may be (MAX_RATE_PER_MIN)
    // starts with it slowed to 90 % of the cap.
    let cap = |rate: f64| (0.9 * MAX_RATE_PER_MIN / rate).ln().min(0.0);
    start[1] = start[1].min(to_u(1, cap(base.kabs)));
    start[2] = start[2].min(to_u(2, cap(base.kmax.max(base.kmin))));
    let (u, _) = crate::calibrate::search::nelder_mead(&start, 0.1, 1500, &mut objective);
    let (u, neg) = crate::calibrate::search::nelder_mead(&u, 0.02, 1000, &mut objective);
    if !neg.is_finite() {
        return Err((
            "(record)",
            "no point of the prior's range gives a twin that can be simulated".into(),
        ));
    }
    let z_map = to_z(&u);
    let map = Theta::from_log(&z_map);

    // The posterior: walkers started in a small ball about the MAP point.
    let mut rng = crate::rng::Rng::from_seed(options.seed);
    // A start point outside the support (the MAP may lie on its edge) is drawn again; after
    // 100 tries the walker starts at the MAP point itself, whose density is finite.
    let start: Vec<Vec<f64>> = (0..options.walkers)
        .map(|_| {
            for _ in 0..100 {
                let z: Vec<f64> = (0..N)
                    .map(|i| z_map[i] + 0.01 * prior.sd[i] * rng.normal())
                    .collect();
                if post.log_density(&z).is_finite() {
                    return z;
                }
            }
            z_map.clone()
        })
        .collect();
    let plan = Plan {
        walkers: options.walkers,
        burn_in: options.burn_in,
        iterations: options.iterations,
        seed: crate::rng::mix(options.seed, 1),
    };
    let chains = sampler::run(plan, start, &|z| post.log_density(z));
    let draws: Vec<(Theta, f64)> = chains
        .draws(options.draws)
        .into_iter()
        .map(|(z, lp)| (Theta::from_log(&z), lp))
        .collect();

    let glucose = |theta: Theta| -> Vec<f64> {
        replay(&post.params(theta).expect("a finite density"), &inputs).expect("simulated before")
    };
    let map_glucose = glucose(map);
    let replays: Vec<Vec<f64>> = draws.par_iter().map(|(t, _)| glucose(*t)).collect();
    let band = band(&replays);
    let median: Vec<f64> = band.iter().map(|b| b[1]).collect();
    Ok(Fit {
        base_id: base_id.to_string(),
        base: base.clone(),
        map_agreement: agreement(&post.readings, &map_glucose),
        median_agreement: agreement(&post.readings, &median),
        map_log_posterior: -neg,
        map_evaluations: evaluations,
        therapy: record_therapy(&inputs, record),
        prior,
        map,
        draws,
        chains,
        map_glucose,
        band,
        inputs,
    })
}
