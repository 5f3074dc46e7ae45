//! The population a twin is drawn from: the UVA/Padova patients simglucose ships
//! (`cohorts/uva_padova_30.csv`, built into the program; or another UVA/Padova cohort given
//! with `--population`), which gives the base patient and the prior (docs/twin.md, "Prior").

use super::parameters::{N, NAMES};
use crate::cohort::{Physiology, VirtualPatient};
use crate::error::InputError;
use crate::plant::uva_padova::UvaPadovaParams;
use std::path::Path;

/// The shipped cohort's name, as errors and the fit report give it.
pub(crate) const SHIPPED: &str = "cohorts/uva_padova_30.csv";

/// The 30 patients simglucose ships, read from the copy built into the program.
pub(crate) fn shipped() -> Result<Vec<VirtualPatient>, InputError> {
    let bytes = include_bytes!("../../cohorts/uva_padova_30.csv");
    let csv = crate::csv_input::CsvFile::parse(Path::new(SHIPPED), bytes)?;
    crate::cohort::uva_padova::load(Path::new(SHIPPED), &csv)
}

/// A population's UVA/Padova parameters, by patient id.
pub(crate) fn params(
    cohort: &[VirtualPatient],
    path: &Path,
) -> Result<Vec<(String, UvaPadovaParams)>, InputError> {
    let out: Vec<(String, UvaPadovaParams)> = cohort
        .iter()
        .filter_map(|p| match &p.physiology {
            Physiology::UvaPadova(u) => Some((p.id.clone(), (**u).clone())),
            Physiology::Ohsu(_) => None,
        })
        .collect();
    if out.len() < 2 {
        return Err(InputError::new(
            path,
            "(file)",
            "a twin's population must be a UVA/Padova cohort of at least 2 patients (its spread is the prior)",
        ));
    }
    Ok(out)
}

/// The base patient: `id` if given, else the population's patient nearest in weight.
pub(crate) fn base<'a>(
    population: &'a [(String, UvaPadovaParams)],
    id: Option<&str>,
    weight_kg: f64,
) -> Result<&'a (String, UvaPadovaParams), InputError> {
    match id {
        Some(id) => population.iter().find(|(i, _)| i == id).ok_or_else(|| {
            InputError::arg(
                "--base",
                format!("`{id}` is not a patient of the population"),
            )
        }),
        None => Ok(population
            .iter()
            .min_by(|a, b| {
                (a.1.bw_kg - weight_kg)
                    .abs()
                    .total_cmp(&(b.1.bw_kg - weight_kg).abs())
                    .then_with(|| a.0.cmp(&b.0))
            })
            .expect("at least 2 patients")),
    }
}

/// How many SDs either side of its centre the prior reaches: beyond, a twin is not one of
/// the population's kind (and a degenerate record, flat or at a sensor's limit, would
/// otherwise send the sampler to absurd values the model cannot simulate).
pub(crate) const SUPPORT_SD: f64 = 4.0;

/// A normal prior on each log coordinate of the identified parameters, truncated.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Prior {
    pub mean: [f64; N],
    pub sd: [f64; N],
}

/// The log-SD of the prior on basal glucose. The shipped patients' Gb all lie within about
/// 10 % of 140 mg/dL (a log-SD of 0.04), far narrower than people's fasting glucose; a log-SD
/// of 0.3 (5-95 %: about 0.6-1.6 x the centre) lets the record decide.
const BASAL_GLUCOSE_LOG_SD: f64 = 0.3;

/// The log-SD of the prior on start glucose, centred on the record's first reading (which
/// may come hours after the start: a CGM's warm-up): 0.3, as basal glucose's.
const START_GLUCOSE_LOG_SD: f64 = 0.3;

/// The SD of a CGM reading about the model's glucose, before the record is seen: a median
/// of 10 mg/dL (sensor error of about 5-10 % MARD, and model error), within a factor of
/// about 2.7 either way (log-SD 0.5).
const CGM_SD_PRIOR_MG_DL: (f64, f64) = (10.0, 0.5);

