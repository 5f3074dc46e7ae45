//! The UVA/Padova population: the committed cohort is simglucose's patients (rebuilt from
//! simglucose's files when ../shared has them), and the scenario pipeline drives the plant
//! exactly as a hand-written loop does. The model's own oracles (steady state, gastric
//! emptying, mass balance, integration accuracy, pramlintide) are unit tests in
//! src/plant/uva_padova.rs.

use crate::common;

use common::{root, trial};
use trial::cohort::Physiology;
use trial::plant::uva_padova::UvaPadovaPlant;
use trial::plant::{CarbRoute, Plant, pramlintide::GutSlowing};

#[test]
fn the_committed_cohort_is_simglucoses_patients() {
    let Some(params) = trial::shared_inputs::shared_input(
        "peer-data/simglucose/vpatient_params.csv",
        "the committed cohort is simglucose's patients",
    ) else {
        return;
    };
    let dir = params.parent().unwrap().to_path_buf();
    let out = std::env::temp_dir().join(format!("trial-uva-{}.csv", std::process::id()));
    let o = trial(&[
        "cohort",
        "import",
        dir.join("vpatient_params.csv").to_str().unwrap(),
        "--quest",
        dir.join("Quest.csv").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let made = std::fs::read(&out).unwrap();
    std::fs::remove_file(&out).unwrap();
    assert!(
        made == std::fs::read(root().join("cohorts/uva_padova_30.csv")).unwrap(),
        "cohorts/uva_padova_30.csv differs from a fresh import"
    );
}

#[test]
fn the_parity_scenario_drives_the_plant_as_a_hand_written_loop() {
    let path = root().join("scenarios/uva_padova/simglucose_parity.toml");
    let scenario = trial::scenario::load(&path).unwrap();
    assert_eq!(scenario.patients.len(), 30);
    let options = trial::run::engine::RunOptions {
        keep_traces: true,
        progress: false,
        ..Default::default()
    };
    let results = trial::run::engine::run(&scenario, &options);
    for (r, p) in results.iter().zip(&scenario.patients) {
        let Physiology::UvaPadova(params) = &p.physiology else {
            panic!("{} is not a UVA/Padova patient", p.id)
        };
        let mut plant = UvaPadovaPlant::new((**params).clone(), GutSlowing::Paper, 0.25);
        let basal_u = params.basal_u_per_h() / 12.0;
        let trace = r.trace.as_ref().unwrap();
        for k in 0..288u32 {
            let (ours, hand) = (
                trace.plasma_glucose_mg_dl[k as usize],
                plant.glucose_mg_dl(),
            );
            assert!(
                (ours - hand).abs() < 1e-9,
                "{} minute {}: {ours} vs {hand}",
                p.id,
                5 * k
            );
            if let Some(g) = [(60, 50.0), (420, 70.0), (780, 60.0), (1140, 30.0)]
                .iter()
                .find(|(m, _)| *m == 5 * k)
                .map(|(_, g)| *g)
            {
                plant.eat(g, CarbRoute::Meal);
            }
            plant.advance(5 * k, 5, basal_u, 0.0).unwrap();
        }
        // The basal holds the steady state until the first meal.
        assert!(
            (trace.plasma_glucose_mg_dl[12] - params.gb).abs() < 1e-6,
            "{}",
            p.id
        );
        // A meal without a bolus raises glucose.
        let peak = trace
            .plasma_glucose_mg_dl
            .iter()
            .copied()
            .fold(f64::MIN, f64::max);
        assert!(peak > params.gb + 20.0, "{}: peak {peak}", p.id);
    }
}
