//! Mutation fuzzing of every reader the command line has, as property tests: take a valid
//! file (a committed scenario, cohort, weights file, a transport file, a part, ...), apply a
//! few random edits (byte flips, insertions of bytes or of tokens that parsers trip on,
//! deletions, truncation), and read it. The property: the reader returns a value or an
//! [`InputError`] that names a file; it never panics or hangs.
//!
//! `FUZZ_CASES` sets the cases per reader (default 300, what CI runs); the closing note of
//! issue 6 gives the figures of a longer run.

use crate::common;

use common::root;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::path::{Path, PathBuf};
use trial::error::InputError;

const TOKENS: &[&[u8]] = &[
    b"\"",
    b"'",
    b"=",
    b"[",
    b"]",
    b"[[",
    b"{",
    b"}",
    b",",
    b"\n",
    b"\r\n",
    b"-1",
    b"0",
    b"1e400",
    b"NaN",
    b"inf",
    b"\xff\xfe",
    b"\0",
    b"#",
    b"..",
    b"9999999999999999999999",
    b"true",
    b"null",
    b"-",
];

#[derive(Clone, Debug)]
enum Edit {
    Set(usize, u8),
    Insert(usize, u8),
    Token(usize, usize),
    Delete(usize, usize),
    Truncate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Edit::Set(p, b)),
        (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Edit::Insert(p, b)),
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(p, t)| Edit::Token(p, t)),
        (any::<usize>(), 1usize..16).prop_map(|(p, n)| Edit::Delete(p, n)),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

fn apply(seed: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for e in edits {
        let at = |p: usize, len: usize| if len == 0 { 0 } else { p % (len + 1) };
        match *e {
            Edit::Set(p, v) if !b.is_empty() => {
                let i = p % b.len();
                b[i] = v;
            }
            Edit::Set(..) => {}
            Edit::Insert(p, v) => b.insert(at(p, b.len()), v),
            Edit::Token(p, t) => {
                let i = at(p, b.len());
                b.splice(i..i, TOKENS[t].iter().copied());
            }
            Edit::Delete(p, n) => {
                let i = at(p, b.len());
                let j = (i + n).min(b.len());
                b.drain(i..j);
            }
            Edit::Truncate(p) => b.truncate(at(p, b.len())),
        }
    }
    b
}

fn cases() -> u32 {
    std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300)
}

