//! The OHSU code's own numbers, reproduced with `simulation.integrator = "euler5"` on the
//! authors' 2019 population file (read from ../shared when it is present, never committed).

use crate::common;

use common::{stderr, trial};
use std::path::PathBuf;
use trial::plant::steady_state::steady_state;
use trial::plant::{CarbRoute, IntegratorKind, OhsuParams, OhsuPlant, Plant, PlantSettings};

fn authors_file() -> Option<PathBuf> {
    trial::shared_inputs::shared_input(
        "ohsu_t1d_vpp/SingleHormone_VPP_create_2019.mat",
        "the OHSU code's numbers on the authors' file",
    )
}

/// The authors' 50 g meal test: from the 115 mg/dL steady state on its basal, 50 g at minute
/// 60 with a bolus of carbs/ICR delivered in that 5-min sample, exact doses, no rescue, 600
/// min of forward Euler; glucose of every sample (minute 0 = the initial state, minute
/// 5(k+1) = the state after step k).
fn meal_test(patient: &trial::cohort::VirtualPatient) -> Vec<f64> {
    let params = OhsuParams::from_physiology(patient.physiology.ohsu().unwrap());
    let ss = steady_state(&params, 115.0).unwrap();
    let settings = PlantSettings {
        integrator: IntegratorKind::Euler5,
        ..PlantSettings::default()
    };
    let mut plant = OhsuPlant::new(params, settings, ss.state);
    let basal_u = ss.insulin_mu_per_kg_min * patient.physiology.weight_kg() / 1000.0 * 5.0;
    let mut g = vec![plant.glucose_mg_dl()];
    for k in 0..120u32 {
        let mut dose = basal_u;
        if k == 12 {
            plant.eat(50.0, CarbRoute::Meal);
            dose += 50.0 / patient.therapy.icr_g_per_u;
        }
        plant.advance(5 * k, 5, dose, 0.0).unwrap();
        g.push(plant.glucose_mg_dl());
    }
    g
}

#[test]
fn subject_1_peaks_as_in_the_authors_code() {
    let Some(file) = authors_file() else {
        return;
    };
    let cohort = trial::cohort::import::import(&file, "vpp").unwrap();
    let g = meal_test(&cohort[0]);
    let (k, peak) = g
        .iter()
        .copied()
        .enumerate()
        .fold((0, f64::MIN), |b, (i, v)| if v > b.1 { (i, v) } else { b });
    eprintln!("subject 1: peak {peak:.4} mg/dL at minute {}", 5 * k);
    assert_eq!(5 * k, 140, "peak at minute {}", 5 * k);
    assert!((peak - 211.33).abs() < 0.01, "peak {peak}");
}

/// The same test through the scenario machinery (preset, `*` meal log, standard therapy,
/// exact pumps): every sample of every patient equals the hand-built loop above within
/// `tolerance` mg/dL. The pipeline delivers the cohort's basal, TDIR/1.78/24; the hand loop
/// the 115 mg/dL steady state's own. They are the same number for a cohort whose TDIR we
/// derived, and differ by up to 0.01 U/day of TDIR for the authors' file, whose TDIRlist
/// the import keeps (the authors' 4-day test delivers it).
fn pipeline_equals_hand_loop(cohort: Option<&std::path::Path>, tolerance: f64) {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/ohsu_meal_test.toml");
    let scenario = trial::scenario::load_with(&path, cohort, None).unwrap();
    let options = trial::run::engine::RunOptions {
        keep_traces: true,
        progress: false,
        ..Default::default()
    };
    let results = trial::run::engine::run(&scenario, &options);
    assert_eq!(results.len(), scenario.patients.len());
    let mut worst = 0.0f64;
    for (r, p) in results.iter().zip(&scenario.patients) {
        assert_eq!(r.patient_id, p.id);
        let trace = r.trace.as_ref().unwrap();
        let hand = meal_test(p);
        for (k, (a, b)) in trace.plasma_glucose_mg_dl.iter().zip(&hand).enumerate() {
            worst = worst.max((a - b).abs());
            assert!(
                (a - b).abs() < tolerance,
                "{} minute {}: {a} vs {b}",
                p.id,
                5 * k
            );
        }
    }
    eprintln!("largest difference {worst:.2e} mg/dL");
}

