//! `trial twin import` on a committed record of our own making (tests/twin/): mmol/L, a
//! duplicate time, a gap, doses, a basal change and a daylight-saving change of UTC offset,
//! each read as docs/twin.md says. Bad records are in the corpus (tests/corpus/bad/record_*).

use crate::common::{root, stderr, trial};
use std::path::Path;
use std::process::Output;

/// `trial twin import RECORD --out OUT`.
fn import(record: &Path, out: &Path) -> Output {
    trial(&[
        "twin",
        "import",
        record.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn a_record_in_mmol_l_across_a_daylight_saving_change_goes_onto_the_grid() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grid.csv");
    let record = root().join("tests/twin/record_mmol_l.csv");
    let o = import(&record, &out);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let said = String::from_utf8(o.stdout).unwrap();
    for want in [
        // 22:00 +01:00 to 03:00 +02:00 is 4 hours: 49 samples, on the first offset's clock.
        "2024-03-30 22:00:00 to 2024-03-31 02:00:00",
        "6 rows on 49 5-min samples",
        "5 readings in mmol/L (x 18 to mg/dL), 44 samples without one",
        "longest gap 205 min from 2024-03-30 22:35:00",
        "carbohydrate 40 g in 1 samples, boluses 4 U in 1, basal 0.8-1 U/h (1 changes)",
        "2 rows share their time with another row",
        "UTC offsets +01:00 then +02:00",
    ] {
        assert!(said.contains(want), "missing `{want}` in:\n{said}");
    }
    let grid = std::fs::read_to_string(&out).unwrap();
    let rows: Vec<&str> = grid.lines().collect();
    assert_eq!(rows.len(), 1 + 49);
    assert_eq!(
        rows[0],
        "minutes,time,cgm_mg_dl,carbs_g,bolus_u,basal_u_per_h"
    );
    assert_eq!(rows[1], "0,2024-03-30 22:00:00,126,0,0,0.8");
    assert_eq!(rows[3], "10,2024-03-30 22:10:00,144,40,4,0.8");
    assert_eq!(rows[4], "15,2024-03-30 22:15:00,,0,0,0.8");
    assert_eq!(rows[7], "30,2024-03-30 22:30:00,162,0,0,1");
    assert_eq!(rows[49], "240,2024-03-31 02:00:00,117,0,0,1");
}

#[test]
fn import_refuses_to_write_over_its_record() {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("r.csv");
    std::fs::write(&record, "time,cgm_mg_dl\n2024-03-01 07:00,100\n").unwrap();
    let o = import(&record, &record);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--out"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(&record).unwrap(),
        "time,cgm_mg_dl\n2024-03-01 07:00,100\n"
    );
}

/// `--out` is replaced by renaming a finished file onto it: a symbolic link or a named pipe
/// there would be replaced, not written through, so both are refused (the check every
/// command's `--out FILE` shares).
#[test]
fn import_refuses_an_out_that_is_a_link_or_a_pipe() {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("r.csv");
    std::fs::write(&record, "time,cgm_mg_dl\n2024-03-01 07:00,100\n").unwrap();
    let target = dir.path().join("target.csv");
    std::fs::write(&target, "mine\n").unwrap();
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let pipe = dir.path().join("pipe");
    let made = std::process::Command::new("mkfifo")
        .arg(&pipe)
        .status()
        .unwrap();
    assert!(made.success());
    for (out, why) in [(&link, "symbolic link"), (&pipe, "not a regular file")] {
        let o = import(&record, out);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(why), "{}", stderr(&o));
    }
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "mine\n");
}
