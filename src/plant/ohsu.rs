//! The OHSU single-hormone virtual patient (Resalat et al. 2019): a Hovorka 2004
//! glucoregulatory model per kg of body weight, with the gut written as two ODE compartments,
//! a separate rescue-carbohydrate gut, and the pramlintide PK of Jacobs et al. 2025 slowing
//! both guts. Equations and numbers: docs/model.md, "The virtual patient".
//!
//! Units: glucose masses mmol/kg, subcutaneous insulin mU/kg, plasma insulin mU/L, insulin
//! actions 1/min (x1, x2) and unitless (x3), gut contents mmol/kg of glucose, pramlintide pg/kg.

use super::exercise::Multipliers;
use super::pramlintide;
use super::{CarbRoute, IntegratorKind, Plant, PlantError, PlantSettings, integrator};
use crate::units::{G_PER_MMOL_GLUCOSE, MG_DL_PER_MMOL_L, MU_PER_U};

/// An OHSU patient's own parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct OhsuPhysiology {
    pub weight_kg: f64,
    pub sf1_per_min_per_mu_l: f64,
    pub sf2_per_min_per_mu_l: f64,
    pub sf3_per_mu_l: f64,
}

/// Number of plant states.
pub(crate) const N_STATES: usize = 15;

/// Indices into the state vector, named as in docs/model.md.
pub mod idx {
    pub const Q1: usize = 0;
    pub const Q2: usize = 1;
    pub const S1: usize = 2;
    pub const S2: usize = 3;
    pub const I: usize = 4;
    pub const X1: usize = 5;
    pub const X2: usize = 6;
    pub const X3: usize = 7;
    pub const D1: usize = 8;
    pub const D2: usize = 9;
    pub const R1: usize = 10;
    pub const R2: usize = 11;
    pub const QP1: usize = 12;
    pub const QP2: usize = 13;
    pub const QP3: usize = 14;
    pub const NAMES: [&str; super::N_STATES] = [
        "Q1", "Q2", "S1", "S2", "I", "x1", "x2", "x3", "D1", "D2", "R1", "R2", "QP1", "QP2", "QP3",
    ];
}

/// Parameters of one virtual patient: the Hovorka constants shared by everyone (Hovorka 2004;
/// OHSU `GetSingleHormoneModelParams`) and the per-patient sensitivities and weight.
#[derive(Clone, Debug, PartialEq)]
pub struct OhsuParams {
    /// Non-insulin-dependent glucose flux, mmol/kg/min.
    pub f01: f64,
    /// Glucose distribution volume, L/kg.
    pub vg: f64,
    /// Transfer Q2 -> Q1, 1/min.
    pub k12: f64,
    /// Carbohydrate bioavailability, unitless.
    pub ag: f64,
    /// Meal time-to-peak, min.
    pub tmax_g_min: f64,
    /// Endogenous glucose production at zero insulin, mmol/kg/min.
    pub egp0: f64,
    /// Subcutaneous insulin time-to-peak, min.
    pub tmax_i_min: f64,
    /// Plasma insulin elimination, 1/min.
    pub ke: f64,
    /// Insulin distribution volume, L/kg.
    pub vi: f64,
    pub ka1: f64,
    pub ka2: f64,
    pub ka3: f64,
    /// Insulin sensitivity of transport, /min per mU/L.
    pub sf1: f64,
    /// Insulin sensitivity of disposal, /min per mU/L.
    pub sf2: f64,
    /// Insulin sensitivity of endogenous production, per mU/L.
    pub sf3: f64,
    pub weight_kg: f64,
}

impl OhsuParams {
    /// The fixed Hovorka constants with a patient's sensitivities and weight.
    pub fn from_physiology(p: &OhsuPhysiology) -> Self {
        OhsuParams {
            f01: 0.0097,
            vg: 0.16,
            k12: 0.066,
            ag: 0.8,
            tmax_g_min: 40.0,
            egp0: 0.0161,
            tmax_i_min: 55.0,
            ke: 0.138,
            vi: 0.12,
            ka1: 0.006,
            ka2: 0.06,
            ka3: 0.03,
            sf1: p.sf1_per_min_per_mu_l,
            sf2: p.sf2_per_min_per_mu_l,
            sf3: p.sf3_per_mu_l,
            weight_kg: p.weight_kg,
        }
    }