#[test]
fn the_preset_and_the_pipeline_reproduce_the_meal_test_on_the_committed_cohort() {
    pipeline_equals_hand_loop(None, 1e-9);
}

#[test]
fn the_preset_and_the_pipeline_reproduce_the_meal_test_on_the_authors_file() {
    let Some(file) = authors_file() else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("trial-ohsu-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("ohsu2019.csv");
    let cohort = trial::cohort::import::import(&file, "vpp").unwrap();
    trial::cohort::write_csv(&cohort, &csv).unwrap();
    pipeline_equals_hand_loop(Some(&csv), 0.05);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_preset_sets_the_authors_conventions_and_explicit_keys_win() {
    use trial::closed_loop::pump::PumpLimits;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let s = trial::scenario::load(&root.join("scenarios/ohsu/test_population.toml")).unwrap();
    assert_eq!(s.settings.plant.integrator, IntegratorKind::Euler5);
    assert_eq!(s.settings.insulin_pump, PumpLimits::EXACT);
    assert_eq!(s.settings.pramlintide_pump, PumpLimits::EXACT);
    assert_eq!(s.settings.rescue.delay_min, 15);
    assert_eq!(s.settings.start_glucose_mg_dl, 160.0);
    let sessions = s.settings.exercise.for_patient(&s.patients[0].id);
    assert_eq!(sessions.len(), 1);
    assert_eq!((sessions[0].onset_min, sessions[0].duration_min), (60, 45));
    let meals = s.meals.schedule(&s.patients[0].id, 0);
    assert_eq!(meals.days, 4);
    assert_eq!(meals.events.len(), 13);
    let grams: f64 = meals.events.iter().map(|e| e.carbs_g).sum();
    assert_eq!(grams, 947.0);

    // Keys given explicitly keep their values.
    let dir = std::env::temp_dir().join(format!("trial-preset-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root.join("scenarios/ohsu/test_population.toml"))
        .unwrap()
        .replace("../../cohorts/", &format!("{}/cohorts/", root.display()))
        .replace(
            "test_population_meals.csv",
            &format!(
                "{}/scenarios/ohsu/test_population_meals.csv",
                root.display()
            ),
        )
        + "\n[simulation]\nintegrator = \"rk4\"\n[rescue]\ndelay_min = 20\n";
    let own = dir.join("own.toml");
    std::fs::write(&own, text).unwrap();
    let s = trial::scenario::load(&own).unwrap();
    assert_eq!(s.settings.plant.integrator, IntegratorKind::Rk4);
    assert_eq!(s.settings.rescue.delay_min, 20);
    assert_eq!(s.settings.insulin_pump, PumpLimits::EXACT);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The authors' 4-day test runs; its exercise session is in the traces and drawn in the
/// meal figure (and a figure without exercise says nothing of it).
#[test]
fn the_four_day_test_runs_and_its_exercise_is_drawn() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let o = trial(&[
        "run",
        "scenarios/ohsu/test_population.toml",
        "--patients",
        "vp001,vp002",
        "--traces",
        "-q",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plot = |meal_min: &str| {
        let svg = tmp.path().join(format!("meal_{meal_min}.svg"));
        let o = trial(&[
            "plot",
            run.to_str().unwrap(),
            "--figure",
            "meal",
            "--patient",
            "vp001",
            "--meal-min",
            meal_min,
            "--out",
            svg.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(svg).unwrap()
    };
    // The session (minutes 60-110) is inside the window of the meal at minute 40.
    let with = plot("40");
    assert!(with.contains("exercise at 60% VO2max"), "no session drawn");
    assert!(with.contains("shaded: exercise"));
    // The meal on day 3 (minute 2830) has no exercise within its window.
    let without = plot("2830");
    assert!(!without.contains("exercise at"));
    assert!(!without.contains("shaded: exercise"));
}
