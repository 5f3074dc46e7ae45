//! No command writes over one of its own inputs (docs/outputs.md, "Inputs are never
//! outputs"). Before anything is written, every path a command is about to write is compared
//! with every file it reads, both resolved (links, `..`, the current directory): a cohort
//! saved as `runs/x/patients.csv` and then run with `--out runs/x` would otherwise be
//! replaced by the run's table. An output that does not exist yet is resolved through its
//! directory.

use crate::error::InputError;
use std::path::{Path, PathBuf};

/// The files `trial run` (and `trial merge`) write in a run directory.
pub(crate) const RUN_OUTPUTS: &[&str] = &[
    "patients.csv",
    "patients.parquet",
    "summary.csv",
    "summary.parquet",
    "summary.md",
    "traces.parquet",
    "run.json",
    "shard.json",
    "parts/journal.json",
];

/// The files `trial calibrate` writes in its output directory.
pub(crate) const CALIBRATION_OUTPUTS: &[&str] = &[
    "evaluations.csv",
    "evaluations.parquet",
    "predictions.csv",
    "predictions.parquet",
    "gains.csv",
    "gains.parquet",
    "sensitivity.csv",
    "sensitivity.parquet",
    "ensemble.csv",
    "best.toml",
    "calibration.md",
    "run.json",
    "parts/journal.json",
];

/// `dir` joined with each of `names`.
pub(crate) fn files_in(dir: &Path, names: &[&str]) -> Vec<PathBuf> {
    names.iter().map(|n| dir.join(n)).collect()
}

/// Where `path` leads: itself resolved when it exists, else its resolved directory joined
/// with its name (None when neither can be resolved: then it cannot be an existing input).
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = path.canonicalize() {
        return Some(p);
    }
    let name = path.file_name()?;
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Some(resolved(parent)?.join(name))
}

/// Do two output paths lead to one file (after resolving links and `..`)?
pub(crate) fn same_destination(a: &Path, b: &Path) -> bool {
    matches!((resolved(a), resolved(b)), (Some(x), Some(y)) if x == y)
}

/// Refuses (on `flag`, the option that named the outputs) when one of `outputs` is one of
/// `inputs`.
pub(crate) fn refuse_overwriting_inputs<'a>(
    flag: &str,
    inputs: impl IntoIterator<Item = &'a Path>,
    outputs: &[PathBuf],
) -> Result<(), InputError> {
    let outs: Vec<(PathBuf, &PathBuf)> = outputs
        .iter()
        .filter_map(|o| Some((resolved(o)?, o)))
        .collect();
    for input in inputs {
        let Ok(real) = input.canonicalize() else {
            continue;
        };
        if let Some((_, out)) = outs.iter().find(|(r, _)| *r == real) {
            return Err(InputError::arg(
                flag,
                format!(
                    "it would write {} over {}, one of this command's inputs: choose another \
                     output, or move the input",
                    out.display(),
                    input.display()
                ),
            ));
        }
    }
    Ok(())
}

/// As [`refuse_overwriting_inputs`], for commands that read run or calibration directories
/// (or a file given in their place, as `trial plot` takes a CGM record): the inputs are each
/// of `read` and the files trial writes in it.
pub(crate) fn refuse_overwriting_dir_files(
    flag: &str,
    read: &[&Path],
    outputs: &[PathBuf],
) -> Result<(), InputError> {
    let inputs: Vec<PathBuf> = read
        .iter()
        .flat_map(|d| {
            std::iter::once(d.to_path_buf())
                .chain(files_in(d, RUN_OUTPUTS))
                .chain(files_in(d, CALIBRATION_OUTPUTS))
        })
        .collect();
    refuse_overwriting_inputs(flag, inputs.iter().map(PathBuf::as_path), outputs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_that_is_an_input_is_refused_by_any_spelling_of_its_path() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        std::fs::create_dir(&out).unwrap();
        let cohort = out.join("patients.csv");
        std::fs::write(&cohort, "x").unwrap();
        let link = tmp.path().join("link.csv");
        std::os::unix::fs::symlink(&cohort, &link).unwrap();
        let outputs = files_in(&tmp.path().join("out/../out"), RUN_OUTPUTS);
        for input in [&cohort, &link] {
            let e = refuse_overwriting_inputs("--out", [input.as_path()], &outputs).unwrap_err();
            assert!(
                e.to_string().contains("one of this command's inputs"),
                "{e}"
            );
        }
        let elsewhere = tmp.path().join("cohort.csv");
        std::fs::write(&elsewhere, "x").unwrap();
        assert!(refuse_overwriting_inputs("--out", [elsewhere.as_path()], &outputs).is_ok());
        // An output not made yet, in a directory not made yet, is no input.
        let later = files_in(&tmp.path().join("a/b"), RUN_OUTPUTS);
        assert!(refuse_overwriting_inputs("--out", [cohort.as_path()], &later).is_ok());
    }
}
