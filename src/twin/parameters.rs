//! What a twin identifies from a record, and the UVA/Padova patient it makes (docs/twin.md,
//! "What is fitted"): a base patient of a shipped population, with the person's weight, its
//! insulin sensitivity, meal absorption and gastric emptying scaled, its basal steady state
//! moved to the fitted basal glucose under the record's own basal rate, and its glucose
//! started at the fitted start glucose.
//!
//! The steady state is closed-form. With no meal and the infusion u (pmol/kg/min):
//!   Isc1 = u / (ka1 + kd), Isc2 = kd Isc1 / ka2, and since ka1 Isc1 + ka2 Isc2 = u,
//!   Ip = u / (m2 + m4 - m1 m2 / (m1 + m30)), Il = m2 Ip / (m1 + m30),
//!   Ib = I1 = Id = Ip / Vi, X = 0.
//! At plasma glucose Gb, Gp = Gb Vg; Gt solves k1 Gp - k2 Gt = Vm0 Gt / (Km0 + Gt) (X = 0, so
//! Vmx plays no part), a quadratic with one positive root; Gs = Gp; and endogenous production
//! must balance what leaves plasma, EGPb = Fsnc + renal(Gp) + k1 Gp - k2 Gt, which sets
//! kp1 = EGPb + kp2 Gp + kp3 Id. (k1 Gp - k2 Gt = Vm0 Gt / (Km0 + Gt) > 0, so EGPb > 0: every
//! positive basal glucose has its steady state.)

use crate::plant::uva_padova::{PMOL_PER_U, UvaPadovaParams, idx};

/// The identified quantities, each on the scale the sampler moves it on (the log of a
/// positive number), in this order.
pub(crate) const NAMES: [&str; N] = [
    "insulin_sensitivity_x",
    "absorption_x",
    "gastric_emptying_x",
    "basal_glucose_mg_dl",
    "start_glucose_mg_dl",
    "cgm_sd_mg_dl",
];

/// How many quantities a twin identifies.
pub(crate) const N: usize = 6;

/// One point of the twin's parameter space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Theta {
    /// Vmx and kp3 (insulin's action on glucose use and on production) x this.
    pub insulin_sensitivity_x: f64,
    /// kabs (the gut's absorption) x this.
    pub absorption_x: f64,
    /// kmax and kmin (gastric emptying) x this.
    pub gastric_emptying_x: f64,
    /// Plasma glucose of the basal steady state, mg/dL.
    pub basal_glucose_mg_dl: f64,
    /// Plasma glucose at the record's start, mg/dL (the record need not start at the
    /// steady state: its insulin does, its glucose starts here).
    pub start_glucose_mg_dl: f64,
    /// SD of a CGM reading about the twin's interstitial glucose, mg/dL (sensor error and
    /// what the model cannot follow).
    pub cgm_sd_mg_dl: f64,
}

impl Theta {
    /// From the sampler's coordinates (the logs of [`NAMES`]).
    pub(crate) fn from_log(z: &[f64]) -> Theta {
        Theta {
            insulin_sensitivity_x: z[0].exp(),
            absorption_x: z[1].exp(),
            gastric_emptying_x: z[2].exp(),
            basal_glucose_mg_dl: z[3].exp(),
            start_glucose_mg_dl: z[4].exp(),
            cgm_sd_mg_dl: z[5].exp(),
        }
    }

    pub(crate) fn values(self) -> [f64; N] {
        [
            self.insulin_sensitivity_x,
            self.absorption_x,
            self.gastric_emptying_x,
            self.basal_glucose_mg_dl,
            self.start_glucose_mg_dl,
            self.cgm_sd_mg_dl,
        ]
    }
}

/// Why a point of parameter space makes no patient.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub(crate) enum TwinError {
    #[error("basal glucose must be positive and finite, got {0} mg/dL")]
    BadGlucose(f64),
    #[error("the record's basal rate must be positive, got {0} U/h")]
    NoBasal(f64),
    #[error(
        "a gut or stomach rate of {0:.3}/min is beyond what the plant integrates (at most {MAX_RATE_PER_MIN}/min)"
    )]
    TooFast(f64),
}