impl Prior {
    /// The prior of a twin of `base` in `population`: each multiplier's log centred on 1 (the
    /// base's own value) with the population's SD of the log of that parameter (Vmx for
    /// insulin sensitivity, kabs, kmax); the log of basal glucose centred on the population's
    /// mean log Gb with the wider SD above; the log of start glucose centred on the record's
    /// first reading; the CGM error as above.
    /// A population whose parameter has no spread (or is not positive) gives no prior: the
    /// error names `path` and the column.
    pub(crate) fn of(
        population: &[(String, UvaPadovaParams)],
        path: &Path,
        first_reading_mg_dl: f64,
    ) -> Result<Prior, InputError> {
        let spread = |column: &str, f: &dyn Fn(&UvaPadovaParams) -> f64| {
            let logs: Vec<f64> = population.iter().map(|(_, p)| f(p).ln()).collect();
            let (m, s) = (crate::stats::mean(&logs), crate::stats::sd(&logs));
            if m.is_finite() && s.is_finite() && s > 1e-6 {
                Ok((m, s))
            } else {
                Err(InputError::new(
                    path,
                    column,
                    "must be positive and vary across the population: its spread is the twin's prior",
                ))
            }
        };
        let (_, si) = spread("Vmx", &|p| p.vmx)?;
        let (_, kabs) = spread("kabs", &|p| p.kabs)?;
        let (_, kmax) = spread("kmax", &|p| p.kmax)?;
        let gb_mean = crate::stats::mean(
            &population
                .iter()
                .map(|(_, p)| p.gb.ln())
                .collect::<Vec<_>>(),
        );
        if !(gb_mean.is_finite() && (20.0..=400.0).contains(&gb_mean.exp())) {
            return Err(InputError::new(
                path,
                "Gb",
                "the population's basal glucose must lie within 20-400 mg/dL",
            ));
        }
        Ok(Prior {
            mean: [
                0.0,
                0.0,
                0.0,
                gb_mean,
                first_reading_mg_dl.ln(),
                CGM_SD_PRIOR_MG_DL.0.ln(),
            ],
            sd: [
                si,
                kabs,
                kmax,
                BASAL_GLUCOSE_LOG_SD,
                START_GLUCOSE_LOG_SD,
                CGM_SD_PRIOR_MG_DL.1,
            ],
        })
    }

    /// Log density up to a constant, at log coordinates `z`: normal, truncated at
    /// [`SUPPORT_SD`] SDs either side of its centre (-inf beyond).
    pub(crate) fn log_density(&self, z: &[f64]) -> f64 {
        let mut sum = 0.0;
        for (z, (m, s)) in z.iter().zip(self.mean.iter().zip(&self.sd)) {
            let d = (z - m) / s;
            if d.is_nan() || d.abs() > SUPPORT_SD {
                return f64::NEG_INFINITY;
            }
            sum -= 0.5 * d * d;
        }
        sum
    }

    /// Is coordinate `i` of `z` within 1 % of its support's edge?
    pub(crate) fn at_edge(&self, z: &[f64], i: usize) -> bool {
        ((z[i] - self.mean[i]) / self.sd[i]).abs() >= 0.99 * SUPPORT_SD
    }

    /// Rows `name, median, 5 %, 95 %` on the natural scale, for the fit report.
    pub(crate) fn intervals(&self) -> Vec<(&'static str, f64, f64, f64)> {
        const Z90: f64 = 1.644_853_626_951_472_2;
        NAMES
            .iter()
            .enumerate()
            .map(|(i, n)| {
                let (m, s) = (self.mean[i], self.sd[i]);
                (*n, m.exp(), (m - Z90 * s).exp(), (m + Z90 * s).exp())
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_shipped_population_gives_a_prior_with_spread_and_a_base_by_weight() {
        let cohort = super::shipped().unwrap();
        let pop = super::params(&cohort, std::path::Path::new(super::SHIPPED)).unwrap();
        assert_eq!(pop.len(), 30);
        let prior = super::Prior::of(&pop, std::path::Path::new(super::SHIPPED), 130.0).unwrap();
        assert!(prior.log_density(&prior.mean) == 0.0);
        let mut far = prior.mean;
        far[2] += 4.01 * prior.sd[2];
        assert_eq!(prior.log_density(&far), f64::NEG_INFINITY);
        let one = [pop[0].clone(), pop[0].clone()];
        let e = super::Prior::of(&one, std::path::Path::new("same.csv"), 130.0).unwrap_err();
        assert!(
            e.to_string().contains("same.csv") && e.to_string().contains("Vmx"),
            "{e}"
        );
        for s in prior.sd {
            assert!(s > 0.05 && s < 2.0, "{s}");
        }
        let g = prior.mean[3].exp();
        assert!((100.0..200.0).contains(&g), "{g}");
        let (id, p) = super::base(&pop, None, 200.0).unwrap();
        assert!(pop.iter().all(|(_, q)| q.bw_kg <= p.bw_kg), "{id}");
        assert_eq!(
            super::base(&pop, Some("child#003"), 200.0).unwrap().0,
            "child#003"
        );
        assert!(super::base(&pop, Some("nobody"), 70.0).is_err());
    }
}
