//! A person's record in the plain layout (docs/twin.md, "The record"): one row per event,
//!
//! ```text
//! time,cgm_mg_dl,carbs_g,bolus_u,basal_u_per_h
//! 2024-03-01 07:00,142,,,0.8
//! 2024-03-01 07:05,145,45,4.5,
//! ```
//!
//! - `time`: the person's local clock, `YYYY-MM-DD hh:mm[:ss]` (`T` or a space between). A
//!   time with a UTC offset (`Z`, `+01:00`, `-0500`) is read on the first row's offset, so
//!   that a daylight-saving change does not move the meals of the following days; the
//!   offsets met are reported.
//! - glucose: exactly one of `cgm_mg_dl` and `cgm_mmol_l` (x 18, the constant of
//!   `units::MG_DL_PER_MMOL_L`); an empty cell is no reading; readings outside 10-1000 mg/dL
//!   are refused.
//! - `carbs_g`, `bolus_u` (optional columns): an empty cell is none; negative refused.
//! - `basal_u_per_h` (optional column): the rate from that time on; an empty cell keeps the
//!   rate in force, which the earliest row must give.
//!
//! On the 5-minute grid anchored at the first row's time (the rule of `metrics::cgm_file`):
//! each row goes to the bin nearest its time; readings sharing a bin are averaged,
//! carbohydrate and boluses summed; a bin's basal is the rate in force at its time.

use crate::csv_input::{CsvFile, CsvRow};
use crate::error::InputError;
use crate::metrics::cgm_file::{PLAUSIBLE_MG_DL, SAMPLE_MIN};
use crate::units::MG_DL_PER_MMOL_L;
use std::path::{Path, PathBuf};

/// The columns a record may have.
pub const COLUMNS: [&str; 6] = [
    "time",
    "cgm_mg_dl",
    "cgm_mmol_l",
    "carbs_g",
    "bolus_u",
    "basal_u_per_h",
];

/// The longest record read, days (as for a CGM file).
const MAX_SPAN_DAYS: f64 = 1096.0;

/// The largest entry of each dose column, per row: far above a meal, a bolus or a basal rate
/// of anyone's record (pumps stop at 25-75 U a bolus and 15-35 U/h), low enough that a sum
/// stays finite. A larger number is a mistake in the file (a unit, a misplaced column).
const MAX_CARBS_G: f64 = 500.0;
const MAX_BOLUS_U: f64 = 100.0;
const MAX_BASAL_U_PER_H: f64 = 50.0;

/// A record on the 5-minute grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    pub path: PathBuf,
    /// The first row's local time, minutes since 1970-01-01 00:00.
    pub start_min: f64,
    /// Per bin: the CGM reading (mg/dL), if any.
    pub cgm_mg_dl: Vec<Option<f64>>,
    pub carbs_g: Vec<f64>,
    pub bolus_u: Vec<f64>,
    /// Per bin, the basal rate in force (None when the record has no basal column).
    pub basal_u_per_h: Option<Vec<f64>>,
    /// What reading it found worth saying.
    pub notes: Notes,
}

/// What the reader met on its way: units, duplicates, offsets, gaps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Notes {
    /// The file's glucose was in mmol/L.
    pub mmol_l: bool,
    pub rows: usize,
    pub readings: usize,
    /// Rows whose time another row has too (all of them: three rows of one time are 3).
    pub duplicate_times: usize,
    /// Rows earlier than the row before them (the record is sorted by time).
    pub out_of_order: usize,
    /// The UTC offsets met, in minutes east, in order of first appearance (empty: local
    /// times without an offset).
    pub offsets_min: Vec<i32>,
}

impl Record {
    /// The record's first `days` days (None when that is no bin or past its end).
    pub fn first_days(&self, days: f64) -> Option<Record> {
        let bins = (days * 1440.0 / f64::from(crate::units::CONTROL_PERIOD_MIN)).round();
        if !(bins >= 1.0 && bins <= self.cgm_mg_dl.len() as f64) {
            return None;
        }
        let n = bins as usize;
        let mut r = self.clone();
        r.cgm_mg_dl.truncate(n);
        r.carbs_g.truncate(n);
        r.bolus_u.truncate(n);
        if let Some(b) = r.basal_u_per_h.as_mut() {
            b.truncate(n);
        }
        r.notes.readings = r.cgm_mg_dl.iter().flatten().count();
        Some(r)
    }

