//! The committed cohort against the published generator's distributions (and, when
//! ../shared is present, against the authors' own 99 patients), within sampling error.
//! Run with `--nocapture` to see the figures.

use crate::common;

use common::root;
use trial::cohort::{self, VirtualPatient, generate};
use trial::stats;

fn columns(ps: &[VirtualPatient]) -> [(&'static str, Vec<f64>); 4] {
    [
        (
            "sf1",
            ps.iter()
                .map(|p| p.physiology.ohsu().unwrap().sf1_per_min_per_mu_l)
                .collect(),
        ),
        (
            "sf2",
            ps.iter()
                .map(|p| p.physiology.ohsu().unwrap().sf2_per_min_per_mu_l)
                .collect(),
        ),
        (
            "sf3",
            ps.iter()
                .map(|p| p.physiology.ohsu().unwrap().sf3_per_mu_l)
                .collect(),
        ),
        (
            "weight_kg",
            ps.iter().map(|p| p.physiology.weight_kg()).collect(),
        ),
    ]
}

/// |z| below 3.5: a two-sided false-alarm rate of 5e-4 per statistic.
const Z_LIMIT: f64 = 3.5;

#[test]
fn committed_cohort_matches_the_generator_distribution() {
    let ps = cohort::load(&root().join("cohorts/ohsu99.csv")).unwrap();
    let n = ps.len() as f64;
    for ((name, xs), (mu, sigma)) in columns(&ps).iter().zip(generate::theoretical_moments(0.4)) {
        let (m, s) = (stats::mean(xs), stats::sd(xs));
        let z_mean = (m - mu) / (sigma / n.sqrt());
        let z_sd = (s - sigma) / (sigma / (2.0 * n).sqrt());
        eprintln!(
            "{name}: mean {m:.4e} (generator {mu:.4e}, z {z_mean:+.2}); sd {s:.4e} (generator {sigma:.4e}, z {z_sd:+.2})"
        );
        assert!(
            z_mean.abs() < Z_LIMIT && z_sd.abs() < Z_LIMIT,
            "{name} is outside sampling error"
        );
    }
}

#[test]
fn committed_cohort_matches_the_authors_population() {
    let Some(path) = trial::shared_inputs::shared_input(
        "ohsu_t1d_vpp/SingleHormone_VPP_create_2019.mat",
        "comparison with the authors' population",
    ) else {
        return;
    };
    let ours = cohort::load(&root().join("cohorts/ohsu99.csv")).unwrap();
    let theirs = cohort::import::import(&path, "vpp").unwrap();
    for ((name, a), (_, b)) in columns(&ours).iter().zip(columns(&theirs).iter()) {
        let (ma, mb) = (stats::mean(a), stats::mean(b));
        let se =
            (stats::sd(a).powi(2) / a.len() as f64 + stats::sd(b).powi(2) / b.len() as f64).sqrt();
        let z = (ma - mb) / se;
        eprintln!("{name}: ours {ma:.4e}, authors' {mb:.4e}, z {z:+.2}");
        assert!(
            z.abs() < Z_LIMIT,
            "{name}: the committed cohort differs from the authors' beyond sampling error"
        );
    }
}
