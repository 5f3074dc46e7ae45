//! Part files: one (arm, patient) result on disk, exactly as the engine computed it. They are
//! the journal that makes a run resumable and the unit that shards hand to `trial merge`.
//!
//! Layout of `a<arm index>-<patient id>-<hash>.part`:
//!
//! ```text
//! trial-part 2\n
//! {"fingerprint": ..., "arm_index": ..., ..., "outcome_bits": [...], "trace_steps": n}\n
//! n x 8 little-endian f64 (the trace, series after series; absent when trace_steps is null)
//! n little-endian u64 (the hazard mask, when the header lists hazards)
//! sha256 <64 hex digits: the SHA-256 of every byte above>\n
//! ```
//!
//! Floats are stored as their IEEE-754 bits, so a merged or resumed table is byte-identical
//! to the table of an uninterrupted run. The checksum line makes an edited or damaged part an
//! error (recomputed on `--resume`, refused by `trial merge`) rather than a silent wrong
//! outcome. A part is written to a hidden temporary name and
//! renamed into place, so no part is ever half-written under its final name. The
//! fingerprint (SHA-256 of the program version, the trial seed and every input file's SHA-256)
//! ties a part to the exact inputs that produced it.

use crate::closed_loop::Trace;
use crate::error::{InputError, parse_json};
use crate::metrics::{COLUMNS, Outcome};
use crate::patient_result::{PatientResult, SpilledTrace, Status};
use crate::scenario::{Scenario, sha256_hex};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

const MAGIC: &[u8] = b"trial-part 2\n";
/// `sha256 ` + 64 hex digits + newline.
const TRAILER_LEN: usize = 7 + 64 + 1;
pub(crate) const EXTENSION: &str = "part";

/// What ties a part to the inputs that produced it.
pub fn fingerprint(scenario: &Scenario) -> String {
    let mut text = format!(
        "trial {}\nseed {}\n",
        env!("CARGO_PKG_VERSION"),
        scenario.seed
    );
    for input in &scenario.inputs {
        text.push_str(&format!("{} {}\n", input.role, input.sha256));
    }
    sha256_hex(text.as_bytes())
}

#[derive(Serialize, Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct Header {
    fingerprint: String,
    scenario: String,
    arm_index: usize,
    arm: String,
    patient_id: String,
    /// "ok" or "failed".
    status: String,
    error: String,
    days: u32,
    /// One entry per outcome column (IEEE-754 bits; null = missing); null for a failed row.
    outcome_bits: Option<Vec<Option<u64>>>,
    /// Steps in the trace that follows the header, or null when none was kept.
    trace_steps: Option<usize>,
    /// The arm's hazards by name; when there are any, the trace's series end with the
    /// per-step mask of those in effect (u64).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    hazards: Vec<String>,
    /// The build that wrote the part ([`crate::build::SOURCE_SHA256`]; empty in parts of
    /// builds before it was recorded).
    #[serde(default)]
    build: String,
    /// The lowest and highest plasma glucose, as IEEE-754 bits (absent for a failed result
    /// and in parts of builds before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    plasma_range_bits: Option<[u64; 2]>,
}

/// The file name of a result's part: arm index, a readable form of the id, and a hash of the
/// id so that ids differing only in unusual characters never collide.
pub fn file_name(arm_index: usize, patient_id: &str) -> String {
    let readable: String = patient_id
        .chars()
        .take(40)
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let hash = &sha256_hex(patient_id.as_bytes())[..8];
    format!("a{arm_index:03}-{readable}-{hash}.{EXTENSION}")
}