    /// Bins without a CGM reading.
    pub fn missing(&self) -> usize {
        self.cgm_mg_dl.iter().filter(|g| g.is_none()).count()
    }

    /// The longest run of bins without a reading, as (first bin, bins).
    pub fn longest_gap(&self) -> Option<(usize, usize)> {
        let mut best: Option<(usize, usize)> = None;
        let mut run_start = None;
        for (k, g) in self.cgm_mg_dl.iter().chain([&Some(0.0)]).enumerate() {
            match (g, run_start) {
                (None, None) => run_start = Some(k),
                (Some(_), Some(s)) => {
                    if best.is_none_or(|(_, n)| k - s > n) {
                        best = Some((s, k - s));
                    }
                    run_start = None;
                }
                _ => {}
            }
        }
        best
    }
}

/// One row as read: local minutes, glucose, carbohydrate, bolus, basal.
struct Row {
    minutes: f64,
    cgm: Option<f64>,
    carbs: f64,
    bolus: f64,
    basal: Option<f64>,
}

/// Reads a record in the plain layout.
pub fn read(path: &Path) -> Result<Record, InputError> {
    let csv = CsvFile::read(path)?;
    csv.deny_unknown_columns(&COLUMNS)?;
    let time = csv.require("time")?;
    let (glucose, mmol_l) = match (csv.column("cgm_mg_dl"), csv.column("cgm_mmol_l")) {
        (Some(_), Some(_)) => {
            return Err(InputError::new(
                path,
                "cgm_mmol_l",
                "give the glucose in one unit: cgm_mg_dl or cgm_mmol_l, not both",
            ));
        }
        (Some(c), None) => (c, false),
        (None, Some(c)) => (c, true),
        (None, None) => {
            return Err(InputError::new(
                path,
                "cgm_mg_dl",
                "the record needs a glucose column: cgm_mg_dl (or cgm_mmol_l)",
            ));
        }
    };
    let (carbs, bolus, basal) = (
        csv.column("carbs_g"),
        csv.column("bolus_u"),
        csv.column("basal_u_per_h"),
    );
    if csv.rows.is_empty() {
        return Err(InputError::new(path, "time", "the record has no rows"));
    }
    let mut notes = Notes {
        mmol_l,
        rows: csv.rows.len(),
        ..Notes::default()
    };
    let mut rows = Vec::with_capacity(csv.rows.len());
    let mut first_offset = None;
    for row in &csv.rows {
        let minutes = local_minutes(&csv, row, time, &mut notes, &mut first_offset)?;
        let cgm = match csv.optional_f64_at(row, glucose)? {
            Some(v) => {
                let mg_dl = if mmol_l { v * MG_DL_PER_MMOL_L } else { v };
                if !(PLAUSIBLE_MG_DL.0..=PLAUSIBLE_MG_DL.1).contains(&mg_dl) {
                    return Err(csv.error(
                        row,
                        glucose,
                        format!("{mg_dl} mg/dL is not a plausible glucose reading"),
                    ));
                }
                Some(mg_dl)
            }
            None => None,
        };
        rows.push(Row {
            minutes,
            cgm,
            carbs: dose(&csv, row, carbs, MAX_CARBS_G)?,
            bolus: dose(&csv, row, bolus, MAX_BOLUS_U)?,
            basal: match basal {
                Some(c) => bounded(&csv, row, c, MAX_BASAL_U_PER_H)?,
                None => None,
            },
        });
    }
    // The rate in force from the start: given by a row at the earliest time (rows may come
    // in any order).
    let earliest = (0..rows.len())
        .min_by(|&a, &b| rows[a].minutes.total_cmp(&rows[b].minutes))
        .expect("rows");
    let t0 = rows[earliest].minutes;
    if let Some(c) = basal
        && !rows.iter().any(|r| r.minutes == t0 && r.basal.is_some())
    {
        return Err(csv.error(
            &csv.rows[earliest],
            c,
            "the earliest row must give the basal rate in force (later empty cells keep it)",
        ));
    }
    notes.readings = rows.iter().filter(|r| r.cgm.is_some()).count();
    if notes.readings == 0 {
        return Err(InputError::new(
            path,
            if mmol_l { "cgm_mmol_l" } else { "cgm_mg_dl" },
            "the record has no glucose readings",
        ));
    }
    count_order(&rows, &mut notes);
    let (first, last) = rows
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r.minutes), b.max(r.minutes))
        });
    if last - first > MAX_SPAN_DAYS * 1440.0 {
        return Err(InputError::new(
            path,
            "time",
            format!(
                "the record spans {:.4} days; at most {MAX_SPAN_DAYS} are read at once (split \
                 the file)",
                (last - first) / 1440.0
            ),
        ));
    }
    Ok(on_grid(path, rows, basal.is_some(), notes))
}

