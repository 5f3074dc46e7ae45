//! `trial twin import RECORD [--out FILE]`: a person's record read, checked and put on the
//! 5-minute grid; `trial twin fit RECORD --weight KG --out DIR`: a UVA/Padova twin fitted to
//! it, its posterior sampled; `trial twin replay RECORD --cohort TWIN.csv`: a record's inputs
//! replayed on a twin (docs/twin.md).

use super::{Failure, check_output_file};
use crate::error::InputError;
use crate::twin::fit::FitOptions;
use crate::twin::{fit, fit_output, import, population, record};
use anyhow::Context;
use clap::Subcommand;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Subcommand, Debug)]
pub enum TwinCommand {
    /// Read a record (`time,cgm_mg_dl|cgm_mmol_l[,carbs_g][,bolus_u][,basal_u_per_h]`), say
    /// what it holds (span, units, gaps, duplicates, UTC offsets), and with --out write it on
    /// the 5-minute grid.
    Import {
        /// The record (docs/twin.md, "The record").
        record: PathBuf,
        /// Where the record on the 5-minute grid goes (CSV).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Fit a UVA/Padova twin to a record (it must give basal_u_per_h): MAP, then an ensemble
    /// MCMC; writes the draws as a cohort `trial run --cohort` takes, the MAP twin, the
    /// draws' parameters, the record beside the twin's band, and fit.md.
    Fit(FitArgs),
    /// Replay a record's own inputs (carbohydrate, boluses, basal) on every patient of a
    /// twin cohort (`trial twin fit`'s cohort.csv or map.csv): the band of the twin's glucose
    /// against the record's readings, from --from-min on (a held-out stretch).
    Replay {
        /// The record (it must give basal_u_per_h).
        record: PathBuf,
        /// The twin cohort.
        #[arg(long)]
        cohort: PathBuf,
        /// Compare readings from this minute of the record on (0: all of it).
        #[arg(long, default_value_t = 0)]
        from_min: u32,
        /// Where the band goes (CSV: minutes, reading, 5/50/95 %).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Threads (default: every core).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// A simulated patient's trace (a run with --traces) as a record: CGM, carbohydrate, and
    /// insulin as the cohort therapy's basal rate plus boluses of the rest. For fitting a
    /// twin to a virtual patient whose truth is known.
    Record {
        /// The run directory.
        run: PathBuf,
        #[arg(long)]
        arm: String,
        #[arg(long)]
        patient: String,
        /// The cohort the run drew the patient from (default: the one its run.json names).
        #[arg(long)]
        cohort: Option<PathBuf>,
        /// Where the record goes (CSV).
        #[arg(long)]
        out: PathBuf,
    },
    /// The credible bands of a run on a twin's draws (each patient one draw): every arm's
    /// outcomes' 5/50/95 %, and with --baseline each other arm's draw-by-draw change from it.
    Bands {
        /// The run directory (`trial run SCENARIO --cohort TWIN/cohort.csv`).
        run: PathBuf,
        /// The arm the others are compared with, draw by draw.
        #[arg(long)]
        baseline: Option<String>,
        /// Where the table goes (CSV); the Markdown is printed.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// `trial twin fit`'s arguments.
#[derive(clap::Args, Debug)]
pub struct FitArgs {
    /// The record (docs/twin.md, "The record").
    pub record: PathBuf,
    /// The person's weight, kg.
    #[arg(long = "weight")]
    pub weight_kg: f64,
    /// The model of the twin (only uva_padova is built).
    #[arg(long, default_value = "uva_padova")]
    pub model: String,
    /// A UVA/Padova cohort for the base patient and the prior (default: the 30 patients
    /// simglucose ships, built in).
    #[arg(long)]
    pub population: Option<PathBuf>,
    /// The base patient's id (default: the population's patient nearest in weight).
    #[arg(long)]
    pub base: Option<String>,
    /// Fit on the record's first DAYS days only (the rest can be held out: `trial twin
    /// replay --from-min`); meals.csv still has every meal of the record.
    #[arg(long)]
    pub days: Option<f64>,
    /// Posterior draws kept (the twin cohort's patients).
    #[arg(long, default_value_t = FitOptions::DEFAULT_DRAWS)]
    pub draws: usize,
    #[arg(long, default_value_t = FitOptions::DEFAULT_WALKERS)]
    pub walkers: usize,
    #[arg(long, default_value_t = FitOptions::DEFAULT_BURN_IN)]
    pub burn_in: usize,
    /// Iterations kept after the burn-in.
    #[arg(long, default_value_t = FitOptions::DEFAULT_ITERATIONS)]
    pub iterations: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// The directory the fit goes to.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(cmd: TwinCommand) -> Result<ExitCode, Failure> {
    match cmd {
        TwinCommand::Import { record: path, out } => {
            if let Some(out) = &out {
                check_output_file("--out", out)?;
                crate::output_guard::refuse_overwriting_inputs(
                    "--out",
                    [path.as_path()],
                    std::slice::from_ref(out),
                )?;
            }
            let r = record::read(&path)?;
            for line in import::summary(&r) {
                println!("{line}");
            }
            if let Some(out) = &out {
                crate::atomic::write(out, import::to_csv(&r).as_bytes())
                    .with_context(|| format!("writing {}", out.display()))?;
                println!("wrote {}", out.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        TwinCommand::Fit(args) => fit_command(args),
        TwinCommand::Replay {
            record: path,
            cohort,
            from_min,
            out,
            threads,
        } => replay(&path, &cohort, from_min, out.as_deref(), threads),
        TwinCommand::Record {
            run,
            arm,
            patient,
            cohort,
            out,
        } => {
            check_output_file("--out", &out)?;
            crate::output_guard::refuse_overwriting_inputs(
                "--out",
                [run.join("traces.parquet").as_path()]
                    .into_iter()
                    .chain(cohort.as_deref()),
                std::slice::from_ref(&out),
            )?;
            let cohort_path = match cohort {
                Some(c) => c,
                None => crate::run::record::RunRecord::read(&run)
                    .and_then(|r| r.input("cohort"))
                    .map(|(p, _)| PathBuf::from(p))
                    .ok_or_else(|| {
                        InputError::arg("--cohort", "the run's run.json names no cohort: give it")
                    })?,
            };
            let who = crate::cohort::load(&cohort_path)?
                .into_iter()
                .find(|p| p.id == patient)
                .ok_or_else(|| {
                    InputError::new(
                        &cohort_path,
                        "patient_id",
                        format!("no patient `{patient}` in the cohort"),
                    )
                })?;
            let t = crate::twin::from_run::trace(&run, &arm, &patient)?;
            let csv = crate::twin::from_run::record_csv(&t, who.therapy.basal_u_per_h);
            crate::atomic::write(&out, csv.as_bytes())
                .with_context(|| format!("writing {}", out.display()))?;
            println!(
                "wrote {} ({} periods of {patient} in {arm}; basal {} U/h; weight {} kg)",
                out.display(),
                t.minutes.len(),
                who.therapy.basal_u_per_h,
                who.physiology.weight_kg()
            );
            Ok(ExitCode::SUCCESS)
        }
        TwinCommand::Bands { run, baseline, out } => {
            if let Some(out) = &out {
                check_output_file("--out", out)?;
                crate::output_guard::refuse_overwriting_inputs(
                    "--out",
                    [run.join("patients.parquet").as_path()],
                    std::slice::from_ref(out),
                )?;
            }
            let metrics: Vec<String> = crate::metrics::COLUMNS
                .iter()
                .map(|c| c.to_string())
                .collect();
            let r = crate::compare::Run::read(&run, &metrics)?;
            if let Some(b) = &baseline {
                if !r.arms.contains(b) {
                    return Err(InputError::arg(
                        "--baseline",
                        format!(
                            "`{b}` is not an arm of {} (arms: {})",
                            run.display(),
                            r.arms.join(", ")
                        ),
                    )
                    .into());
                }
            }
            let names: Vec<&str> = crate::metrics::COLUMNS.to_vec();
            let t = crate::twin::bands::table(&r, &names, baseline.as_deref());
            print!("{}", crate::twin::bands::markdown(&t));
            if let Some(out) = &out {
                crate::atomic::write(out, &crate::table::csv_out::to_bytes(&t))
                    .with_context(|| format!("writing {}", out.display()))?;
                println!("wrote {}", out.display());
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// `trial twin fit`.
fn fit_command(args: FitArgs) -> Result<ExitCode, Failure> {
    for line in fit_into(&args)? {
        println!("{line}");
    }
    Ok(ExitCode::SUCCESS)
}

/// Fits the twin `args` asks for and writes its files (the command line and Python's
/// `trial.twin.fit`); returns what the command prints.
pub fn fit_into(args: &FitArgs) -> Result<Vec<String>, Failure> {
    let FitArgs {
        record: path,
        weight_kg,
        model,
        population: population_file,
        base,
        days,
        draws,
        walkers,
        burn_in,
        iterations,
        seed,
        threads,
        out,
    } = args;
    let (weight_kg, draws, walkers, burn_in, iterations, seed) =
        (*weight_kg, *draws, *walkers, *burn_in, *iterations, *seed);
    if model != "uva_padova" {
        return Err(InputError::arg(
            "--model",
            format!("`{model}`: only uva_padova twins are built (an OHSU twin is not yet)"),
        )
        .into());
    }
    if !(weight_kg.is_finite() && (10.0..=300.0).contains(&weight_kg)) {
        return Err(
            InputError::arg("--weight", format!("{weight_kg} kg: a weight is 10-300 kg")).into(),
        );
    }
    if walkers < 8 || walkers % 2 == 1 {
        return Err(InputError::arg("--walkers", "an even number, at least 8").into());
    }
    if iterations < 20 {
        return Err(InputError::arg("--iterations", "at least 20").into());
    }
    if draws == 0 || draws > walkers * iterations {
        return Err(InputError::arg(
            "--draws",
            format!(
                "at least 1 and at most walkers x iterations ({})",
                walkers * iterations
            ),
        )
        .into());
    }
    crate::run::out_lock::check_out_dir("--out", out)?;
    let written: Vec<PathBuf> = fit_output::FILES.iter().map(|f| out.join(f)).collect();
    crate::output_guard::refuse_overwriting_inputs(
        "--out",
        std::iter::once(path.as_path()).chain(population_file.as_deref()),
        &written,
    )?;
    let whole = record::read(path)?;
    let r = match *days {
        None => whole.clone(),
        Some(d) => whole.first_days(d).ok_or_else(|| {
            InputError::arg("--days", format!("{d}: more than 0 and within the record"))
        })?,
    };
    let cohort = match &population_file {
        Some(p) => crate::cohort::load(p)?,
        None => population::shipped()?,
    };
    let pop_path = population_file
        .clone()
        .unwrap_or_else(|| PathBuf::from(population::SHIPPED));
    let pop = population::params(&cohort, &pop_path)?;
    let (base_id, base_params) = population::base(&pop, base.as_deref(), weight_kg)?;
    // (A record without readings is refused by the fit before its prior is used.)
    let first_reading = r.cgm_mg_dl.iter().flatten().next().copied();
    let prior = population::Prior::of(&pop, &pop_path, first_reading.unwrap_or(f64::NAN))?;
    let options = FitOptions {
        weight_kg,
        draws,
        walkers,
        burn_in,
        iterations,
        seed,
    };
    let pool = super::thread_pool(*threads)?;
    // The files are written into a staging directory beside --out (made now, so an
    // --out that cannot be written is refused before the fit), then moved in together.
    let staging =
        fit_output::Staging::new(out).with_context(|| format!("preparing {}", out.display()))?;
    let started = std::time::Instant::now();
    let f = pool
        .install(|| fit::fit(&r, base_id, base_params, prior, &options))
        .map_err(|(field, why)| InputError::new(path, field, why))?;
    let total_s = started.elapsed().as_secs_f64();
    let written = fit_output::write(staging.dir(), &f, &r, &whole, &options)
        .and_then(|w| staging.commit(&w).map(|()| w))
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(vec![
        format!(
            "twin of {} (base {}): MAP {}; {} draws; {:.1} s",
            path.display(),
            f.base_id,
            fit_output::summary(&f),
            f.draws.len(),
            total_s
        ),
        format!("wrote {} in {}", written.join(", "), out.display()),
    ])
}

fn replay(
    path: &std::path::Path,
    cohort_path: &std::path::Path,
    from_min: u32,
    out: Option<&std::path::Path>,
    threads: Option<usize>,
) -> Result<ExitCode, Failure> {
    use crate::twin::replay as r;
    if let Some(out) = out {
        check_output_file("--out", out)?;
        crate::output_guard::refuse_overwriting_inputs(
            "--out",
            [path, cohort_path],
            &[out.to_path_buf()],
        )?;
    }
    let rec = record::read(path)?;
    let inputs = r::Inputs::of(&rec).ok_or_else(|| {
        InputError::new(
            path,
            "basal_u_per_h",
            "the record has no basal_u_per_h column: a replay needs the basal rate",
        )
    })?;
    let cohort = crate::cohort::load(cohort_path)?;
    let from_bin = (from_min / crate::units::CONTROL_PERIOD_MIN) as usize;
    let readings = r::readings(&rec, from_bin);
    if readings.is_empty() {
        return Err(InputError::arg(
            "--from-min",
            format!("the record has no reading from minute {from_min} on"),
        )
        .into());
    }
    let pool = super::thread_pool(threads)?;
    let replays = pool
        .install(|| r::replay_cohort(&cohort, &inputs))
        .map_err(|why| InputError::new(cohort_path, "(cohort)", why))?;
    let band = r::band(&replays);
    let median: Vec<f64> = band.iter().map(|b| b[1]).collect();
    let a = r::agreement(&readings, &median);
    println!(
        "{} replayed on {} patient(s) of {}: from minute {from_min}, {} readings; the median twin's \
         MARD {:.2} %, RMSE {:.2} mg/dL; {:.1} % of readings inside the twin's 5-95 % band",
        path.display(),
        cohort.len(),
        cohort_path.display(),
        readings.len(),
        a.mard_pct,
        a.rmse_mg_dl,
        r::coverage_pct(&readings, &band)
    );
    if let Some(out) = out {
        crate::atomic::write(out, r::band_csv(&rec, &band).as_bytes())
            .with_context(|| format!("writing {}", out.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(ExitCode::SUCCESS)
}
