//! The steppable loop (src/closed_loop/simulation.rs): a patient advanced one period at a
//! time from outside, given the doses a `trial run --traces` recorded, reproduces that run's
//! CGM and plasma glucose, for every arm kind of the smoke MPC scenario (standard therapy,
//! MPC unaware and aware, independent dual-hormone, with the meal detector).

use crate::common;
use common::{root, run_scenario};
use trial::closed_loop::controller::{Command, PramlintidePlan};
use trial::closed_loop::simulation::Simulation;
use trial::rng::patient_seed;
use trial::scenario;
use trial::table::parquet::ParquetFile;

#[test]
fn stepping_with_a_cli_traces_doses_reproduces_its_glucose() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let file = root().join("scenarios/smoke_mpc.toml");
    let o = run_scenario(&file, &out, &["--traces"]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let traces = ParquetFile::read(&out.join("traces.parquet"), "").unwrap();
    let number = |name: &str| -> Vec<f64> {
        let v = traces.numbers(name).unwrap();
        v.into_iter()
            .map(|x| x.expect("no missing values"))
            .collect()
    };
    let (arm, patient) = (
        traces.text("arm").unwrap(),
        traces.text("patient_id").unwrap(),
    );
    let (cgm, plasma) = (number("cgm_mg_dl"), number("plasma_glucose_mg_dl"));
    let (insulin, pram) = (number("insulin_u"), number("pramlintide_mcg"));

    let s = scenario::load(&file).unwrap();
    let (mut worst, mut periods, mut traces_checked) = (0.0_f64, 0, 0);
    for a in &s.arms {
        for p in &s.patients {
            let rows: Vec<usize> = (0..arm.len())
                .filter(|&i| arm[i] == a.name && patient[i] == p.id)
                .collect();
            assert!(!rows.is_empty(), "no trace of {} in {}", p.id, a.name);
            let seed = patient_seed(s.seed, &p.id);
            let schedule = s.meals.schedule(&p.id, seed);
            // The recorded pramlintide is given as a command (the independent plan), so
            // every arm's doses come from outside, through the scenario's own pumps.
            let mut sim = Simulation::new(
                p,
                &schedule,
                &s.settings,
                a.announce,
                PramlintidePlan::Independent,
                seed,
            )
            .unwrap();
            assert_eq!(sim.periods(), rows.len());
            for &i in &rows {
                sim.begin();
                worst = worst
                    .max((sim.observation().cgm_mg_dl - cgm[i]).abs())
                    .max((sim.plasma_glucose_mg_dl() - plasma[i]).abs());
                let given = sim
                    .deliver(Command {
                        insulin_u: insulin[i],
                        pramlintide_mcg: pram[i],
                    })
                    .unwrap();
                assert_eq!(
                    (given.insulin_u, given.pramlintide_mcg),
                    (insulin[i], pram[i])
                );
                periods += 1;
            }
            assert!(sim.is_done());
            let result = sim.finish(None);
            assert_eq!(result.trace.cgm_mg_dl.len(), rows.len());
            traces_checked += 1;
        }
    }
    // Measured: 0 (the same operations in the same order).
    assert!(worst <= 1e-9, "largest glucose difference {worst} mg/dL");
    assert!(
        traces_checked >= 4 * 6 && periods > 1000,
        "{traces_checked} traces, {periods}"
    );
    // Some arm delivered pramlintide, and the doses were not all basal: the test steps
    // through meals, boluses and pramlintide, not an idle loop.
    assert!(pram.iter().any(|&x| x > 0.0));
}
