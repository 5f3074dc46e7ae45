//! The binary files of the bad-input corpus (SAS transport and MAT-files) are made here, from
//! our own writers, so that each defect is documented by the code that makes it. The test
//! fails if a committed file differs from what this code makes; `UPDATE_CORPUS=1 cargo test
//! --release --test suite corpus_files::` rewrites them.

use crate::common;

use common::{ml_dataset, root, xpt_text as t, xpt_var as var};
use trial::cohort::mat;
use trial::meals::xpt::{self, Dataset, Value, VarType};

/// A valid FAMLPI-like dataset with one carbohydrate row per subject.
fn famlpi() -> Dataset {
    Dataset {
        name: "FAMLPI".into(),
        variables: vec![
            var("USUBJID", VarType::Character, 8),
            var("FATESTCD", VarType::Character, 8),
            var("FACAT", VarType::Character, 8),
            var("FASTRESN", VarType::Numeric, 8),
            var("FASTRESU", VarType::Character, 4),
            var("FADTC", VarType::Character, 19),
        ],
        rows: (1..=6)
            .map(|i| {
                vec![
                    t(&format!("S{i}")),
                    t("DCARBT"),
                    t("CONSUMED"),
                    Value::Number(Some(40.0 + f64::from(i))),
                    t("g"),
                    t("2021-04-01T08:00"),
                ]
            })
            .collect(),
    }
}

fn with_cell(mut ds: Dataset, row: usize, var: &str, v: Value) -> Dataset {
    let i = ds.variable(var).unwrap();
    ds.rows[row][i] = v;
    ds
}

fn without(mut ds: Dataset, var: &str) -> Dataset {
    let i = ds.variable(var).unwrap();
    ds.variables.remove(i);
    ds.rows.iter_mut().for_each(|r| {
        r.remove(i);
    });
    ds
}

fn binary_corpus() -> Vec<(&'static str, Vec<u8>)> {
    let good = xpt::write(&famlpi());
    let mut v8 = good.clone();
    v8[20..28].copy_from_slice(b"LIBV8   ");
    let mut bad_type = good.clone();
    // The first NAMESTR (record 9) starts with its type: 3 is neither numeric nor text.
    bad_type[8 * 80..8 * 80 + 2].copy_from_slice(&3i16.to_be_bytes());
    let mut two = good.clone();
    two.extend_from_slice(&good[3 * 80..]);
    let mut resn_text = famlpi();
    let i = resn_text.variable("FASTRESN").unwrap();
    resn_text.variables[i].kind = VarType::Character;
    for r in &mut resn_text.rows {
        r[i] = t("45");
    }
    let ml = ml_dataset(&[("S1", "BRUNCH", "2021-04-01T08:00")]);
    let ym: Vec<f64> = (0..15).map(|k| 0.01 * f64::from(k + 1)).collect();
    vec![
        ("xpt_version8.xpt", v8),
        (
            "xpt_not_transport.xpt",
            b"USUBJID,FADTC\nS1,2021-04-01\n".to_vec(),
        ),
        ("xpt_truncated_namestr.xpt", good[..8 * 80 + 200].to_vec()),
        ("xpt_bad_variable_type.xpt", bad_type),
        ("xpt_two_datasets.xpt", two),
        ("xpt_no_fadtc.xpt", xpt::write(&without(famlpi(), "FADTC"))),
        ("xpt_resn_is_text.xpt", xpt::write(&resn_text)),
        (
            "xpt_bad_date.xpt",
            xpt::write(&with_cell(famlpi(), 2, "FADTC", t("04/01/2021 08:00"))),
        ),
        (
            "xpt_missing_carbs.xpt",
            xpt::write(&with_cell(famlpi(), 1, "FASTRESN", Value::Number(None))),
        ),
        (
            "xpt_wrong_unit.xpt",
            xpt::write(&with_cell(famlpi(), 0, "FASTRESU", t("kcal"))),
        ),
        ("xptml_bad_category.xpt", xpt::write(&ml)),
        (
            "mat_truncated.mat",
            mat::write(&[("YmSbjt", 15, 1, &ym), ("Weights", 1, 1, &[70.0])], false)[..150]
                .to_vec(),
        ),
        ("mat_not_a_mat_file.mat", b"hello, not a MAT-file".to_vec()),
        (
            "mat_no_weights.mat",
            mat::write(&[("YmSbjt", 15, 1, &ym)], true),
        ),
        (
            "mat_wrong_rows.mat",
            mat::write(
                &[("YmSbjt", 14, 1, &ym[..14]), ("Weights", 1, 1, &[70.0])],
                false,
            ),
        ),
        ("mat_bad_zlib.mat", {
            let mut b = mat::write(&[("YmSbjt", 15, 1, &ym)], true);
            let n = b.len();
            b[n - 20..n - 4].fill(0xAA);
            b
        }),
    ]
}

/// Valid transport files that the bad ones are paired with (an ML for a bad FA, and so on).
fn good_files() -> Vec<(&'static str, Vec<u8>)> {
    let rows: Vec<(String, &str, &str)> = (1..=6)
        .map(|i| (format!("S{i}"), "MEAL", "2021-04-01T08:00"))
        .collect();
    let rows: Vec<(&str, &str, &str)> = rows.iter().map(|(s, c, d)| (s.as_str(), *c, *d)).collect();
    let ml = ml_dataset(&rows);
    vec![
        ("FAMLPI.xpt", xpt::write(&famlpi())),
        ("ML.xpt", xpt::write(&ml)),
    ]
}

#[test]
fn binary_corpus_files_are_what_this_code_makes() {
    let update = std::env::var_os("UPDATE_CORPUS").is_some();
    let bad = binary_corpus().into_iter().map(|(n, b)| ("bad", n, b));
    let good = good_files().into_iter().map(|(n, b)| ("good", n, b));
    for (dir, name, bytes) in bad.chain(good) {
        let path = root().join("tests/corpus").join(dir).join(name);
        if update {
            std::fs::write(&path, &bytes).unwrap();
        }
        let committed = std::fs::read(&path).unwrap_or_default();
        assert!(
            committed == bytes,
            "{name} differs from what tests/corpus_files.rs makes (UPDATE_CORPUS=1 rewrites it)"
        );
    }
}

#[test]
fn the_valid_fixture_imports() {
    // The defects above are the only thing wrong with each file: the base file is good.
    let good = root().join("tests/corpus/good");
    let ids: Vec<String> = (1..=6).map(|i| format!("vp{i:03}")).collect();
    let imported = trial::meals::t1dexi::import(
        &good.join("FAMLPI.xpt"),
        Some(&good.join("ML.xpt")),
        &ids,
        None,
    )
    .unwrap();
    assert_eq!(imported.counts.events, 6);
    assert_eq!(imported.counts.without_ml, 0);
}
