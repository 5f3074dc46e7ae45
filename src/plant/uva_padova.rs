//! The UVA/Padova 2008 type 1 diabetes patient (Dalla Man et al. 2007, "Meal simulation model
//! of the glucose-insulin system", with the subcutaneous insulin and glucose of Kovatchev et
//! al. 2009), with the parameters simglucose distributes. Equations and the choices made
//! where the sources leave room: docs/model.md, "The UVA/Padova patient".
//!
//! Units: glucose masses mg/kg (Gp, Gt, Gs), stomach and gut contents mg, insulin masses
//! pmol/kg (Ip, Il, Isc1, Isc2), insulin concentrations pmol/L (X, I1, Id), pramlintide pg/kg.
//! Time in minutes. The plant eats as simglucose's patient does: carbohydrate given to it is
//! swallowed at most 5 g per minute, and each eating episode sets the dose that shapes gastric
//! emptying.

use super::exercise::Multipliers;
use super::pramlintide::{self, GutSlowing};
use super::{CarbRoute, Plant, PlantError, integrator};

/// What a UVA/Padova scenario cannot set: the OHSU code's integrator, exercise (not part of
/// the 2008 model) and a start glucose (each patient starts at its own steady state, its Gb).
pub(crate) const SCENARIO_REFUSALS: &[super::Refusal] = &[
    super::Refusal {
        key: "simulation.integrator",
        why: "its plant integrates by RK4 on (at most) 1-min substeps; euler5 (and the \
              ohsu_code preset) are the OHSU code's scheme",
    },
    super::Refusal {
        key: "exercise",
        why: "the UVA/Padova 2008 model has no exercise; [[exercise]] needs the OHSU plant",
    },
    super::Refusal {
        key: "simulation.start_glucose_mg_dl",
        why: "every patient starts at its own basal steady state (its Gb); remove the key",
    },
];

/// Number of plant states: the 13 of the model and 3 of pramlintide.
pub(crate) const N_STATES: usize = 16;

/// Indices into the state vector.
pub mod idx {
    /// Solid and liquid stomach, mg.
    pub const QSTO1: usize = 0;
    pub const QSTO2: usize = 1;
    /// Gut, mg.
    pub const QGUT: usize = 2;
    /// Plasma (and rapidly equilibrating) glucose, mg/kg.
    pub const GP: usize = 3;
    /// Slowly equilibrating tissue glucose, mg/kg.
    pub const GT: usize = 4;
    /// Plasma insulin, pmol/kg.
    pub const IP: usize = 5;
    /// Insulin action on glucose utilisation, pmol/L.
    pub const X: usize = 6;
    /// Delayed insulin signals on production, pmol/L.
    pub const I1: usize = 7;
    pub const ID: usize = 8;
    /// Liver insulin, pmol/kg.
    pub const IL: usize = 9;
    /// Subcutaneous insulin, pmol/kg.
    pub const ISC1: usize = 10;
    pub const ISC2: usize = 11;
    /// Subcutaneous (interstitial) glucose, mg/kg.
    pub const GS: usize = 12;
    pub const QP1: usize = 13;
    pub const QP2: usize = 14;
    pub const QP3: usize = 15;
    pub const NAMES: [&str; super::N_STATES] = [
        "qsto1", "qsto2", "qgut", "Gp", "Gt", "Ip", "X", "I1", "Id", "Il", "Isc1", "Isc2", "Gs",
        "QP1", "QP2", "QP3",
    ];
}

/// The fastest eating, g/min (simglucose's patient).
pub(crate) const EAT_RATE_G_PER_MIN: f64 = 5.0;
/// pmol of insulin per U.
pub(crate) const PMOL_PER_U: f64 = 6000.0;

/// One patient's parameters, named as in the simglucose file (docs/model.md).
#[derive(Clone, Debug, PartialEq)]
pub struct UvaPadovaParams {
    pub bw_kg: f64,
    /// Basal endogenous production, mg/kg/min.
    pub egpb: f64,
    /// Basal plasma glucose, mg/dL.
    pub gb: f64,
    /// Basal plasma insulin, pmol/L.
    pub ib: f64,
    pub kabs: f64,
    pub kmax: f64,
    pub kmin: f64,
    pub b: f64,
    pub d: f64,
    /// Glucose distribution volume, dL/kg.
    pub vg: f64,
    /// Insulin distribution volume, L/kg.
    pub vi: f64,
    pub vmx: f64,
    pub km0: f64,
    pub k1: f64,
    pub k2: f64,
    pub p2u: f64,
    pub m1: f64,
    pub m2: f64,
    pub m4: f64,
    pub m30: f64,
    pub ki: f64,
    pub kp1: f64,
    pub kp2: f64,
    pub kp3: f64,
    pub f: f64,
    pub ke1: f64,
    pub ke2: f64,
    pub fsnc: f64,
    pub vm0: f64,
    pub kd: f64,
    pub ksc: f64,
    pub ka1: f64,
    pub ka2: f64,
    /// Basal insulin delivery, pmol/kg/min.
    pub u2ss: f64,
    /// The steady state of the 13 model states on `u2ss`.
    pub x0: [f64; 13],
}

