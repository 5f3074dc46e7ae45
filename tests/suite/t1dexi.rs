//! T1DEXI import end to end on fixtures this test writes itself in the SDTM layout (FAMLPI
//! and ML as SAS transport v5 files): the filters, the sums, the kinds, the subject mapping,
//! and a scenario run on the imported meals.

use crate::common;

use common::{
    ml_dataset as ml, root, run_scenario, scenario_with, stderr, t1dexi_import, xpt_text as t,
    xpt_var as var,
};
use std::path::{Path, PathBuf};
use trial::meals::xpt::{self, Dataset, Value, VarType};

/// FAMLPI: (subject, test code, category, grams, time).
fn famlpi(rows: &[(&str, &str, &str, Option<f64>, &str)]) -> Dataset {
    Dataset {
        name: "FAMLPI".into(),
        variables: vec![
            var("STUDYID", VarType::Character, 8),
            var("USUBJID", VarType::Character, 12),
            var("FATESTCD", VarType::Character, 8),
            var("FACAT", VarType::Character, 12),
            var("FASTRESN", VarType::Numeric, 8),
            var("FASTRESU", VarType::Character, 4),
            var("FADTC", VarType::Character, 19),
        ],
        rows: rows
            .iter()
            .map(|&(s, code, cat, g, dtc)| {
                vec![
                    t("T1DEXI"),
                    t(s),
                    t(code),
                    t(cat),
                    Value::Number(g),
                    t("g"),
                    t(dtc),
                ]
            })
            .collect(),
    }
}

fn write(dir: &Path, name: &str, ds: &Dataset) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, xpt::write(ds)).unwrap();
    p
}

#[test]
fn t1dexi_meals_are_filtered_summed_typed_and_assigned_by_sorted_id() {
    let tmp = tempfile::tempdir().unwrap();
    let mut fa_rows = vec![
        // Subject B: a breakfast of two food items, logged twice (CONSUMED and a planned
        // copy that the FACAT filter must drop), a snack and a rescue.
        ("B", "DCARBT", "CONSUMED", Some(30.0), "2021-05-03T07:30"),
        ("B", "DCARBT", "CONSUMED", Some(12.5), "2021-05-03T07:30:00"),
        ("B", "DCARBT", "PLANNED", Some(42.5), "2021-05-03T07:30"),
        ("B", "DPROT", "CONSUMED", Some(20.0), "2021-05-03T07:30"),
        ("B", "DCARBT", "CONSUMED", Some(15.0), "2021-05-04T15:10"),
        ("B", "DCARBT", "CONSUMED", Some(16.0), "2021-05-04T03:00"),
        ("B", "DCARBT", "CONSUMED", Some(50.0), "2021-05-04"),
        // Subject A (sorts first): one dinner, day 2 of their log.
        ("A", "DCARBT", "CONSUMED", Some(80.0), "2021-01-09T19:05"),
    ];
    // Subjects C..F: one lunch each, so that a 6-patient cohort has meals for everyone.
    let extra: Vec<String> = ["C", "D", "E", "F", "G"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for s in &extra {
        fa_rows.push((s, "DCARBT", "CONSUMED", Some(60.0), "2022-02-02T12:00"));
    }
    let fa = write(tmp.path(), "FAMLPI.xpt", &famlpi(&fa_rows));
    let ml = write(
        tmp.path(),
        "ML.xpt",
        &ml(&[
            ("B", "MEAL", "2021-05-03T07:30"),
            ("B", "SNACK", "2021-05-04T15:10"),
            ("B", "RESCUE CARBS", "2021-05-04T03:00"),
            ("A", "MEAL", "2021-01-09T19:05"),
        ]),
    );
    let cohort = root().join("cohorts/smoke.csv");
    let out = tmp.path().join("meals.csv");
    let o = t1dexi_import(&fa, Some(&ml), None, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(report.contains("1 without a time of day"), "{report}");
    assert!(report.contains("1 rescue"), "{report}");
    assert!(report.contains("1 subjects unused"), "{report}");
    let csv = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "patient_id,minutes,carbs_g,kind");
    // A -> vp001 (first sorted id), B -> vp002; minutes from midnight of the first day.
    assert_eq!(lines[1], format!("vp001,{},80,meal", 19 * 60 + 5));
    assert_eq!(lines[2], format!("vp002,{},42.5,meal", 7 * 60 + 30));
    assert_eq!(lines[3], format!("vp002,{},15,snack", 1440 + 15 * 60 + 10));
    assert_eq!(lines[4], "vp003,720,60,meal");
    assert_eq!(lines.len(), 1 + 1 + 2 + 4, "{csv}");

    // An explicit map gives subject B to vp006 and A to vp002.
    let map = tmp.path().join("map.csv");
    std::fs::write(
        &map,
        "usubjid,patient_id\nC,vp001\nA,vp002\nD,vp003\nE,vp004\nF,vp005\nB,vp006\n",
    )
    .unwrap();
    let mapped = tmp.path().join("mapped.csv");
    let o = t1dexi_import(&fa, Some(&ml), Some(&map), &mapped);
    assert!(o.status.success(), "{}", stderr(&o));
    let mapped = std::fs::read_to_string(&mapped).unwrap();
    assert!(
        mapped.contains(&format!("vp002,{},80,meal", 19 * 60 + 5)),
        "{mapped}"
    );
    assert!(
        mapped.contains(&format!("vp006,{},15,snack", 1440 + 15 * 60 + 10)),
        "{mapped}"
    );
    assert!(mapped.contains("vp001,720,60,meal"), "{mapped}");

    // The imported meals drive a run.
    let meals = format!(
        "[meals]\nsource = \"csv\"\npath = {:?}",
        out.to_str().unwrap()
    );
    let scenario = scenario_with(tmp.path(), &cohort, &meals);
    let o = run_scenario(&scenario, &tmp.path().join("run"), &[]);
    assert!(o.status.success(), "{}", stderr(&o));

    // Too few subjects for the cohort is an error naming the file and USUBJID.
    let few = write(tmp.path(), "FEW.xpt", &famlpi(&fa_rows[..2]));
    let o = t1dexi_import(&few, None, None, &tmp.path().join("x.csv"));
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("FEW.xpt") && stderr(&o).contains("field `USUBJID`"),
        "{}",
        stderr(&o)
    );
    assert!(!tmp.path().join("x.csv").exists());
}