/// The row's time on the first row's clock. `first` is the first row's offset (set by the
/// first row): every row has an offset, or none does.
fn local_minutes(
    csv: &CsvFile,
    row: &CsvRow,
    col: usize,
    notes: &mut Notes,
    first: &mut Option<Option<i32>>,
) -> Result<f64, InputError> {
    let text = row.fields[col].trim();
    let (clock, offset) = split_offset(text);
    let bad = || {
        csv.error(
            row,
            col,
            format!(
                "`{}` is not a YYYY-MM-DD hh:mm[:ss] time (with an optional offset: Z, \
                 +01:00, -0500)",
                crate::error::quoted(text)
            ),
        )
    };
    if !is_clock(clock) {
        return Err(bad());
    }
    let local = crate::metrics::cgm_file::parse_timestamp_min(clock).ok_or_else(bad)?;
    let offset = match offset {
        Some(o) => Some(parse_offset(o).ok_or_else(bad)?),
        None => None,
    };
    match *first {
        None => *first = Some(offset),
        Some(f) if f.is_some() != offset.is_some() => {
            return Err(csv.error(
                row,
                col,
                "some times carry a UTC offset and others do not: give every time one, or \
                 none",
            ));
        }
        _ => {}
    }
    if let Some(o) = offset
        && !notes.offsets_min.contains(&o)
    {
        notes.offsets_min.push(o);
    }
    // On the first row's clock: the instant, moved by the first offset.
    Ok(match (offset, first.flatten()) {
        (Some(o), Some(f)) => local - f64::from(o - f),
        _ => local,
    })
}

/// A time's text split into its clock and its UTC offset (`Z`, `+hh:mm`, `-hhmm`, `+hh`).
fn split_offset(text: &str) -> (&str, Option<&str>) {
    if let Some(clock) = text.strip_suffix('Z') {
        return (clock, Some("Z"));
    }
    // An offset's sign comes after the clock's `hh:mm` (a date's `-` comes before it).
    let Some(t) = text.find(['T', ' ']) else {
        return (text, None);
    };
    match text[t..].rfind(['+', '-']) {
        Some(i) => (&text[..t + i], Some(&text[t + i..])),
        None => (text, None),
    }
}

/// Is `clock` exactly `YYYY-MM-DD hh:mm` or `YYYY-MM-DD hh:mm:ss[.fff]` (`T` or a space
/// between), digit for digit? (The calendar's own checks come after.)
fn is_clock(clock: &str) -> bool {
    let b = clock.as_bytes();
    let digits =
        |r: std::ops::Range<usize>| b.get(r).is_some_and(|d| d.iter().all(u8::is_ascii_digit));
    let date_and_hm = b.len() >= 16
        && digits(0..4)
        && b[4] == b'-'
        && digits(5..7)
        && b[7] == b'-'
        && digits(8..10)
        && matches!(b[10], b'T' | b' ')
        && digits(11..13)
        && b[13] == b':'
        && digits(14..16);
    let seconds = match &b[16.min(b.len())..] {
        [] => true,
        [b':', rest @ ..] => {
            rest.len() >= 2
                && rest[..2].iter().all(u8::is_ascii_digit)
                && match &rest[2..] {
                    [] => true,
                    [b'.', frac @ ..] => !frac.is_empty() && frac.iter().all(u8::is_ascii_digit),
                    _ => false,
                }
        }
        _ => false,
    };
    date_and_hm && seconds
}