/// Fuzzes one reader: `read` gets the path of the mutated file (named `file_name`).
fn fuzz(
    name: &str,
    seeds: Vec<Vec<u8>>,
    file_name: &str,
    read: impl Fn(&Path) -> Result<(), InputError>,
) {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join(file_name);
    let mut runner = TestRunner::new(Config {
        cases: cases(),
        failure_persistence: None,
        ..Config::default()
    });
    let (ok, rejected) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    let strategy = (0..seeds.len(), proptest::collection::vec(edit(), 1..6));
    let result = runner.run(&strategy, |(s, edits)| {
        std::fs::write(&path, apply(&seeds[s], &edits)).unwrap();
        match read(&path) {
            Ok(()) => ok.set(ok.get() + 1),
            Err(e) => {
                prop_assert!(e.file.is_some(), "an error that names no file: {e}");
                rejected.set(rejected.get() + 1);
            }
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{name}: {e}");
    }
    let (ok, rejected) = (ok.get(), rejected.get());
    eprintln!(
        "fuzz {name}: {} cases, {ok} read, {rejected} rejected, 0 panics",
        ok + rejected
    );
}

fn read(p: &str) -> Vec<u8> {
    std::fs::read(root().join(p)).unwrap()
}

/// A committed scenario with its relative paths made absolute, so it can be read from a
/// temporary directory.
fn scenario_seed(p: &str) -> Vec<u8> {
    String::from_utf8(read(p))
        .unwrap()
        .replace("\"../", &format!("\"{}/", root().display()))
        .into_bytes()
}

#[test]
fn fuzz_scenario_reader() {
    let seeds = [
        "scenarios/smoke.toml",
        "scenarios/smoke_sweep.toml",
        "scenarios/mdd_arms.toml",
        "scenarios/mpc_arms.toml",
    ]
    .iter()
    .map(|p| scenario_seed(p))
    .collect();
    fuzz("scenario", seeds, "s.toml", |p| {
        trial::scenario::load(p).map(|_| ())
    });
}

#[test]
fn fuzz_cohort_and_meal_csv_readers() {
    let cohorts = vec![read("cohorts/smoke.csv"), read("cohorts/uva_padova_30.csv")];
    fuzz("cohort", cohorts, "c.csv", |p| {
        trial::cohort::load(p).map(|_| ())
    });
    let meals = b"patient_id,minutes,carbs_g,kind\nvp001,480,45,meal\nvp001,750,20.5,snack\nvp002,1200,80,\n";
    fuzz("meals", vec![meals.to_vec()], "m.csv", |p| {
        trial::meals::import::read_csv(p).map(|_| ())
    });
    let cgm = vec![
        read("tests/corpus/good/clarity_export.csv"),
        read("tests/corpus/good/clarity_as_plain.csv"),
    ];
    fuzz("cgm", cgm, "g.csv", |p| {
        trial::metrics::cgm_file::read(p).map(|_| ())
    });
    let records = vec![read("tests/twin/record_mmol_l.csv")];
    fuzz("record", records, "r.csv", |p| {
        trial::twin::record::read(p).map(|_| ())
    });
}

#[test]
fn fuzz_binary_readers() {
    let xpts = vec![
        read("tests/corpus/good/FAMLPI.xpt"),
        read("tests/corpus/good/ML.xpt"),
    ];
    fuzz("xpt", xpts, "f.xpt", |p| {
        trial::meals::xpt::read(p).map(|_| ())
    });
    let ids: Vec<String> = (1..=6).map(|i| format!("vp{i:03}")).collect();
    fuzz(
        "t1dexi",
        vec![read("tests/corpus/good/FAMLPI.xpt")],
        "FAMLPI.xpt",
        |p| trial::meals::t1dexi::import(p, None, &ids, None).map(|_| ()),
    );
    let map = b"usubjid,patient_id\nS1,vp001\nS2,vp002\nS3,vp003\nS4,vp004\nS5,vp005\nS6,vp006\n";
    fuzz("t1dexi map", vec![map.to_vec()], "map.csv", |p| {
        trial::meals::t1dexi::read_map(p, &ids).map(|_| ())
    });
    let ym: Vec<f64> = (0..30).map(|k| 0.01 * f64::from(k + 1)).collect();
    let mats = vec![
        trial::cohort::mat::write(
            &[("YmSbjt", 15, 2, &ym), ("Weights", 1, 2, &[70.0, 81.0])],
            true,
        ),
        trial::cohort::mat::write(
            &[("YmSbjt", 15, 2, &ym), ("Weights", 1, 2, &[70.0, 81.0])],
            false,
        ),
    ];
    fuzz("mat", mats, "p.mat", |p| {
        // The MAT-file structure reader (the cohort importer's checks come after it).
        let bytes = std::fs::read(p).unwrap();
        trial::cohort::mat::read(&bytes)
            .map(|_| ())
            .map_err(|e| InputError::new(p, e.variable, e.message))
    });
}

#[test]
fn fuzz_weights_parts_and_shard_manifests() {
    fuzz(
        "weights",
        vec![read("models/mdd_insulin_only.json")],
        "w.json",
        |p| trial::closed_loop::meal_detector::network::Network::load(p).map(|_| ()),
    );
    // Real parts and a real manifest, from a one-shard run of the smoke scenario.
    let tmp = tempfile::tempdir().unwrap();
    let shard = tmp.path().join("shard");
    let o = common::trial(&[
        "run",
        "scenarios/smoke_mpc.toml",
        "--out",
        shard.to_str().unwrap(),
        "--shard",
        "1/3",
        "--traces",
        "-q",
    ]);
    assert!(o.status.success());
    let parts: Vec<PathBuf> = std::fs::read_dir(shard.join("parts"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .take(3)
        .collect();
    let seeds = parts.iter().map(|p| std::fs::read(p).unwrap()).collect();
    fuzz("part", seeds, "a.part", |p| {
        trial::run::parts::read(p).map(|_| ())
    });
    let manifest = std::fs::read(shard.join("shard.json")).unwrap();
    fuzz("shard manifest", vec![manifest], "shard.json", |p| {
        trial::run::shard::read_manifest(p.parent().unwrap()).map(|_| ())
    });
}