/// The fastest gut or stomach rate a twin may have, 1/min. The plant's RK4 on 1-minute
/// substeps is stable up to about 2.8/min, and the free-living world multiplies a meal's
/// absorption by up to 4 (a day's factor and a meal's, each at most 2; docs/model.md), so a
/// twin that is to run there must stay below 0.7/min. (Of the shipped patients, 2 of 30 have
/// a faster kabs; a twin of them fits a smaller `absorption_x`.)
pub(crate) const MAX_RATE_PER_MIN: f64 = 0.7;

/// The twin of `base` at `theta`, weighing `weight_kg`, at its basal steady state under
/// `basal_u_per_h`.
pub(crate) fn twin_params(
    base: &UvaPadovaParams,
    weight_kg: f64,
    basal_u_per_h: f64,
    theta: Theta,
) -> Result<UvaPadovaParams, TwinError> {
    let mut p = base.clone();
    p.bw_kg = weight_kg;
    p.vmx *= theta.insulin_sensitivity_x;
    p.kp3 *= theta.insulin_sensitivity_x;
    p.kabs *= theta.absorption_x;
    p.kmax *= theta.gastric_emptying_x;
    p.kmin *= theta.gastric_emptying_x;
    if let Some(&k) = [p.kabs, p.kmax, p.kmin]
        .iter()
        .find(|k| **k > MAX_RATE_PER_MIN)
    {
        return Err(TwinError::TooFast(k));
    }
    set_steady_state(&mut p, theta.basal_glucose_mg_dl, basal_u_per_h)?;
    set_start_glucose(&mut p, theta.start_glucose_mg_dl)?;
    Ok(p)
}

/// Moves the initial glucose states to plasma glucose `g_mg_dl`: Gp = g Vg, Gt in
/// equilibrium with it at basal insulin (the quadratic of the module header), Gs = Gp. The
/// steady state (Gb, kp1, EGPb) and the insulin states are left as they are.
pub(crate) fn set_start_glucose(p: &mut UvaPadovaParams, g_mg_dl: f64) -> Result<(), TwinError> {
    if !(g_mg_dl > 0.0 && g_mg_dl.is_finite()) {
        return Err(TwinError::BadGlucose(g_mg_dl));
    }
    let gp = g_mg_dl * p.vg;
    p.x0[idx::GP] = gp;
    p.x0[idx::GT] = tissue_glucose(p, gp);
    p.x0[idx::GS] = gp;
    Ok(())
}

/// Gt in equilibrium with Gp at basal insulin: the positive root of
/// -k2 Gt^2 + (k1 Gp - k2 Km0 - Vm0) Gt + k1 Gp Km0 = 0.
fn tissue_glucose(p: &UvaPadovaParams, gp: f64) -> f64 {
    let b = p.k1 * gp - p.k2 * p.km0 - p.vm0;
    (b + (b * b + 4.0 * p.k2 * p.k1 * gp * p.km0).sqrt()) / (2.0 * p.k2)
}