/// Minutes east of UTC of `Z`, `+hh:mm`, `-hhmm` or `+hh`, within UTC-12:00 to UTC+14:00.
fn parse_offset(o: &str) -> Option<i32> {
    if o == "Z" {
        return Some(0);
    }
    let (sign, rest) = match o.as_bytes().first()? {
        b'+' => (1, &o[1..]),
        b'-' => (-1, &o[1..]),
        _ => return None,
    };
    let digits = match rest.as_bytes() {
        [h1, h2] => [*h1, *h2, b'0', b'0'],
        [h1, h2, b':', m1, m2] | [h1, h2, m1, m2] => [*h1, *h2, *m1, *m2],
        _ => return None,
    };
    if !digits.iter().all(u8::is_ascii_digit) {
        return None;
    }
    let n = |a: u8, b: u8| i32::from(a - b'0') * 10 + i32::from(b - b'0');
    let (hh, mm) = (n(digits[0], digits[1]), n(digits[2], digits[3]));
    let minutes = sign * (hh * 60 + mm);
    (mm < 60 && (-12 * 60..=14 * 60).contains(&minutes)).then_some(minutes)
}

/// A dose column's value in a row: 0 when the column or the cell is empty.
fn dose(csv: &CsvFile, row: &CsvRow, col: Option<usize>, max: f64) -> Result<f64, InputError> {
    match col {
        Some(c) => Ok(bounded(csv, row, c, max)?.unwrap_or(0.0)),
        None => Ok(0.0),
    }
}

/// A cell in [0, max], or empty (a -0 is 0).
fn bounded(csv: &CsvFile, row: &CsvRow, col: usize, max: f64) -> Result<Option<f64>, InputError> {
    match csv.optional_f64_at(row, col)? {
        Some(v) if v < 0.0 => Err(csv.error(row, col, format!("{v} is negative"))),
        Some(v) if v > max => Err(csv.error(
            row,
            col,
            format!("{v} is above {max}, more than any one entry of a record"),
        )),
        v => Ok(v.map(|x| x + 0.0)),
    }
}

fn count_order(rows: &[Row], notes: &mut Notes) {
    notes.out_of_order = rows
        .windows(2)
        .filter(|w| w[1].minutes < w[0].minutes)
        .count();
    let mut times: Vec<f64> = rows.iter().map(|r| r.minutes).collect();
    times.sort_by(f64::total_cmp);
    // Every row of a time that more than one row has.
    notes.duplicate_times = (0..times.len())
        .filter(|&i| {
            (i > 0 && times[i - 1] == times[i]) || (i + 1 < times.len() && times[i + 1] == times[i])
        })
        .count();
}