impl UvaPadovaParams {
    /// The basal rate that holds the steady state, U/h.
    pub fn basal_u_per_h(&self) -> f64 {
        self.u2ss * self.bw_kg / PMOL_PER_U * 60.0
    }

    /// The full initial state: the steady state and no pramlintide.
    pub fn initial_state(&self) -> [f64; N_STATES] {
        let mut x = [0.0; N_STATES];
        x[..13].copy_from_slice(&self.x0);
        x
    }
}

/// tanh through one exponential (the gastric emptying evaluates two per right-hand side;
/// libm's tanh costs about twice as much). Absolute error below 1e-15.
#[inline(always)]
fn fast_tanh(x: f64) -> f64 {
    1.0 - 2.0 / ((2.0 * x).exp() + 1.0)
}

/// Precomputed pieces of the right-hand side.
#[derive(Clone, Debug)]
struct Rhs {
    p: UvaPadovaParams,
    /// Pramlintide sensitivities on gastric emptying and on intestinal absorption.
    sfp_stomach: f64,
    sfp_gut: f64,
}

impl Rhs {
    /// Gastric emptying rate (Dalla Man 2006), 1/min, for stomach content `qsto` (mg) in an
    /// eating episode of `dose_mg`: kmax when the stomach holds the whole dose or nothing,
    /// dipping towards kmin in between.
    #[inline(always)]
    fn kempt(&self, qsto: f64, dose_mg: f64) -> f64 {
        let p = &self.p;
        if dose_mg <= 0.0 {
            return p.kmax;
        }
        let alpha = 5.0 / (2.0 * dose_mg * (1.0 - p.b));
        let beta = 5.0 / (2.0 * dose_mg * p.d);
        p.kmin
            + (p.kmax - p.kmin) / 2.0
                * (fast_tanh(alpha * (qsto - p.b * dose_mg))
                    - fast_tanh(beta * (qsto - p.d * dose_mg))
                    + 2.0)
    }

    /// dx/dt with carbohydrate eaten at `eat_mg_min`, insulin `u` (pmol/kg/min) and
    /// pramlintide `up` (pg/kg/min), in an eating episode of `dose_mg`.
    #[inline(always)]
    fn eval(
        &self,
        x: &[f64; N_STATES],
        eat_mg_min: f64,
        u: f64,
        up: f64,
        dose_mg: f64,
    ) -> [f64; N_STATES] {
        use idx::*;
        let p = &self.p;
        let conc = pramlintide::concentration_pg_per_ml(x[QP2], x[QP3]);
        let (slow_stomach, slow_gut) = if conc != 0.0 {
            (
                1.0 / (1.0 + self.sfp_stomach * conc),
                1.0 / (1.0 + self.sfp_gut * conc),
            )
        } else {
            (1.0, 1.0)
        };
        let kmax = p.kmax * slow_stomach;
        let kempt = self.kempt(x[QSTO1] + x[QSTO2], dose_mg) * slow_stomach;
        let kabs = p.kabs * slow_gut;

        let ra = p.f * kabs * x[QGUT] / p.bw_kg;
        let egp = (p.kp1 - p.kp2 * x[GP] - p.kp3 * x[ID]).max(0.0);
        let renal = if x[GP] > p.ke2 {
            p.ke1 * (x[GP] - p.ke2)
        } else {
            0.0
        };
        let uid = (p.vm0 + p.vmx * x[X]) * x[GT] / (p.km0 + x[GT]);
        let plasma_insulin = x[IP] / p.vi;
        // Masses cannot go negative: their rate is held at zero once they reach it.
        let nonneg = |v: f64, dv: f64| if v < 0.0 && dv < 0.0 { 0.0 } else { dv };
        let pk = pramlintide::pk_derivatives([x[QP1], x[QP2], x[QP3]], up);
        [
            -kmax * x[QSTO1] + eat_mg_min,
            kmax * x[QSTO1] - kempt * x[QSTO2],
            kempt * x[QSTO2] - kabs * x[QGUT],
            nonneg(
                x[GP],
                egp + ra - p.fsnc - renal - p.k1 * x[GP] + p.k2 * x[GT],
            ),
            nonneg(x[GT], -uid + p.k1 * x[GP] - p.k2 * x[GT]),
            nonneg(
                x[IP],
                -(p.m2 + p.m4) * x[IP] + p.m1 * x[IL] + p.ka1 * x[ISC1] + p.ka2 * x[ISC2],
            ),
            -p.p2u * x[X] + p.p2u * (plasma_insulin - p.ib),
            -p.ki * (x[I1] - plasma_insulin),
            -p.ki * (x[ID] - x[I1]),
            nonneg(x[IL], -(p.m1 + p.m30) * x[IL] + p.m2 * x[IP]),
            nonneg(x[ISC1], u - (p.ka1 + p.kd) * x[ISC1]),
            p.kd * x[ISC1] - p.ka2 * x[ISC2],
            nonneg(x[GS], -p.ksc * x[GS] + p.ksc * x[GP]),
            pk[0],
            pk[1],
            pk[2],
        ]
    }
}

