//! What `trial twin fit` writes (docs/twin.md, "What a fit writes"): the posterior draws as a
//! UVA/Padova cohort `trial run --cohort` takes, the MAP twin as a one-patient cohort, the
//! draws' parameters, the record beside the twin's band, the record's meals as a scenario's
//! meal file, and the fit report.

use super::fit::{Fit, FitOptions, patient};
use super::parameters::NAMES;
use super::replay::Agreement;
use crate::units::CONTROL_PERIOD_MIN;
use std::fmt::Write as _;
use std::path::Path;

/// A directory beside the fit's `--out` the files are written into first; removed when
/// dropped. [`Staging::commit`] moves them into `--out`, so a failure part-way leaves
/// `--out` as it was.
pub(crate) struct Staging {
    dir: std::path::PathBuf,
    out: std::path::PathBuf,
}

impl Staging {
    pub(crate) fn new(out: &Path) -> std::io::Result<Staging> {
        let name = out
            .file_name()
            .ok_or_else(|| std::io::Error::other("--out has no directory name"))?;
        let parent = out.parent().filter(|p| !p.as_os_str().is_empty());
        let dir = parent.unwrap_or(Path::new(".")).join(format!(
            ".{}.fit-{}",
            name.to_string_lossy(),
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        Ok(Staging {
            dir,
            out: out.to_path_buf(),
        })
    }

    pub(crate) fn dir(&self) -> &Path {
        &self.dir
    }

    /// Moves the written files into `--out` (made if missing), replacing files of the same
    /// names.
    pub(crate) fn commit(&self, names: &[&str]) -> std::io::Result<()> {
        std::fs::create_dir_all(&self.out)?;
        // Refuse before moving anything if a name is taken by something other than a file.
        for n in names {
            let to = self.out.join(n);
            if to.symlink_metadata().is_ok_and(|m| !m.is_file()) {
                return Err(std::io::Error::other(format!(
                    "{} exists and is not a regular file",
                    to.display()
                )));
            }
        }
        for n in names {
            let to = self.out.join(n);
            std::fs::rename(self.dir.join(n), &to)
                .map_err(|e| std::io::Error::other(format!("{}: {e}", to.display())))?;
        }
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The files a fit writes into its directory.
pub(crate) const FILES: [&str; 6] = [
    "cohort.csv",
    "map.csv",
    "draws.csv",
    "fit.csv",
    "meals.csv",
    "fit.md",
];

/// Patient id of draw `i` (0-based) in the twin cohort.
pub(crate) fn draw_id(i: usize) -> String {
    format!("twin_{:04}", i + 1)
}

/// Writes every file of the fit into `out` (a directory) and returns their names.
pub(crate) fn write(
    out: &Path,
    fit: &Fit,
    record: &super::record::Record,
    whole: &super::record::Record,
    options: &FitOptions,
) -> std::io::Result<Vec<&'static str>> {
    let cohort: Vec<_> = fit
        .draws
        .iter()
        .enumerate()
        .map(|(i, (t, _))| patient(fit, draw_id(i), *t, options.weight_kg))
        .collect();
    crate::cohort::uva_padova::write_csv(&cohort, &out.join("cohort.csv"))?;
    crate::cohort::uva_padova::write_csv(
        &[patient(fit, "twin_map".into(), fit.map, options.weight_kg)],
        &out.join("map.csv"),
    )?;
    let mut draws = format!("patient_id,{},log_posterior\n", NAMES.join(","));
    for (i, (t, lp)) in fit.draws.iter().enumerate() {
        let values: Vec<String> = t.values().iter().map(f64::to_string).collect();
        let _ = writeln!(draws, "{},{},{lp}", draw_id(i), values.join(","));
    }
    crate::atomic::write(&out.join("draws.csv"), draws.as_bytes())?;
    let mut trace = String::from(
        "minutes,cgm_mg_dl,twin_map_mg_dl,twin_p05_mg_dl,twin_p50_mg_dl,twin_p95_mg_dl\n",
    );
    for (k, band) in fit.band.iter().enumerate() {
        let cgm = record.cgm_mg_dl[k].map_or(String::new(), |y| y.to_string());
        let _ = writeln!(
            trace,
            "{},{cgm},{},{},{},{}",
            k as u32 * CONTROL_PERIOD_MIN,
            fit.map_glucose[k],
            band[0],
            band[1],
            band[2]
        );
    }
    crate::atomic::write(&out.join("fit.csv"), trace.as_bytes())?;
    // The whole record's meals (also those after --days) as a scenario's meal file ([meals]
    // source = "csv"), minutes from the record's start, for every patient of the cohort.
    let mut meals = String::from("patient_id,minutes,carbs_g\n");
    for (k, g) in whole.carbs_g.iter().enumerate() {
        if *g > 0.0 {
            let _ = writeln!(meals, "*,{},{g}", k as u32 * CONTROL_PERIOD_MIN);
        }
    }
    crate::atomic::write(&out.join("meals.csv"), meals.as_bytes())?;
    crate::atomic::write(&out.join("fit.md"), report(fit, record, options).as_bytes())?;
    Ok(FILES.to_vec())
}

/// One line of the MAP point and its agreement, for the terminal.
pub(crate) fn summary(fit: &Fit) -> String {
    let v = fit.map.values();
    let parts: Vec<String> = NAMES
        .iter()
        .zip(v)
        .map(|(n, x)| format!("{n} {x:.3}"))
        .collect();
    format!(
        "{}; {}",
        parts.join(", "),
        agreement_text(fit.map_agreement)
    )
}

fn agreement_text(a: Agreement) -> String {
    format!("MARD {:.2} %, RMSE {:.2} mg/dL", a.mard_pct, a.rmse_mg_dl)
}

/// fit.md: the record, the base and prior, MAP, posterior intervals, convergence and fit.
fn report(fit: &Fit, record: &super::record::Record, options: &FitOptions) -> String {
    let mut s = String::new();
    let days = fit.inputs.bins() as f64 * f64::from(CONTROL_PERIOD_MIN) / 1440.0;
    let _ = writeln!(s, "# Twin of {}\n", record.path.display());
    let _ = writeln!(
        s,
        "{:.2} days, {} CGM readings; UVA/Padova twin of base patient `{}` at {} kg, mean basal {:.4} U/h. \
         MAP after {} simulations; {} walkers x ({} burn-in + {} kept) iterations; \
         {} draws; seed {}. (The run time is printed, not written, so that a fit's files are the same bytes each time.)\n",
        days,
        record.notes.readings,
        fit.base_id,
        options.weight_kg,
        fit.inputs.steady_basal_u_per_h,
        fit.map_evaluations,
        options.walkers,
        options.burn_in,
        options.iterations,
        fit.draws.len(),
        options.seed
    );
    let _ = writeln!(
        s,
        "Agreement with the record: MAP twin {} (log posterior {:.2}); posterior median {}.\n",
        agreement_text(fit.map_agreement),
        fit.map_log_posterior,
        agreement_text(fit.median_agreement)
    );
    let _ = writeln!(
        s,
        "| parameter | prior median (5-95 %) | MAP | posterior median (5-95 %) | split R-hat | autocorrelation time, iterations |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    let map = fit.map.values();
    // Computed once per parameter; a NaN (no walker moved, or tau longer than half the kept
    // chain can show) makes the largest NaN, which is flagged.
    let r_hats: Vec<f64> = (0..NAMES.len())
        .map(|i| fit.chains.split_r_hat(i))
        .collect();
    let taus: Vec<f64> = (0..NAMES.len())
        .map(|i| fit.chains.autocorrelation_time(i))
        .collect();
    let largest = |v: &[f64]| {
        v.iter().copied().fold(0.0, |a: f64, b| {
            if a.is_nan() || b.is_nan() {
                f64::NAN
            } else {
                a.max(b)
            }
        })
    };
    let (worst, tau) = (largest(&r_hats), largest(&taus));
    for (i, (name, pm, p5, p95)) in fit.prior.intervals().into_iter().enumerate() {
        let mut v: Vec<f64> = fit.draws.iter().map(|(t, _)| t.values()[i]).collect();
        let [d05, d50, d95] = crate::stats::p05_p50_p95(&mut v);
        let _ = writeln!(
            s,
            "| `{name}` | {pm:.4} ({p5:.4}-{p95:.4}) | {:.4} | {:.4} ({:.4}-{:.4}) | {:.3} | {:.1} |",
            map[i], d50, d05, d95, r_hats[i], taus[i]
        );
    }
    let warnings = warnings(fit);
    if !warnings.is_empty() {
        let _ = writeln!(s, "\n**Warnings**\n");
        for w in warnings {
            let _ = writeln!(s, "- {w}");
        }
    }
    let _ = writeln!(
        s,
        "\nAcceptance {:.3}. Convergence: largest split R-hat {worst:.3} ({}); the longest \
         autocorrelation time is {tau:.1} iterations against {} kept ({}).",
        fit.chains.acceptance,
        if worst < 1.05 {
            "below 1.05"
        } else {
            "**not below 1.05: run longer (--iterations)**"
        },
        options.iterations,
        if options.iterations as f64 >= 50.0 * tau {
            "at least 50 times as long"
        } else {
            "**not shown to be less than a fiftieth of it: run longer (--iterations)**"
        }
    );
    s
}

/// What fit.md flags beside convergence: a MAP parameter at the edge of the prior's support
/// (the record pushes it beyond the population's kind), a twin whose glucose falls below
/// 40 mg/dL, and agreement worse than 20 % MARD.
fn warnings(fit: &Fit) -> Vec<String> {
    let z: Vec<f64> = fit.map.values().iter().map(|v| v.ln()).collect();
    let mut w: Vec<String> = (0..NAMES.len())
        .filter(|&i| fit.prior.at_edge(&z, i))
        .map(|i| {
            format!(
                "`{}` is at the edge of the prior's support ({} SDs): the record asks for a \
                 patient unlike the population's; check the record and the weight",
                NAMES[i],
                super::population::SUPPORT_SD
            )
        })
        .collect();
    let low = fit
        .map_glucose
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if low < 40.0 {
        w.push(format!(
            "the MAP twin's glucose falls to {low:.1} mg/dL on the record's inputs"
        ));
    }
    if fit.map_agreement.mard_pct > 20.0 {
        w.push(format!(
            "the MAP twin follows the record poorly (MARD {:.1} %)",
            fit.map_agreement.mard_pct
        ));
    }
    w
}
