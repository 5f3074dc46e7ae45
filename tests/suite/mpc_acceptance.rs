//! Closed-loop acceptance of the MPC on the committed cohort (issue 3): basal days from
//! 160 mg/dL, an unannounced meal, and the pram-aware model's slower predicted rise.

use std::path::PathBuf;
use trial::closed_loop::cgm::{SensorKind, SensorSettings};
use trial::closed_loop::controller::{Controller, Mpc, MpcSettings, PramlintidePlan};
use trial::closed_loop::pump::PumpLimits;
use trial::closed_loop::rescue::RescueSettings;
use trial::closed_loop::{AnnounceSettings, LoopResult, LoopSettings, run_patient};
use trial::cohort::{self, VirtualPatient};
use trial::meals::{MealEvent, MealKind, MealSchedule};
use trial::plant::PlantSettings;

fn cohort() -> Vec<VirtualPatient> {
    cohort::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("cohorts/ohsu99.csv")).unwrap()
}

fn settings() -> LoopSettings {
    LoopSettings {
        start_glucose_mg_dl: 160.0,
        plant: PlantSettings::default(),
        sensor: SensorSettings {
            kind: SensorKind::Ideal,
            clip_mg_dl: None,
            lag_min: 0.0,
        },
        insulin_pump: PumpLimits {
            increment: 0.05,
            max_per_period: 25.0,
        },
        pramlintide_pump: PumpLimits {
            increment: 0.3,
            max_per_period: 150.0,
        },
        rescue: RescueSettings::default(),
        exercise: Default::default(),
        circadian: Default::default(),
        outcome_signal: Default::default(),
        hazards: Default::default(),
        variability: Default::default(),
    }
}

const NONE: AnnounceSettings = AnnounceSettings {
    fraction: 0.0,
    delay_min: 0,
};

fn run(
    p: &VirtualPatient,
    schedule: &MealSchedule,
    mpc: MpcSettings,
    plan: PramlintidePlan,
) -> LoopResult {
    let mut c = Mpc::new(
        MpcSettings {
            pramlintide: plan,
            ..mpc
        },
        p.physiology.weight_kg(),
        p.therapy.basal_u_per_h,
    );
    run_patient(
        p,
        schedule,
        &settings(),
        NONE,
        plan,
        &mut c as &mut dyn Controller,
        1,
    )
    .unwrap()
}

/// The data-collection controller of scenarios/mdd/dataset.toml: the MPC's mechanics are
/// tested on it, apart from the calibrated defaults (protocol A's much larger insulin weight
/// makes a slower controller; the tests below say by how much).
fn reference_mpc() -> MpcSettings {
    let mut s = MpcSettings {
        insulin_weight: 3000.0,
        max_iob_fraction_tdi: Some(0.025),
        reference_tau_min: 30.0,
        ..MpcSettings::default()
    };
    s.estimator.disturbance_sd = 0.25;
    s
}

/// From 160 mg/dL on a basal day every patient settles into 90-140 mg/dL and stays there,
/// never below 70: within 4 h with the reference controller (slowest measured: 225 min),
/// within 11 h at the defaults (protocol A's best, a model-trusting estimator: slowest
/// measured 645 min; the defaults before the rule of calibration/README.md took 395 min, with
/// a bound of 8 h). A slow controller at the seed's insulin-only operating point is part of
/// the calibration's finding (README, "Calibration and current results").
#[test]
fn basal_day_from_160_settles_in_90_140_without_lows() {
    for (settings, hours) in [(reference_mpc(), 4), (MpcSettings::default(), 11)] {
        settles_within(settings, hours);
    }
}