/// One UVA/Padova virtual patient, simulated with RK4 on substeps of at most 1 minute, meals
/// eaten minute by minute.
#[derive(Clone, Debug)]
pub struct UvaPadovaPlant {
    rhs: Rhs,
    substep_min: f64,
    state: [f64; N_STATES],
    /// Carbohydrate given but not yet swallowed, g.
    to_eat_g: f64,
    /// The current eating episode: stomach content at its start plus what it has swallowed,
    /// mg (the dose D of the gastric emptying); kept after the episode until the next.
    dose_mg: f64,
    eating: bool,
    /// The patient's own Vmx and kp3, which the circadian factor scales.
    own_vmx_kp3: (f64, f64),
    /// The patient's own kabs, kmax and kmin, which the meal-absorption factor scales.
    own_gut: (f64, f64, f64),
}

impl UvaPadovaPlant {
    /// A plant at its steady state. `substep_min` is capped at 1 minute (meals are eaten per
    /// minute).
    pub fn new(params: UvaPadovaParams, gut_slowing: GutSlowing, substep_min: f64) -> Self {
        let (sfp_stomach, sfp_gut) = gut_slowing.sensitivities();
        let state = params.initial_state();
        let own_vmx_kp3 = (params.vmx, params.kp3);
        let own_gut = (params.kabs, params.kmax, params.kmin);
        UvaPadovaPlant {
            own_vmx_kp3,
            own_gut,
            rhs: Rhs {
                p: params,
                sfp_stomach,
                sfp_gut,
            },
            substep_min: substep_min.min(1.0),
            state,
            to_eat_g: 0.0,
            dose_mg: 0.0,
            eating: false,
        }
    }

    pub fn params(&self) -> &UvaPadovaParams {
        &self.rhs.p
    }

    pub fn state(&self) -> &[f64; N_STATES] {
        &self.state
    }

    /// Rate of appearance of meal glucose in plasma, mg/kg/min.
    pub fn meal_appearance_mg_per_kg_min(&self) -> f64 {
        let p = &self.rhs.p;
        let conc = pramlintide::concentration_pg_per_ml(self.state[idx::QP2], self.state[idx::QP3]);
        p.f * p.kabs / (1.0 + self.rhs.sfp_gut * conc) * self.state[idx::QGUT] / p.bw_kg
    }

    /// Subcutaneous glucose, mg/dL (what a sensor sees).
    pub fn subcutaneous_glucose_mg_dl(&self) -> f64 {
        self.state[idx::GS] / self.rhs.p.vg
    }

    /// Advances one minute: swallows up to 5 g, then integrates with the minute's inputs
    /// (insulin `u` pmol/kg/min, pramlintide `up` pg/kg/min).
    fn minute(&mut self, u: f64, up: f64) {
        let swallow_g = self.to_eat_g.min(EAT_RATE_G_PER_MIN);
        self.to_eat_g -= swallow_g;
        if swallow_g > 0.0 {
            if !self.eating {
                // A new episode: the dose starts from what the stomach still holds.
                self.dose_mg = self.state[idx::QSTO1] + self.state[idx::QSTO2];
                self.eating = true;
            }
            self.dose_mg += swallow_g * 1000.0;
        } else {
            self.eating = false;
        }
        let eat_mg_min = swallow_g * 1000.0;
        let dose = self.dose_mg;
        let rhs = &self.rhs;
        let h = self.substep_min;
        let n = (1.0 / h).round() as usize;
        for _ in 0..n {
            integrator::rk4_step(&mut self.state, h, |x| rhs.eval(x, eat_mg_min, u, up, dose));
        }
    }
}