/// The rows on the 5-minute grid anchored at the earliest time.
fn on_grid(path: &Path, mut rows: Vec<Row>, has_basal: bool, notes: Notes) -> Record {
    // Stable: rows of one time keep the file's order (the last basal given wins).
    rows.sort_by(|a, b| a.minutes.total_cmp(&b.minutes));
    let start = rows[0].minutes;
    let bin = |t: f64| ((t - start) / SAMPLE_MIN).round() as usize;
    let n = bin(rows[rows.len() - 1].minutes) + 1;
    let (mut sums, mut carbs, mut bolus) = (vec![(0.0, 0u32); n], vec![0.0; n], vec![0.0; n]);
    for r in &rows {
        let k = bin(r.minutes);
        if let Some(g) = r.cgm {
            sums[k].0 += g;
            sums[k].1 += 1;
        }
        carbs[k] += r.carbs;
        bolus[k] += r.bolus;
    }
    // A bin's basal: the last rate given at or before the bin's time (a change later in the
    // bin's 5 minutes counts from the next bin on). Rows are sorted, so the changes are too.
    let basal = has_basal.then(|| {
        let changes: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| r.basal.map(|b| (r.minutes, b)))
            .collect();
        let (mut next, mut rate) = (0, f64::NAN);
        (0..n)
            .map(|k| {
                let t = start + SAMPLE_MIN * k as f64;
                while next < changes.len() && changes[next].0 <= t {
                    rate = changes[next].1;
                    next += 1;
                }
                rate
            })
            .collect()
    });
    Record {
        path: path.to_path_buf(),
        start_min: start,
        cgm_mg_dl: sums
            .into_iter()
            .map(|(s, c)| (c > 0).then(|| s / f64::from(c)))
            .collect(),
        carbs_g: carbs,
        bolus_u: bolus,
        basal_u_per_h: basal,
        notes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(text: &str) -> Result<Record, InputError> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("record.csv");
        std::fs::write(&path, text).unwrap();
        read(&path)
    }

    #[test]
    fn a_record_goes_onto_the_grid_with_its_doses_and_basal() {
        let r = record(
            "time,cgm_mg_dl,carbs_g,bolus_u,basal_u_per_h\n\
             2024-03-01 07:00,142,,,0.8\n\
             2024-03-01 07:05,145,45,4.5,\n\
             2024-03-01 07:15,,,,1.0\n\
             2024-03-01T07:20:00,150,,1,\n",
        )
        .unwrap();
        assert_eq!(
            r.cgm_mg_dl,
            vec![Some(142.0), Some(145.0), None, None, Some(150.0)]
        );
        assert_eq!(r.carbs_g, vec![0.0, 45.0, 0.0, 0.0, 0.0]);
        assert_eq!(r.bolus_u, vec![0.0, 4.5, 0.0, 0.0, 1.0]);
        assert_eq!(r.basal_u_per_h, Some(vec![0.8, 0.8, 0.8, 1.0, 1.0]));
        assert_eq!(r.missing(), 2);
        assert_eq!(r.longest_gap(), Some((2, 2)));
        assert_eq!((r.notes.rows, r.notes.readings), (4, 3));
    }

    #[test]
    fn mmol_l_is_converted_and_duplicates_and_disorder_are_counted() {
        let r = record(
            "time,cgm_mmol_l,carbs_g\n\
             2024-03-01 07:05,8.0,\n\
             2024-03-01 07:00,7.0,20\n\
             2024-03-01 07:05,9.0,10\n",
        )
        .unwrap();
        assert!(r.notes.mmol_l);
        let want = [7.0 * MG_DL_PER_MMOL_L, 8.5 * MG_DL_PER_MMOL_L];
        assert_eq!(r.cgm_mg_dl, vec![Some(want[0]), Some(want[1])]);
        assert_eq!(r.carbs_g, vec![20.0, 10.0]);
        assert_eq!(r.basal_u_per_h, None);
        // Both rows of 07:05 share a time; one row comes before an earlier one.
        assert_eq!((r.notes.duplicate_times, r.notes.out_of_order), (2, 1));
    }

    #[test]
    fn a_bins_basal_is_the_rate_in_force_at_its_time() {
        // 07:02 is in the first bin's 5 minutes, but after its time: it counts from 07:05.
        let r = record(
            "time,cgm_mg_dl,basal_u_per_h\n\
             2024-03-01 07:00,100,1.0\n\
             2024-03-01 07:02,,3.0\n\
             2024-03-01 07:12,100,\n",
        )
        .unwrap();
        assert_eq!(r.basal_u_per_h, Some(vec![1.0, 3.0, 3.0]));
        // Given at 07:10 twice (the file's last wins), then at 07:12:29 (from 07:15 on).
        let r = record(
            "time,cgm_mg_dl,basal_u_per_h\n\
             2024-03-01 07:00,100,1.0\n\
             2024-03-01 07:10,,1.5\n\
             2024-03-01 07:10,,2.0\n\
             2024-03-01 07:12:29,,0.5\n\
             2024-03-01 07:15,100,\n",
        )
        .unwrap();
        assert_eq!(r.basal_u_per_h, Some(vec![1.0, 1.0, 2.0, 0.5]));
        assert_eq!(r.notes.duplicate_times, 2);
    }

    #[test]
    fn offsets_put_every_time_on_the_first_rows_clock() {
        // A daylight-saving change at 03:00 local: +01:00 becomes +02:00, the clock jumps
        // an hour ahead, the instants are 5 minutes apart.
        let r = record(
            "time,cgm_mg_dl\n\
             2024-03-31T01:55:00+01:00,100\n\
             2024-03-31T03:00:00+02:00,110\n",
        )
        .unwrap();
        assert_eq!(r.cgm_mg_dl, vec![Some(100.0), Some(110.0)]);
        assert_eq!(r.notes.offsets_min, vec![60, 120]);
        assert_eq!(parse_offset("Z"), Some(0));
        assert_eq!(parse_offset("-0530"), Some(-330));
        assert_eq!(parse_offset("+1"), None);
        assert_eq!(parse_offset("+05:45"), Some(345));
        for bad in [
            "+0:100", "+01::00", "+:01:00:", "+14:59", "-12:30", "+01:60",
        ] {
            assert_eq!(parse_offset(bad), None, "{bad}");
        }
        assert!(is_clock("2024-03-01T07:00:05.25") && is_clock("2024-03-01 07:00"));
        for bad in [
            "2024-03-01 7.5:00",
            "2024-1-1T7:5:9",
            "+2024-03-01 07:00",
            "2024-03-01 07:00:",
        ] {
            assert!(!is_clock(bad), "{bad}");
        }
        assert_eq!(split_offset("2024-03-01 07:00"), ("2024-03-01 07:00", None));
    }

    #[test]
    fn bad_records_name_the_line_and_field() {
        let cases = [
            (
                "time,cgm_mg_dl,insulin\n2024-03-01 07:00,100,1\n",
                "insulin",
            ),
            (
                "time,cgm_mg_dl,cgm_mmol_l\n2024-03-01 07:00,100,\n",
                "one unit",
            ),
            ("time,carbs_g\n2024-03-01 07:00,10\n", "glucose column"),
            (
                "time,cgm_mg_dl\n2024-03-01 25:00,100\n",
                "record.csv:2: field `time`",
            ),
            ("time,cgm_mg_dl\n2024-03-01 07:00,5\n", "not a plausible"),
            (
                "time,cgm_mg_dl,bolus_u\n2024-03-01 07:00,100,-1\n",
                "negative",
            ),
            (
                "time,cgm_mg_dl,basal_u_per_h\n2024-03-01 07:00,100,\n",
                "earliest row",
            ),
            (
                "time,cgm_mg_dl,basal_u_per_h\n2024-03-01 07:10,100,1\n2024-03-01 07:00,100,\n",
                "record.csv:3: field `basal_u_per_h`",
            ),
            ("time,cgm_mg_dl\n2024-03-01 07:00,\n", "no glucose readings"),
            (
                "time,cgm_mg_dl\n2024-03-01 1e1:0.5e1,100\n",
                "record.csv:2: field `time`",
            ),
            (
                "time,cgm_mg_dl,carbs_g\n2024-03-01 07:00,100,1e308\n",
                "above 500",
            ),
            (
                "time,cgm_mg_dl,basal_u_per_h\n2024-03-01 07:00,100,\n2024-03-01 07:02,100,1\n",
                "record.csv:2: field `basal_u_per_h`",
            ),
            (
                "time,cgm_mg_dl\n2024-03-01 00:00,100\n2027-03-02 00:01,100\n",
                "1096.0007 days",
            ),
            (
                "time,cgm_mg_dl\n2024-03-01 07:00+01:00,100\n2024-03-01 07:05,100\n",
                "offset",
            ),
            (
                "time,cgm_mg_dl\n2024-03-01 07:00,100\n2024-03-01 07:05Z,100\n",
                "offset",
            ),
        ];
        for (text, want) in cases {
            let e = record(text).unwrap_err().to_string();
            assert!(e.contains(want), "{text:?}: {e}");
            assert!(e.contains("record.csv"), "{e}");
        }
    }
}