fn settles_within(settings: MpcSettings, hours: usize) {
    let schedule = MealSchedule {
        days: 1,
        events: vec![],
    };
    let mut worst_settle = 0;
    let mut failures = Vec::new();
    for p in cohort() {
        let r = run(&p, &schedule, settings.clone(), PramlintidePlan::None);
        let cgm = &r.trace.cgm_mg_dl;
        let min = cgm.iter().copied().fold(f64::INFINITY, f64::min);
        // First step from which every later reading is in 90-140.
        let settle = (0..cgm.len())
            .find(|&k| cgm[k..].iter().all(|g| (90.0..=140.0).contains(g)))
            .unwrap_or(cgm.len());
        worst_settle = worst_settle.max(settle);
        if settle > hours * 12 || min < 70.0 {
            failures.push(format!(
                "{}: settles at {} min, min {min:.1}",
                p.id,
                settle * 5
            ));
        }
    }
    eprintln!(
        "insulin weight {}: slowest settling {} min",
        settings.insulin_weight,
        worst_settle * 5
    );
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The reference controller answers an unannounced 60 g meal with insulin above basal within
/// 30 min of the glucose rise, in every patient.
#[test]
fn unannounced_meal_raises_insulin_within_30_min_of_the_glucose_rise() {
    let meal_min = 360;
    let schedule = MealSchedule {
        days: 1,
        events: vec![MealEvent {
            minutes: meal_min,
            carbs_g: 60.0,
            kind: MealKind::Meal,
        }],
    };
    let mut failures = Vec::new();
    let mut worst = 0;
    for p in cohort() {
        let r = run(&p, &schedule, reference_mpc(), PramlintidePlan::None);
        let (cgm, ins) = (&r.trace.cgm_mg_dl, &r.trace.insulin_u);
        let k0 = (meal_min / 5) as usize;
        let basal_step = p.therapy.basal_u_per_h / 12.0;
        // The rise: the first reading 5 mg/dL above the reading at the meal.
        let rise = (k0..cgm.len())
            .find(|&k| cgm[k] >= cgm[k0] + 5.0)
            .expect("a 60 g meal raises glucose");
        // Insulin above basal (beyond one pump increment of rounding) within 30 min of it.
        let respond = (rise..rise + 7).find(|&k| ins[k] > basal_step + 0.05);
        match respond {
            Some(k) => worst = worst.max(k - rise),
            None => failures.push(format!(
                "{}: no insulin above basal within 30 min of the rise at {} min",
                p.id,
                rise * 5
            )),
        }
    }
    eprintln!("slowest response: {} min after the rise", worst * 5);
    assert!(failures.is_empty(), "{failures:#?}");
}

proptest::proptest! {
    #![proptest_config(proptest::test_runner::Config { cases: 12, ..Default::default() })]
    /// Whatever the meals and the sensor noise, doses stay within [0, limit] and no insulin
    /// above basal is delivered while the CGM reads below 70 mg/dL, in every pramlintide arm.
    #[test]
    fn doses_respect_limits_and_the_low_glucose_rule(
        patient in 0usize..99,
        meals in proptest::collection::vec((0u32..1440, 5.0f64..150.0), 0..6),
        plan in 0usize..4,
        seed in 0u64..1000,
    ) {
        let p = &cohort()[patient];
        let mut events: Vec<MealEvent> = meals.iter().map(|&(m, g)| MealEvent { minutes: m, carbs_g: g, kind: MealKind::Meal }).collect();
        events.sort_by_key(|e| e.minutes);
        let schedule = MealSchedule { days: 1, events };
        let (plan, aware) = [
            (PramlintidePlan::None, false),
            (PramlintidePlan::FixedRatio { mcg_per_u: 6.0 }, true),
            (PramlintidePlan::Basal { mcg_per_h: 6.0 * p.therapy.basal_u_per_h }, true),
            (PramlintidePlan::Independent, true),
        ][plan];
        let mut s = settings();
        s.sensor = SensorSettings { kind: SensorKind::DexcomG6, clip_mg_dl: Some((40.0, 400.0)), lag_min: 0.0 };
        let mpc = MpcSettings { pram_aware: aware, pramlintide: plan, ..MpcSettings::default() };
        let mut c = Mpc::new(mpc.clone(), p.physiology.weight_kg(), p.therapy.basal_u_per_h);
        let r = run_patient(p, &schedule, &s, NONE, plan, &mut c as &mut dyn Controller, seed).unwrap();
        let basal_step = p.therapy.basal_u_per_h / 12.0;
        let cap = (mpc.max_basal_multiple * basal_step).min(s.insulin_pump.max_per_period);
        for k in 0..r.trace.cgm_mg_dl.len() {
            let (u, pr, g) = (r.trace.insulin_u[k], r.trace.pramlintide_mcg[k], r.trace.cgm_mg_dl[k]);
            proptest::prop_assert!(u >= 0.0 && u <= cap + 0.05 + 1e-9, "insulin {u} at step {k}");
            proptest::prop_assert!(pr >= 0.0 && pr <= s.pramlintide_pump.max_per_period + 1e-9, "pramlintide {pr}");
            if g < 70.0 {
                proptest::prop_assert!(u <= basal_step + 1e-9, "insulin {u} while CGM {g}");
            }
        }
    }
}

/// The exact active-set QP solver against clarabel (at 1e-12 tolerances) on every MPC step of
/// two committed smoke scenarios, every MPC arm (insulin-only to the 10-variable independent
/// arm, with and without meal detection). Wherever clarabel classifies every bound
/// decisively: the same variables at the same bounds, and decisions within 1e-8 (U or mcg)
/// of clarabel's solution polished on its active set. Everywhere: the active-set solution's
/// objective is never above clarabel's (beyond 1e-12 relative). The steps with a weakly
/// active bound, which an interior-point method cannot classify, are counted and must stay
/// rare.
#[test]
fn active_set_qp_matches_clarabel_on_every_step_of_the_smoke_scenarios() {
    use trial::closed_loop::controller::mpc::QpCheck;
    use trial::closed_loop::controller::{Command, Observation};
    use trial::scenario::{self, ControllerConfig};
    struct Checked {
        inner: Mpc,
        checks: Vec<QpCheck>,
    }
    impl Controller for Checked {
        fn step(&mut self, obs: &Observation<'_>) -> Command {
            let c = self.inner.step(obs);
            if let Some(q) = self.inner.last_step.qp_check {
                self.checks.push(q);
            }
            c
        }
    }
    let (mut steps, mut worst, mut mismatched) = (0, 0.0f64, 0);
    let (mut indecisive, mut worst_excess) = (0usize, f64::NEG_INFINITY);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for file in ["scenarios/smoke_mpc.toml", "scenarios/smoke_sweep.toml"] {
        let s = scenario::load(&root.join(file)).unwrap();
        for arm in &s.arms {
            let ControllerConfig::Mpc(settings) = &arm.controller else {
                continue;
            };
            for p in &s.patients {
                let seed = trial::rng::patient_seed(s.seed, &p.id);
                let schedule = s.meals.schedule(&p.id, seed);
                let plan = arm.pramlintide.plan(p);
                let mut c = Checked {
                    inner: Mpc::new(
                        MpcSettings {
                            pramlintide: plan,
                            check_qp: true,
                            ..settings.clone()
                        },
                        p.physiology.weight_kg(),
                        p.therapy.basal_u_per_h,
                    ),
                    checks: Vec::new(),
                };
                run_patient(p, &schedule, &s.settings, arm.announce, plan, &mut c, seed).unwrap();
                for q in &c.checks {
                    steps += 1;
                    worst = worst.max(q.max_abs_difference);
                    mismatched += usize::from(!q.same_active_set);
                    indecisive += usize::from(!q.decisive);
                    worst_excess = worst_excess.max(q.objective_excess);
                }
            }
        }
    }
    eprintln!(
        "{steps} QPs: {indecisive} with a weakly active bound; elsewhere largest difference \
         {worst:e}, {mismatched} active-set mismatches; largest objective excess {worst_excess:e}"
    );
    assert!(steps > 60_000, "{steps}");
    assert_eq!(mismatched, 0);
    assert!(worst <= 1e-8, "{worst:e}");
    assert!(worst_excess <= 1e-12, "{worst_excess:e}");
    assert!(indecisive * 100 < steps, "{indecisive} of {steps}");
}