impl Plant for UvaPadovaPlant {
    fn glucose_mg_dl(&self) -> f64 {
        self.state[idx::GP] / self.rhs.p.vg
    }

    fn sensed_glucose_mg_dl(&self) -> f64 {
        self.subcutaneous_glucose_mg_dl()
    }

    /// Exercise is not part of this model: a scenario with sessions is refused for it.
    fn exercise(&mut self, _m: Multipliers) {}

    /// Insulin sensitivity here is insulin-dependent utilisation (Vmx) and insulin's
    /// suppression of endogenous production (kp3): the factor scales both.
    fn insulin_sensitivity(&mut self, factor: f64) {
        let (vmx, kp3) = self.own_vmx_kp3;
        self.rhs.p.vmx = vmx * factor;
        self.rhs.p.kp3 = kp3 * factor;
    }

    /// Gastric emptying (kmax, kmin) and intestinal absorption (kabs); the model has one
    /// stomach, so rescue carbohydrate too.
    fn meal_absorption(&mut self, factor: f64) {
        let (kabs, kmax, kmin) = self.own_gut;
        self.rhs.p.kabs = kabs * factor;
        self.rhs.p.kmax = kmax * factor;
        self.rhs.p.kmin = kmin * factor;
    }

    /// Meals and rescue carbohydrate go through the one stomach, swallowed at 5 g/min.
    fn eat(&mut self, carbs_g: f64, _route: CarbRoute) {
        self.to_eat_g += carbs_g;
    }