    /// Glucose flux to the brain and other non-insulin tissue, F01c(G), mmol/kg/min.
    #[inline(always)]
    pub fn f01c(&self, g_mmol_l: f64) -> f64 {
        if g_mmol_l >= 4.5 {
            self.f01
        } else {
            self.f01 * g_mmol_l / 4.5
        }
    }

    /// Renal clearance FR(G), mmol/kg/min.
    #[inline(always)]
    pub fn renal(&self, g_mmol_l: f64) -> f64 {
        if g_mmol_l >= 9.0 {
            0.003 * (g_mmol_l - 9.0) * self.vg
        } else {
            0.0
        }
    }

    /// Glucose in mmol of gut content per gram of carbohydrate eaten, per kg.
    pub fn gut_mmol_per_kg_per_g(&self) -> f64 {
        self.ag / self.weight_kg / G_PER_MMOL_GLUCOSE
    }
}

/// Precomputed constants of the right-hand side (reciprocals, so the hot loop multiplies).
#[derive(Clone, Debug)]
struct Rhs {
    p: OhsuParams,
    inv_vg: f64,
    inv_tmax_i: f64,
    inv_tmax_i_vi: f64,
    inv_tmax_g: f64,
    inv_tmax_r: f64,
    sfp_first: f64,
    sfp_second: f64,
    clip_egp: bool,
    /// The sensitivities in use: the patient's, scaled by exercise and by the circadian
    /// factor ([`Rhs::rescale`]).
    sf1: f64,
    sf2: f64,
    sf3: f64,
    exercise: Multipliers,
    circadian: f64,
}

impl Rhs {
    fn new(p: OhsuParams, s: &PlantSettings) -> Self {
        let (sfp_first, sfp_second) = s.gut_slowing.sensitivities();
        Rhs {
            inv_vg: 1.0 / p.vg,
            inv_tmax_i: 1.0 / p.tmax_i_min,
            inv_tmax_i_vi: 1.0 / (p.tmax_i_min * p.vi),
            inv_tmax_g: 1.0 / p.tmax_g_min,
            inv_tmax_r: 1.0 / s.rescue_tmax_min,
            sfp_first,
            sfp_second,
            clip_egp: s.clip_egp,
            sf1: p.sf1,
            sf2: p.sf2,
            sf3: p.sf3,
            exercise: Multipliers::NONE,
            circadian: 1.0,
            p,
        }
    }

    /// The sensitivities from the patient's own, exercise's multipliers and the circadian
    /// factor, which scales Sf1, Sf2 and Sf3 alike (1 and no exercise: the patient's, exactly).
    fn rescale(&mut self) {
        let (m, c) = (self.exercise, self.circadian);
        let transport = m.transport_and_disposal();
        self.sf1 = self.p.sf1 * transport * c;
        self.sf2 = self.p.sf2 * transport * c;
        self.sf3 = self.p.sf3 * m.hgp * c;
    }

    /// The gut transfer rates (k1, k2) of the meal and of the rescue gut at `x`, 1/min.
    #[inline(always)]
    fn gut_rates(&self, x: &[f64; N_STATES]) -> [(f64, f64); 2] {
        use idx::*;
        let conc = pramlintide::concentration_pg_per_ml(x[QP2], x[QP3]);
        let (slow1, slow2) = if conc != 0.0 {
            (
                1.0 / (1.0 + self.sfp_first * conc),
                1.0 / (1.0 + self.sfp_second * conc),
            )
        } else {
            (1.0, 1.0)
        };
        [
            (self.inv_tmax_g * slow1, self.inv_tmax_g * slow2),
            (self.inv_tmax_r * slow1, self.inv_tmax_r * slow2),
        ]
    }

    /// dx/dt for insulin input `u` (mU/kg/min) and pramlintide input `up` (pg/kg/min).
    #[inline(always)]
    fn eval(&self, x: &[f64; N_STATES], u: f64, up: f64) -> [f64; N_STATES] {
        use idx::*;
        let p = &self.p;
        let g = x[Q1] * self.inv_vg;

        // Pramlintide slows both gut transfers: k = 1 / (tmax (1 + Sf P)).
        let [(k1, k2), (kr1, kr2)] = self.gut_rates(x);
        let ug = k2 * x[D2];
        let ur = kr2 * x[R2];

        let mut egp = p.egp0 * (1.0 - x[X3]);
        if self.clip_egp && egp < 0.0 {
            egp = 0.0;
        }

        let pk = pramlintide::pk_derivatives([x[QP1], x[QP2], x[QP3]], up);
        [
            -x[X1] * x[Q1] + p.k12 * x[Q2] - p.f01c(g) - p.renal(g) + egp + ug + ur,
            x[X1] * x[Q1] - (p.k12 + x[X2]) * x[Q2],
            u - x[S1] * self.inv_tmax_i,
            (x[S1] - x[S2]) * self.inv_tmax_i,
            x[S2] * self.inv_tmax_i_vi - p.ke * x[I],
            p.ka1 * (self.sf1 * x[I] - x[X1]),
            p.ka2 * (self.sf2 * x[I] - x[X2]),
            p.ka3 * (self.sf3 * x[I] - x[X3]),
            -k1 * x[D1],
            k1 * x[D1] - k2 * x[D2],
            -kr1 * x[R1],
            kr1 * x[R1] - kr2 * x[R2],
            pk[0],
            pk[1],
            pk[2],
        ]
    }
}