/// Moves `p`'s basal steady state to plasma glucose `gb_mg_dl` under `basal_u_per_h` (module
/// header): u2ss, Ib, EGPb, Gb, kp1 and the 13 initial states.
pub(crate) fn set_steady_state(
    p: &mut UvaPadovaParams,
    gb_mg_dl: f64,
    basal_u_per_h: f64,
) -> Result<(), TwinError> {
    if !(basal_u_per_h > 0.0 && basal_u_per_h.is_finite()) {
        return Err(TwinError::NoBasal(basal_u_per_h));
    }
    if !(gb_mg_dl > 0.0 && gb_mg_dl.is_finite()) {
        return Err(TwinError::BadGlucose(gb_mg_dl));
    }
    let u = basal_u_per_h * PMOL_PER_U / (60.0 * p.bw_kg);
    let isc1 = u / (p.ka1 + p.kd);
    let isc2 = p.kd * isc1 / p.ka2;
    let ip = u / (p.m2 + p.m4 - p.m1 * p.m2 / (p.m1 + p.m30));
    let il = p.m2 * ip / (p.m1 + p.m30);
    let ib = ip / p.vi;
    let gp = gb_mg_dl * p.vg;
    let gt = tissue_glucose(p, gp);
    let renal = if gp > p.ke2 {
        p.ke1 * (gp - p.ke2)
    } else {
        0.0
    };
    let egpb = p.fsnc + renal + p.k1 * gp - p.k2 * gt;
    p.u2ss = u;
    p.ib = ib;
    p.gb = gb_mg_dl;
    p.egpb = egpb;
    p.kp1 = egpb + p.kp2 * gp + p.kp3 * ib;
    let mut x = [0.0; 13];
    x[idx::GP] = gp;
    x[idx::GT] = gt;
    x[idx::IP] = ip;
    x[idx::I1] = ib;
    x[idx::ID] = ib;
    x[idx::IL] = il;
    x[idx::ISC1] = isc1;
    x[idx::ISC2] = isc2;
    x[idx::GS] = gp;
    p.x0 = x;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cohort::Physiology;

    fn adult_001() -> UvaPadovaParams {
        let cohort = crate::twin::population::shipped().unwrap();
        let p = cohort.iter().find(|p| p.id == "adult#001").unwrap();
        match &p.physiology {
            Physiology::UvaPadova(p) => (**p).clone(),
            _ => unreachable!(),
        }
    }

    #[test]
    fn the_closed_form_steady_state_is_the_published_one_at_the_published_basal() {
        // simglucose's own x0, Ib and kp1 for adult#001 come from its identification; the
        // closed form at its own Gb and basal must land on them (to their printed digits).
        let base = adult_001();
        let mut p = base.clone();
        set_steady_state(&mut p, base.gb, base.basal_u_per_h()).unwrap();
        for (i, (a, b)) in p.x0.iter().zip(&base.x0).enumerate() {
            assert!(
                (a - b).abs() <= 2e-3 * b.abs().max(1e-3),
                "state {i}: {a} vs published {b}"
            );
        }
        assert!(
            (p.ib - base.ib).abs() < 2e-3 * base.ib,
            "{} {}",
            p.ib,
            base.ib
        );
        assert!(
            (p.kp1 - base.kp1).abs() < 2e-3 * base.kp1,
            "{} {}",
            p.kp1,
            base.kp1
        );
    }

    #[test]
    fn a_twin_holds_its_basal_glucose_on_the_basal_rate_for_a_day() {
        use crate::plant::Plant;
        let theta = Theta {
            insulin_sensitivity_x: 1.4,
            absorption_x: 0.7,
            gastric_emptying_x: 1.2,
            basal_glucose_mg_dl: 128.0,
            start_glucose_mg_dl: 128.0,
            cgm_sd_mg_dl: 5.0,
        };
        let p = twin_params(&adult_001(), 81.0, 0.9, theta).unwrap();
        let mut plant = crate::plant::uva_padova::UvaPadovaPlant::new(
            p,
            crate::plant::pramlintide::GutSlowing::Paper,
            1.0,
        );
        for k in 0..288 {
            plant.advance(k * 5, 5, 0.9 * 5.0 / 60.0, 0.0).unwrap();
        }
        assert!((plant.glucose_mg_dl() - 128.0).abs() < 1e-6);
        assert!((plant.sensed_glucose_mg_dl() - 128.0).abs() < 1e-6);
    }

    #[test]
    fn a_zero_basal_and_a_non_positive_glucose_are_refused() {
        let base = adult_001();
        let theta = |g| Theta {
            insulin_sensitivity_x: 1.0,
            absorption_x: 1.0,
            gastric_emptying_x: 1.0,
            basal_glucose_mg_dl: g,
            start_glucose_mg_dl: 120.0,
            cgm_sd_mg_dl: 5.0,
        };
        assert!(matches!(
            twin_params(&base, 70.0, 0.0, theta(120.0)),
            Err(TwinError::NoBasal(_))
        ));
        assert!(matches!(
            twin_params(&base, 70.0, 1.0, theta(-3.0)),
            Err(TwinError::BadGlucose(_))
        ));
        assert!(twin_params(&base, 70.0, 1.0, theta(40.0)).is_ok_and(|p| p.egpb > 0.0));
    }
}