    fn advance(
        &mut self,
        now_min: u32,
        period_min: u32,
        insulin_u: f64,
        pramlintide_mcg: f64,
    ) -> Result<(), PlantError> {
        let minutes = f64::from(period_min);
        let bw = self.rhs.p.bw_kg;
        let (u, up) = super::rates_per_kg(insulin_u, pramlintide_mcg, minutes, bw, PMOL_PER_U);
        for _ in 0..period_min {
            self.minute(u, up);
        }
        super::check_state(&self.state, &idx::NAMES, 0, now_min + period_min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cohort::{self, Physiology};

    fn cohort() -> Vec<(String, UvaPadovaParams)> {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cohorts/uva_padova_30.csv");
        cohort::load(&path)
            .unwrap()
            .into_iter()
            .map(|p| match p.physiology {
                Physiology::UvaPadova(u) => (p.id, *u),
                Physiology::Ohsu(_) => unreachable!("a UVA/Padova cohort"),
            })
            .collect()
    }

    fn plant(p: &UvaPadovaParams, substep: f64) -> UvaPadovaPlant {
        UvaPadovaPlant::new(p.clone(), GutSlowing::Paper, substep)
    }

    fn basal_u_per_period(p: &UvaPadovaParams) -> f64 {
        p.basal_u_per_h() / 12.0
    }

    #[test]
    fn every_patient_holds_its_steady_state_on_basal_for_24_hours() {
        let (mut worst, mut worst_start): (f64, f64) = (0.0, 0.0);
        for (id, p) in cohort() {
            let mut pl = plant(&p, 1.0);
            let (g0, s0) = (pl.glucose_mg_dl(), pl.sensed_glucose_mg_dl());
            worst_start = worst_start.max((g0 - p.gb).abs());
            for k in 0..288u32 {
                pl.advance(5 * k, 5, basal_u_per_period(&p), 0.0).unwrap();
                let d = (pl.glucose_mg_dl() - g0)
                    .abs()
                    .max((pl.sensed_glucose_mg_dl() - s0).abs());
                worst = worst.max(d);
                // Measured: 2.47e-9 mg/dL at most (RK4 rounding over 288 periods).
                assert!(d < 1e-7, "{id}: {d} mg/dL off at minute {}", 5 * (k + 1));
            }
        }
        // Measured: 1.79e-10 mg/dL (the steady state solved to rounding).
        assert!(worst_start < 1e-8, "a start {worst_start} mg/dL off Gb");
        eprintln!("largest drift over 24 h: {worst:.2e} mg/dL; start off Gb by {worst_start:.2e}");
    }

    #[test]
    fn gastric_emptying_is_fast_when_the_stomach_is_full_or_empty_and_slow_between() {
        for (id, p) in cohort() {
            let rhs = Rhs {
                p: p.clone(),
                sfp_stomach: 0.0,
                sfp_gut: 0.0,
            };
            let dose = 50_000.0;
            assert_eq!(rhs.kempt(1234.0, 0.0), p.kmax, "{id}: no meal");
            // Dalla Man 2006: kempt = kmax at the start (Qsto = D) and when the stomach has
            // emptied (Qsto -> 0), down towards kmin between d D and b D.
            let tol = 0.05 * (p.kmax - p.kmin);
            for q in [0.0, dose] {
                assert!((rhs.kempt(q, dose) - p.kmax).abs() < tol, "{id}: at {q}");
            }
            let mid = rhs.kempt(0.5 * (p.b + p.d) * dose, dose);
            assert!(mid < p.kmin + 0.5 * (p.kmax - p.kmin), "{id}: {mid}");
            for k in 0..=100 {
                let v = rhs.kempt(dose * f64::from(k) / 100.0, dose);
                assert!(v >= p.kmin - 1e-12 && v <= p.kmax + 1e-12, "{id}: {v}");
            }
        }
    }

    #[test]
    fn meal_appearance_integrates_to_the_carbohydrate_times_its_bioavailability() {
        for (id, p) in cohort() {
            let mut pl = plant(&p, 1.0);
            pl.eat(50.0, CarbRoute::Meal);
            // Appearance per minute, integrated by the trapezoid rule on a 1-min grid over 2
            // days (the gut has emptied to well below 1e-6 of the meal by then).
            let mut total = 0.0;
            let mut prev = pl.meal_appearance_mg_per_kg_min();
            for k in 0..(2 * 1440 / 5) {
                for _ in 0..5 {
                    pl.minute(p.u2ss, 0.0);
                    let now = pl.meal_appearance_mg_per_kg_min();
                    total += 0.5 * (prev + now);
                    prev = now;
                }
                let _ = k;
            }
            let expected = p.f * 50_000.0 / p.bw_kg;
            assert!(
                (total - expected).abs() < 1e-3 * expected,
                "{id}: {total} vs {expected} mg/kg"
            );
        }
    }

    /// Glucose every 5 min for a day: a 70 g meal at minute 60 with a 70/12 U bolus.
    fn meal_day(p: &UvaPadovaParams, substep: f64) -> Vec<f64> {
        let mut pl = plant(p, substep);
        let mut g = Vec::new();
        for k in 0..288u32 {
            let mut dose = basal_u_per_period(p);
            if k == 12 {
                pl.eat(70.0, CarbRoute::Meal);
                dose += 70.0 / 12.0;
            }
            pl.advance(5 * k, 5, dose, 0.0).unwrap();
            g.push(pl.glucose_mg_dl());
        }
        g
    }

    #[test]
    fn rk4_on_minutes_is_within_half_a_mg_dl_of_a_64_times_finer_integration() {
        // Measured: at 1-min substeps the largest error over the 30 patients is 0.30 mg/dL
        // (child#007; adult#006, kabs 0.58/min, 0.25), every other patient under 0.04; at
        // 0.5 min 0.016. Halving the substep cuts a visible error 3-30 times (RK4's fourth
        // order, lowered where EGP's clip at zero or the renal threshold kinks the flow).
        let mut worst: f64 = 0.0;
        for (id, p) in cohort() {
            let reference = meal_day(&p, 1.0 / 64.0);
            let err = |h: f64| {
                meal_day(&p, h)
                    .iter()
                    .zip(&reference)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            };
            let (e1, e_half) = (err(1.0), err(0.5));
            worst = worst.max(e1);
            assert!(e1 < 0.5, "{id}: {e1} mg/dL at 1-min substeps");
            if e1 > 1e-3 {
                assert!(
                    e_half < e1 / 2.0,
                    "{id}: {e1} -> {e_half} does not converge"
                );
            }
        }
        eprintln!("largest error at 1-min substeps: {worst:.3} mg/dL");
    }

    #[test]
    fn pramlintide_delays_the_meal_appearance() {
        let (_, p) = cohort().remove(10);
        let peak_minute = |pram_mcg: f64| {
            let mut pl = plant(&p, 1.0);
            pl.eat(60.0, CarbRoute::Meal);
            let mut best = (0, 0.0);
            for k in 0..120u32 {
                let pram = if k == 0 { pram_mcg } else { 0.0 };
                pl.advance(5 * k, 5, basal_u_per_period(&p), pram).unwrap();
                let ra = pl.meal_appearance_mg_per_kg_min();
                if ra > best.1 {
                    best = (5 * (k + 1), ra);
                }
            }
            best
        };
        let (without, with) = (peak_minute(0.0), peak_minute(45.0));
        assert!(with.0 > without.0 + 30, "{without:?} vs {with:?}");
        assert!(with.1 < without.1, "{without:?} vs {with:?}");
    }
}