/// The exact solution after `h` minutes of dx1 = -k1 x1, dx2 = k1 x1 - k2 x2 from (x1, x2),
/// the equal-rates case included.
pub(crate) fn two_compartments(x1: f64, x2: f64, k1: f64, k2: f64, h: f64) -> (f64, f64) {
    let (e1, e2) = ((-k1 * h).exp(), (-k2 * h).exp());
    let transfer = if (k2 - k1).abs() > 1e-9 * k1.max(k2) {
        k1 * x1 * (e1 - e2) / (k2 - k1)
    } else {
        k1 * x1 * h * e1
    };
    (x1 * e1, x2 * e2 + transfer)
}

/// One OHSU virtual patient, simulated.
#[derive(Clone, Debug)]
pub struct OhsuPlant {
    rhs: Rhs,
    settings: PlantSettings,
    state: [f64; N_STATES],
}

impl OhsuPlant {
    /// A plant starting from `state` (e.g. a steady state from [`super::steady_state`]).
    pub fn new(params: OhsuParams, settings: PlantSettings, state: [f64; N_STATES]) -> Self {
        OhsuPlant {
            rhs: Rhs::new(params, &settings),
            settings,
            state,
        }
    }

    pub fn params(&self) -> &OhsuParams {
        &self.rhs.p
    }

    pub fn state(&self) -> &[f64; N_STATES] {
        &self.state
    }

    /// Glucose appearance from the meal gut, mmol/kg/min (for oracle tests and traces).
    pub fn meal_appearance_mmol_per_kg_min(&self) -> f64 {
        let x = &self.state;
        let conc = pramlintide::concentration_pg_per_ml(x[idx::QP2], x[idx::QP3]);
        self.rhs.inv_tmax_g / (1.0 + self.rhs.sfp_second * conc) * x[idx::D2]
    }

    /// Active pramlintide concentration, pg/mL.
    pub fn pramlintide_pg_per_ml(&self) -> f64 {
        pramlintide::concentration_pg_per_ml(self.state[idx::QP2], self.state[idx::QP3])
    }

    /// Advances by `minutes` with inputs in plant units (mU/kg/min and pg/kg/min).
    pub fn advance_rates(&mut self, minutes: f64, u: f64, up: f64) {
        let rhs = &self.rhs;
        let f = |x: &[f64; N_STATES]| rhs.eval(x, u, up);
        match self.settings.integrator {
            IntegratorKind::Euler5 => {
                let mut left = minutes;
                while left > 1e-9 {
                    let h = left.min(5.0);
                    let start = self.state;
                    integrator::euler_step(&mut self.state, h, f);
                    // The guts exactly, with the rates of the step's start: the appearance
                    // the Euler step just used, k2 D2, is then the closed form at each sample.
                    let [meal, rescue] = rhs.gut_rates(&start);
                    use idx::*;
                    for ((a, b), (k1, k2)) in [((D1, D2), meal), ((R1, R2), rescue)] {
                        let (x1, x2) = two_compartments(start[a], start[b], k1, k2, h);
                        self.state[a] = x1;
                        self.state[b] = x2;
                    }
                    left -= h;
                }
            }
            IntegratorKind::Rk4 => {
                let h = self.settings.rk4_substep_min;
                let n = (minutes / h).round() as usize;
                for _ in 0..n {
                    integrator::rk4_step(&mut self.state, h, f);
                }
            }
        }
    }
}

impl Plant for OhsuPlant {
    fn glucose_mg_dl(&self) -> f64 {
        self.state[idx::Q1] * self.rhs.inv_vg * MG_DL_PER_MMOL_L
    }