/// The bytes of one result's part file.
pub(crate) fn encode(result: &PatientResult, fingerprint: &str, scenario: &str) -> Vec<u8> {
    let (status, error) = match &result.status {
        Status::Ok => ("ok", String::new()),
        Status::Failed(m) => ("failed", m.clone()),
    };
    let header = Header {
        fingerprint: fingerprint.to_string(),
        scenario: scenario.to_string(),
        arm_index: result.arm_index,
        arm: result.arm.clone(),
        patient_id: result.patient_id.clone(),
        status: status.to_string(),
        error,
        days: result.days,
        outcome_bits: result
            .outcome
            .as_ref()
            .map(|o| o.values.iter().map(|v| v.map(f64::to_bits)).collect()),
        trace_steps: result.trace.as_ref().map(|t| t.cgm_mg_dl.len()),
        hazards: result
            .trace
            .as_ref()
            .map_or_else(Vec::new, |t| t.hazards.clone()),
        build: crate::build::SOURCE_SHA256.to_string(),
        plasma_range_bits: result
            .plasma_range_mg_dl
            .map(|(lo, hi)| [lo.to_bits(), hi.to_bits()]),
    };
    let mut bytes = MAGIC.to_vec();
    serde_json::to_writer(&mut bytes, &header).expect("a header always serialises");
    bytes.push(b'\n');
    if let Some(t) = &result.trace {
        for series in t.series() {
            for v in series {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        if !t.hazards.is_empty() {
            for m in &t.hazard_mask {
                bytes.extend_from_slice(&m.to_le_bytes());
            }
        }
    }
    let sum = sha256_hex(&bytes);
    bytes.extend_from_slice(format!("sha256 {sum}\n").as_bytes());
    bytes
}

/// A part read back: the result and the fingerprint and scenario it was written for.
#[derive(Debug)]
pub struct Part {
    pub path: PathBuf,
    pub fingerprint: String,
    /// The build that wrote it (empty: a build before builds were recorded).
    pub build: String,
    pub scenario: String,
    pub result: PatientResult,
}

/// Parses a part file; every defect is an [`InputError`] naming the file and the field.
pub fn decode(path: &Path, bytes: &[u8]) -> Result<Part, InputError> {
    let err = |field: &str, msg: String| InputError::new(path, field, msg);
    if !bytes.starts_with(MAGIC) {
        return Err(err(
            "(format)",
            "not a trial part file of this version (it must start with `trial-part 2`)".into(),
        )
        .at_line(1));
    }
    let body_len = bytes
        .len()
        .checked_sub(TRAILER_LEN)
        .filter(|&n| n >= MAGIC.len());
    let Some(body_len) = body_len else {
        return Err(err("(checksum)", "no checksum line (truncated?)".into()));
    };
    let (body, trailer) = bytes.split_at(body_len);
    let written = trailer
        .strip_prefix(b"sha256 ")
        .and_then(|t| t.strip_suffix(b"\n"))
        .and_then(|t| std::str::from_utf8(t).ok());
    match written {
        None => return Err(err("(checksum)", "no checksum line (truncated?)".into())),
        Some(sum) if sum != sha256_hex(body) => {
            return Err(err(
                "(checksum)",
                "does not match the part's content: the file was edited or damaged".into(),
            ));
        }
        Some(_) => {}
    }
    let rest = &body[MAGIC.len()..];
    let end = rest
        .iter()
        .position(|&b| b == b'\n')
        .ok_or_else(|| err("(header)", "the header line is not terminated".into()).at_line(2))?;
    let mut header: Header = parse_json(&rest[..end], "(header)")
        .map_err(|e| err(&e.field, format!("bad header: {}", e.message)).at(2, e.column))?;
    let trace_bytes = &rest[end + 1..];

    let status = match header.status.as_str() {
        "ok" => Status::Ok,
        "failed" => Status::Failed(header.error.clone()),
        other => {
            return Err(err(
                "status",
                format!("must be \"ok\" or \"failed\", got {other:?}"),
            )
            .at_line(2));
        }
    };
    let outcome = match header.outcome_bits.take() {
        None => None,
        Some(bits) => {
            if bits.len() != COLUMNS.len() {
                return Err(err(
                    "outcome_bits",
                    format!(
                        "has {} values; this version of trial has {} outcome columns",
                        bits.len(),
                        COLUMNS.len()
                    ),
                )
                .at_line(2));
            }
            let mut values = [None; COLUMNS.len()];
            for (v, b) in values.iter_mut().zip(bits) {
                *v = b.map(f64::from_bits);
            }
            Some(Outcome { values })
        }
    };
    if status == Status::Ok && outcome.is_none() {
        return Err(err("outcome_bits", "an ok result must have outcomes".into()).at_line(2));
    }
    let trace = decode_trace(path, &header, trace_bytes)?;
    Ok(Part {
        path: path.to_path_buf(),
        fingerprint: header.fingerprint,
        build: header.build,
        scenario: header.scenario,
        result: PatientResult {
            arm_index: header.arm_index,
            arm: header.arm,
            patient_id: header.patient_id,
            status,
            days: header.days,
            outcome,
            trace: trace.map(Box::new),
            spilled_trace: None,
            plasma_range_mg_dl: header
                .plasma_range_bits
                .map(|[lo, hi]| (f64::from_bits(lo), f64::from_bits(hi))),
        },
    })
}

/// The trace that follows a part's header (none when `trace_steps` is null), checked against
/// the header's step count and hazard list.
fn decode_trace(
    path: &Path,
    header: &Header,
    trace_bytes: &[u8],
) -> Result<Option<Trace>, InputError> {
    let err = |field: &str, msg: String| InputError::new(path, field, msg);
    Ok(match header.trace_steps {
        None if trace_bytes.is_empty() => None,
        None => {
            return Err(err(
                "trace_steps",
                format!("is null but {} bytes follow the header", trace_bytes.len()),
            )
            .at_line(2));
        }
        Some(0) => {
            return Err(err(
                "trace_steps",
                "0 steps: a kept trace has one step per control period".into(),
            ));
        }
        Some(n) => {
            let series_count = Trace::SERIES + usize::from(!header.hazards.is_empty());
            let want = n.checked_mul(series_count * 8);
            if want != Some(trace_bytes.len()) {
                return Err(err(
                    "trace_steps",
                    format!(
                        "{n} steps need {} trace bytes, the file has {} (truncated?)",
                        n.saturating_mul(series_count * 8),
                        trace_bytes.len()
                    ),
                ));
            }
            let (floats, masks) = trace_bytes.split_at(n * Trace::SERIES * 8);
            let trace_bytes = floats;
            let mut series = trace_bytes
                .chunks_exact(n * 8)
                .map(|c| {
                    c.chunks_exact(8)
                        .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
                        .collect::<Vec<f64>>()
                })
                .collect::<Vec<_>>()
                .into_iter();
            let mut next = || series.next().unwrap_or_default();
            Some(Trace {
                cgm_mg_dl: next(),
                plasma_glucose_mg_dl: next(),
                insulin_u: next(),
                pramlintide_mcg: next(),
                carbs_g: next(),
                rescue_g: next(),
                mdd_bolus_u: next(),
                exercise_pct_vo2max: next(),
                hazards: header.hazards.clone(),
                hazard_mask: masks
                    .chunks_exact(8)
                    .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
                    .collect(),
            })
        }
    })
}

/// A spilled trace, read back from its part file (checked as any part is).
pub(crate) fn read_trace(spilled: &SpilledTrace) -> Result<Trace, InputError> {
    read(&spilled.part)?
        .result
        .trace
        .map(|t| *t)
        .ok_or_else(|| InputError::new(&spilled.part, "trace_steps", "the part has no trace"))
}

/// Reads and parses one part file.
pub fn read(path: &Path) -> Result<Part, InputError> {
    let bytes = crate::input_file::read(path, "(file)", crate::input_file::Accept::RegularFile)?;
    decode(path, &bytes)
}

/// Why a part on disk cannot be used.
#[derive(Debug)]
pub(crate) enum PartError {
    /// Unreadable, truncated or edited (its checksum fails): a resume recomputes it.
    Damaged(InputError),
    /// Intact but not this command's: another fingerprint, or an arm and patient other than
    /// its file name says. Never recomputed over: the command refuses.
    Foreign(InputError),
}

impl From<PartError> for InputError {
    fn from(e: PartError) -> Self {
        match e {
            PartError::Damaged(e) | PartError::Foreign(e) => e,
        }
    }
}

/// Reads a part and checks that it is the one its reader wants: its fingerprint is
/// `fingerprint`, and its arm index and patient are those of its file name. `foreign` is
/// the message for a part of another fingerprint (what it is, and what to do).
pub(crate) fn read_checked(
    path: &Path,
    fingerprint: &str,
    foreign: &str,
    builds: crate::build::Builds,
) -> Result<Part, PartError> {
    let part = read(path).map_err(PartError::Damaged)?;
    let refuse =
        |field: &str, why: String| Err(PartError::Foreign(InputError::new(path, field, why)));
    if part.fingerprint != fingerprint {
        return refuse("fingerprint", foreign.to_string());
    }
    if builds == crate::build::Builds::ThisOnly && part.build != crate::build::SOURCE_SHA256 {
        let theirs = match part.build.get(..16) {
            Some(b) => format!("source {b}"),
            None => "a build that recorded none".into(),
        };
        return refuse(
            "build",
            format!(
                "was written by another build of trial ({theirs}) than this one ({}): finish \
                 the work with that build, or pass --allow-other-build to keep its results",
                crate::build::describe()
            ),
        );
    }
    let r = &part.result;
    let named = path.file_name().map(|n| n.to_string_lossy().into_owned());
    if named.as_deref() != Some(file_name(r.arm_index, &r.patient_id).as_str()) {
        return refuse(
            "patient_id",
            format!(
                "holds arm {} and patient `{}`, which is not what its file name says",
                r.arm_index, r.patient_id
            ),
        );
    }
    Ok(part)
}

/// Writes a part under its final name by way of a hidden temporary file and a rename, and
/// returns that name. No fsync: a rename after a complete write survives the process being
/// killed (the case this journal is for); after a power loss a damaged part is detected on
/// reading and recomputed.
pub fn write(
    dir: &Path,
    result: &PatientResult,
    fingerprint: &str,
    scenario: &str,
) -> std::io::Result<PathBuf> {
    let name = file_name(result.arm_index, &result.patient_id);
    // Unique per write, not only per process: two threads never share a temporary.
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.tmp-{}-{n}", std::process::id()));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(&encode(result, fingerprint, scenario))?;
        let path = dir.join(&name);
        std::fs::rename(&tmp, &path)?;
        Ok(path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// The part files in a directory (hidden temporaries excluded), sorted by name.
pub fn list(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut paths = Vec::new();
    if !dir.is_dir() {
        return Ok(paths);
    }
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        if let Some(name) = name
            && !name.starts_with('.')
            && path.extension().is_some_and(|e| e == EXTENSION)
        {
            paths.push(path);
        }
    }
    paths.sort();
    Ok(paths)
}

/// Removes the temporaries a killed writer left behind.
pub(crate) fn remove_temporaries(dir: &Path) -> std::io::Result<()> {
    if !dir.is_dir() {
        return Ok(());
    }
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.file_name().is_some_and(|n| {
            n.to_string_lossy().starts_with('.') && n.to_string_lossy().contains(".tmp-")
        }) {
            std::fs::remove_file(&path)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(with_trace: bool) -> PatientResult {
        let mut values = [None; COLUMNS.len()];
        values[0] = Some(64.0 + 1.0 / 3.0);
        values[1] = Some(f64::NAN);
        values[3] = Some(-0.0);
        PatientResult {
            arm_index: 2,
            arm: "fixed ratio 6:1".into(),
            patient_id: "vp/010 é".into(),
            status: Status::Ok,
            days: 1,
            outcome: Some(Outcome { values }),
            plasma_range_mg_dl: Some((99.0, 1e-300)),
            spilled_trace: None,
            trace: with_trace.then(|| {
                Box::new(Trace {
                    cgm_mg_dl: vec![100.0, 101.5],
                    plasma_glucose_mg_dl: vec![99.0, 1e-300],
                    insulin_u: vec![0.1, 0.2],
                    pramlintide_mcg: vec![0.0, 0.6],
                    carbs_g: vec![0.0, 45.0],
                    rescue_g: vec![0.0, 0.0],
                    mdd_bolus_u: vec![0.0, 3.1],
                    exercise_pct_vo2max: vec![0.0, 60.0],
                    hazards: Vec::new(),
                    hazard_mask: Vec::new(),
                })
            }),
        }
    }

    #[test]
    fn a_part_round_trips_bit_for_bit() {
        for with_trace in [false, true] {
            let r = result(with_trace);
            let bytes = encode(&r, "abc", "s");
            let back = decode(Path::new("x.part"), &bytes).unwrap();
            assert_eq!(back.fingerprint, "abc");
            let (a, b) = (r.outcome.unwrap(), back.result.outcome.unwrap());
            for (x, y) in a.values.iter().zip(&b.values) {
                assert_eq!(x.map(f64::to_bits), y.map(f64::to_bits));
            }
            assert_eq!(back.result.trace, r.trace);
            assert_eq!(back.result.patient_id, r.patient_id);
            assert_eq!(
                back.result
                    .plasma_range_mg_dl
                    .map(|(a, b)| (a.to_bits(), b.to_bits())),
                r.plasma_range_mg_dl
                    .map(|(a, b)| (a.to_bits(), b.to_bits()))
            );
        }
        // With hazards, their names and mask too; without, no trace of the feature.
        let mut r = result(true);
        assert!(!String::from_utf8_lossy(&encode(&r, "abc", "s")).contains("hazards"));
        let t = r.trace.as_mut().unwrap();
        t.hazards = vec!["occlusion".into(), "stuck".into()];
        t.hazard_mask = vec![0, 3];
        let back = decode(Path::new("x.part"), &encode(&r, "abc", "s")).unwrap();
        assert_eq!(back.result.trace, r.trace);
    }

    #[test]
    fn an_edited_outcome_is_caught_by_the_checksum() {
        // Regression: editing one outcome's bits gave a TIR of 104.9% through --resume.
        let mut bytes = encode(&result(false), "abc", "s");
        let at = bytes.iter().position(|&b| b == b'[').unwrap() + 1;
        bytes[at] = if bytes[at] == b'9' { b'8' } else { b'9' };
        let e = decode(Path::new("x.part"), &bytes).unwrap_err();
        assert_eq!(e.field, "(checksum)");
    }

    #[test]
    fn every_truncation_is_an_error_not_a_panic() {
        let bytes = encode(&result(true), "abc", "s");
        for cut in 0..bytes.len() {
            assert!(
                decode(Path::new("x.part"), &bytes[..cut]).is_err(),
                "cut {cut}"
            );
        }
    }

    #[test]
    fn file_names_are_safe_and_distinct() {
        let a = file_name(1, "a/b");
        let b = file_name(1, "a_b");
        assert_ne!(a, b);
        assert!(a.starts_with("a001-a_b-") && a.ends_with(".part"), "{a}");
    }
}