    fn exercise(&mut self, m: Multipliers) {
        self.rhs.exercise = m;
        self.rhs.rescale();
    }

    fn insulin_sensitivity(&mut self, factor: f64) {
        self.rhs.circadian = factor;
        self.rhs.rescale();
    }

    /// The meal gut's 1 / tmax_G (the rescue gut keeps its own).
    fn meal_absorption(&mut self, factor: f64) {
        self.rhs.inv_tmax_g = factor / self.rhs.p.tmax_g_min;
    }

    fn eat(&mut self, carbs_g: f64, route: CarbRoute) {
        let dose = carbs_g * self.rhs.p.gut_mmol_per_kg_per_g();
        match route {
            CarbRoute::Meal => self.state[idx::D1] += dose,
            CarbRoute::Rescue => self.state[idx::R1] += dose,
        }
    }

    fn advance(
        &mut self,
        now_min: u32,
        period_min: u32,
        insulin_u: f64,
        pramlintide_mcg: f64,
    ) -> Result<(), PlantError> {
        let minutes = f64::from(period_min);
        let w = self.rhs.p.weight_kg;
        let (u, up) = super::rates_per_kg(insulin_u, pramlintide_mcg, minutes, w, MU_PER_U);
        self.advance_rates(minutes, u, up);
        // Glucose masses must stay positive; any state must stay finite.
        super::check_state(&self.state, &idx::NAMES, idx::Q2 + 1, now_min + period_min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::steady_state::steady_state;
    use crate::units::PG_PER_MCG;

    pub(crate) fn nominal() -> OhsuPhysiology {
        OhsuPhysiology {
            weight_kg: 70.0,
            sf1_per_min_per_mu_l: 0.4 * 51.2e-4,
            sf2_per_min_per_mu_l: 0.4 * 8.2e-4,
            sf3_per_mu_l: 0.4 * 520e-4,
        }
    }

    fn plant_at(glucose: f64, settings: PlantSettings) -> (OhsuPlant, f64) {
        let params = OhsuParams::from_physiology(&nominal());
        let ss = steady_state(&params, glucose).unwrap();
        (
            OhsuPlant::new(params, settings, ss.state),
            ss.insulin_mu_per_kg_min,
        )
    }

    /// Glucose every 5 min for 4 h after a 50 g meal from the 115 mg/dL steady state on its
    /// basal, the meal gut's rates x `factor`.
    fn meal_with_absorption(factor: Option<f64>) -> Vec<f64> {
        let (mut plant, u) = plant_at(115.0, PlantSettings::default());
        if let Some(f) = factor {
            plant.meal_absorption(f);
        }
        plant.eat(50.0, CarbRoute::Meal);
        (0..48)
            .map(|_| {
                plant.advance_rates(5.0, u, 0.0);
                plant.glucose_mg_dl()
            })
            .collect()
    }

    #[test]
    fn faster_meal_absorption_raises_glucose_sooner_and_1_changes_nothing() {
        let (own, one, fast) = (
            meal_with_absorption(None),
            meal_with_absorption(Some(1.0)),
            meal_with_absorption(Some(1.5)),
        );
        assert_eq!(own, one);
        let peak = |g: &[f64]| (0..g.len()).max_by(|&a, &b| g[a].total_cmp(&g[b])).unwrap();
        assert!(peak(&fast) < peak(&own), "{} {}", peak(&fast), peak(&own));
        assert!(fast[5] > own[5]);
    }

    /// Glucose every 5 min for 24 h from the 115 mg/dL steady state on its basal, with the
    /// given exercise sessions applied as the closed loop applies them.
    fn day_with_exercise(sessions: &[crate::plant::exercise::Session]) -> Vec<f64> {
        use crate::plant::exercise::multipliers_at;
        let (mut plant, u) = plant_at(115.0, PlantSettings::default());
        let mut g = Vec::new();
        for k in 0..288u32 {
            plant.exercise(multipliers_at(sessions, 5 * k));
            g.push(plant.glucose_mg_dl());
            plant.advance_rates(5.0, u, 0.0);
        }
        g
    }

    #[test]
    fn exercise_lowers_glucose_plausibly_and_wears_off() {
        // 45 min at 60% VO2max with half the muscle mass, from minute 60, at the basal rate
        // and no meal. Moderate aerobic exercise on an unchanged basal lowers glucose in type
        // 1 diabetes by a few tens of mg/dL (the band asserted, 20-100, is deliberately
        // wide); the model gives 23 at the end and a largest gap of 38 mg/dL an hour later.
        let bout = crate::plant::exercise::Session {
            onset_min: 60,
            duration_min: 45,
            intensity_pct_vo2max: 60.0,
            active_muscle_fraction: 0.5,
        };
        let (rest, ex) = (day_with_exercise(&[]), day_with_exercise(&[bout]));
        let at = |m: u32| (m / 5) as usize;
        assert!(
            (rest[at(110)] - 115.0).abs() < 1e-6,
            "the control stays at 115"
        );
        let gap = |m: u32| rest[at(m)] - ex[at(m)];
        let (widest_min, widest) = (0..1440)
            .step_by(5)
            .map(|m| (m, gap(m)))
            .fold((0, f64::MIN), |b, x| if x.1 > b.1 { x } else { b });
        eprintln!(
            "gap at the end {:.1} mg/dL, widest {widest:.1} mg/dL at minute {widest_min}, \
             at minute 405 {:.1}",
            gap(110),
            gap(405)
        );
        assert!(gap(55).abs() < 1e-9, "no effect before the onset");
        assert!((20.0..100.0).contains(&widest), "largest fall {widest}");
        assert!(
            (105..405).contains(&widest_min),
            "widest gap at {widest_min}"
        );
        // From 5 h after the end every multiplier is 1: the plant is the patient's own again
        // and the gap (about 28 mg/dL then) closes at the pace of the patient's own
        // dynamics on a fixed basal, shrinking every hour (to about 7 by the day's end).
        assert!(gap(405) > 0.0);
        for m in (465..1440).step_by(60) {
            assert!(gap(m).abs() < gap(m - 60).abs() + 1e-9, "gap grows at {m}");
        }
        assert!(
            gap(1435) < gap(405) / 2.0,
            "gap at the end of the day {}",
            gap(1435)
        );
    }

    #[test]
    fn gut_matches_closed_form_meal_curve() {
        // With no pramlintide the two-compartment gut equals the OHSU closed form
        // UG(t) = D AG t exp(-t/tmaxG) / tmaxG^2.
        let (mut plant, u) = plant_at(115.0, PlantSettings::default());
        plant.eat(60.0, CarbRoute::Meal);
        let d = 60.0 * plant.params().gut_mmol_per_kg_per_g();
        let tmax = 40.0;
        let mut worst: f64 = 0.0;
        for minute in 1..=480 {
            plant.advance_rates(1.0, u, 0.0);
            let t = f64::from(minute);
            let exact = d * t * (-t / tmax).exp() / (tmax * tmax);
            worst = worst.max((plant.meal_appearance_mmol_per_kg_min() - exact).abs());
        }
        let peak = d / tmax * (-1.0f64).exp();
        assert!(worst < 1e-6 * peak, "worst {worst} vs peak {peak}");
    }

    #[test]
    fn euler5_appearance_is_the_closed_form_at_every_sample() {
        // The authors' scheme: the meal's rate of appearance entering glucose at each 5-min
        // sample is UG(t) = D AG t exp(-t/tmaxG) / tmaxG^2 exactly (zero in the meal's own
        // step), for the meal and for the 20-min rescue gut.
        let settings = PlantSettings {
            integrator: IntegratorKind::Euler5,
            ..Default::default()
        };
        for (route, tmax) in [(CarbRoute::Meal, 40.0), (CarbRoute::Rescue, 20.0)] {
            let (mut plant, u) = plant_at(115.0, settings);
            plant.eat(50.0, route);
            let d = 50.0 * plant.params().gut_mmol_per_kg_per_g();
            for k in 0..60 {
                let t = 5.0 * f64::from(k);
                let b = match route {
                    CarbRoute::Meal => idx::D2,
                    CarbRoute::Rescue => idx::R2,
                };
                let ug = plant.state()[b] / tmax;
                let exact = d * t * (-t / tmax).exp() / (tmax * tmax);
                assert!(
                    (ug - exact).abs() < 1e-12 * d,
                    "{route:?} at {t}: {ug} vs {exact}"
                );
                plant.advance_rates(5.0, u, 0.0);
            }
        }
    }

    #[test]
    fn euler5_gut_is_still_slowed_by_pramlintide() {
        let settings = PlantSettings {
            integrator: IntegratorKind::Euler5,
            ..Default::default()
        };
        let (mut plain, u) = plant_at(115.0, settings);
        let (mut slowed, _) = plant_at(115.0, settings);
        plain.eat(50.0, CarbRoute::Meal);
        slowed.eat(50.0, CarbRoute::Meal);
        let up = 45.0 * PG_PER_MCG / 70.0 / 5.0;
        slowed.advance_rates(5.0, u, up);
        plain.advance_rates(5.0, u, 0.0);
        for _ in 0..6 {
            slowed.advance_rates(5.0, u, 0.0);
            plain.advance_rates(5.0, u, 0.0);
        }
        assert!(slowed.state()[idx::D1] > 1.2 * plain.state()[idx::D1]);
    }

    #[test]
    fn two_compartments_is_exact_for_equal_and_unequal_rates() {
        for (k1, k2) in [(0.025, 0.025), (0.025, 0.05), (0.05, 0.0125)] {
            let (mut x1, mut x2) = (3.0, 0.5);
            for _ in 0..100_000 {
                let h = 1e-4;
                let (d1, d2) = (-k1 * x1, k1 * x1 - k2 * x2);
                // Midpoint steps: second order, far below the tolerance at this h.
                let (m1, m2) = (x1 + 0.5 * h * d1, x2 + 0.5 * h * d2);
                x1 += h * (-k1 * m1);
                x2 += h * (k1 * m1 - k2 * m2);
            }
            let (e1, e2) = two_compartments(3.0, 0.5, k1, k2, 10.0);
            assert!(
                (e1 - x1).abs() < 1e-9 && (e2 - x2).abs() < 1e-9,
                "{k1} {k2}"
            );
        }
    }

    #[test]
    fn basal_keeps_steady_state_for_24_hours() {
        for integrator in [IntegratorKind::Rk4, IntegratorKind::Euler5] {
            for target in [90.0, 115.0, 160.0, 250.0] {
                let settings = PlantSettings {
                    integrator,
                    ..Default::default()
                };
                let (mut plant, u) = plant_at(target, settings);
                let basal_u_per_5min = u * plant.params().weight_kg / MU_PER_U * 5.0;
                for step in 0..288 {
                    plant.advance(step * 5, 5, basal_u_per_5min, 0.0).unwrap();
                    let g = plant.glucose_mg_dl();
                    assert!(
                        (g - target).abs() < 0.1,
                        "{integrator:?} target {target}: {g} at step {step}"
                    );
                }
            }
        }
    }

    #[test]
    fn pramlintide_bolus_matches_sanity_figures() {
        // Derived check (docs/model.md, "Pramlintide"): 45 mcg in 70 kg peaks near P = 388 pg/mL about 7 min after the bolus.
        let (mut plant, u) = plant_at(115.0, PlantSettings::default());
        let up = 45.0 * PG_PER_MCG / 70.0; // the whole bolus in the first minute
        plant.advance_rates(1.0, u, up);
        let (mut peak, mut t_peak) = (plant.pramlintide_pg_per_ml(), 1);
        for minute in 2..=120 {
            plant.advance_rates(1.0, u, 0.0);
            let p = plant.pramlintide_pg_per_ml();
            if p > peak {
                peak = p;
                t_peak = minute;
            }
        }
        assert!((peak - 388.0).abs() < 0.03 * 388.0, "peak {peak}");
        assert!((5..=10).contains(&t_peak), "t_peak {t_peak}");
    }

    #[test]
    fn pramlintide_delays_meal_appearance_peak() {
        // Derived check: with 45 mcg at the meal, the appearance peak moves from 40 to about 178 min.
        let peak_time = |mcg: f64| {
            let (mut plant, u) = plant_at(115.0, PlantSettings::default());
            plant.eat(88.0, CarbRoute::Meal);
            plant.advance_rates(1.0, u, mcg * PG_PER_MCG / 70.0);
            let mut best = (0.0, 0);
            for minute in 2..=600 {
                plant.advance_rates(1.0, u, 0.0);
                let a = plant.meal_appearance_mmol_per_kg_min();
                if a > best.0 {
                    best = (a, minute);
                }
            }
            best.1
        };
        assert!((39..=41).contains(&peak_time(0.0)));
        let slowed = peak_time(45.0);
        assert!((160..=195).contains(&slowed), "slowed peak at {slowed} min");
    }

    #[test]
    fn divergence_is_an_error_not_a_panic() {
        let (mut plant, _) = plant_at(115.0, PlantSettings::default());
        // An absurd insulin dose drives glucose mass to zero.
        let r = (0..200).try_for_each(|k| plant.advance(k * 5, 5, 500.0, 0.0));
        assert!(matches!(r, Err(PlantError::Diverged { .. })));
    }
}
