//! CGM records that researchers bring: `trial metrics CGM.csv`.
//!
//! Formats, told apart by the header:
//! - plain: `minutes,glucose_mg_dl` (minutes may be fractional; an empty glucose cell is a
//!   missing reading);
//! - a Dexcom Clarity export: rows whose `Event Type` is `EGV`, time from
//!   `Timestamp (YYYY-MM-DDThh:mm:ss)` (a space instead of `T` is accepted), glucose from
//!   `Glucose Value (mg/dL)` (or `Glucose Value (mmol/L)` x 18); `Low` and `High` become the
//!   reporting limits 40 and 400 mg/dL.
//!
//! Resampling rule (irregular timestamps and gaps): readings are sorted by time and put on a
//! 5-min grid anchored at the first reading, each in the bin nearest its time
//! (round((t - t0) / 5)); readings sharing a bin are averaged; bins with no reading between
//! the first and the last are missing samples, excluded from every percentage and mean, and
//! they interrupt low-event runs.

use crate::csv_input::CsvFile;
use crate::error::InputError;
use std::path::Path;

pub(crate) const SAMPLE_MIN: f64 = 5.0;
const CLARITY_TIME: &str = "Timestamp (YYYY-MM-DDThh:mm:ss)";
const CLARITY_MG_DL: &str = "Glucose Value (mg/dL)";
const CLARITY_MMOL_L: &str = "Glucose Value (mmol/L)";
const CLARITY_LOW_MG_DL: f64 = 40.0;
const CLARITY_HIGH_MG_DL: f64 = 400.0;
/// The longest record read (the 5-min grid of 3 years is 315 648 samples).
const MAX_SPAN_DAYS: f64 = 1096.0;
/// Readings outside this range are rejected as errors, not clipped.
pub const PLAUSIBLE_MG_DL: (f64, f64) = (10.0, 1000.0);

/// A CGM record resampled onto the 5-min grid.
#[derive(Clone, Debug, PartialEq)]
pub struct CgmRecord {
    pub start_min: f64,
    pub samples: Vec<Option<f64>>,
    /// Readings in the file (before binning).
    pub readings: usize,
}

/// Reads a plain or Clarity CGM file and resamples it.
pub fn read(path: &Path) -> Result<CgmRecord, InputError> {
    let csv = CsvFile::read_stream(path)?;
    let time_column = if csv.column(CLARITY_TIME).is_some() {
        CLARITY_TIME
    } else {
        "minutes"
    };
    let readings = if time_column == CLARITY_TIME {
        clarity_readings(&csv)?
    } else {
        plain_readings(&csv)?
    };
    let (first, last) = readings
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
            (lo.min(r.0), hi.max(r.0))
        });
    if last - first > MAX_SPAN_DAYS * 1440.0 {
        return Err(InputError::new(
            path,
            time_column,
            format!(
                "the readings span {:.0} days; at most {MAX_SPAN_DAYS} days are read at once \
                 (split the file)",
                (last - first) / 1440.0
            ),
        ));
    }
    if readings.iter().all(|(_, g)| g.is_none()) {
        return Err(InputError::new(
            path,
            "glucose_mg_dl",
            "the file has no glucose readings",
        ));
    }
    Ok(resample(readings))
}

fn plausible(
    csv: &CsvFile,
    row: &crate::csv_input::CsvRow,
    col: usize,
    g: f64,
) -> Result<f64, InputError> {
    if (PLAUSIBLE_MG_DL.0..=PLAUSIBLE_MG_DL.1).contains(&g) {
        Ok(g)
    } else {
        Err(csv.error(
            row,
            col,
            format!("{g} mg/dL is not a plausible glucose reading"),
        ))
    }
}

fn plain_readings(csv: &CsvFile) -> Result<Vec<(f64, Option<f64>)>, InputError> {
    csv.deny_unknown_columns(&["minutes", "glucose_mg_dl"])?;
    let t = csv.require("minutes")?;
    let g = csv.require("glucose_mg_dl")?;
    let mut out = Vec::with_capacity(csv.rows.len());
    for row in &csv.rows {
        let minutes = csv.f64_at(row, t)?;
        let glucose = match csv.optional_f64_at(row, g)? {
            Some(v) => Some(plausible(csv, row, g, v)?),
            None => None,
        };
        out.push((minutes, glucose));
    }
    Ok(out)
}

fn clarity_readings(csv: &CsvFile) -> Result<Vec<(f64, Option<f64>)>, InputError> {
    let t = csv.require(CLARITY_TIME)?;
    let kind = csv.require("Event Type")?;
    let (g, factor) = match (csv.column(CLARITY_MG_DL), csv.column(CLARITY_MMOL_L)) {
        (Some(c), _) => (c, 1.0),
        (None, Some(c)) => (c, crate::units::MG_DL_PER_MMOL_L),
        (None, None) => return Err(csv.require(CLARITY_MG_DL).unwrap_err()),
    };
    let mut out = Vec::new();
    for row in csv.rows.iter().filter(|r| r.fields[kind] == "EGV") {
        let minutes = parse_timestamp_min(&row.fields[t]).ok_or_else(|| {
            csv.error(
                row,
                t,
                format!(
                    "`{}` is not a YYYY-MM-DDThh:mm:ss time",
                    crate::error::quoted(&row.fields[t])
                ),
            )
        })?;
        let text = row.fields[g].as_str();
        let glucose = match text {
            "" => None,
            "Low" => Some(CLARITY_LOW_MG_DL),
            "High" => Some(CLARITY_HIGH_MG_DL),
            _ => Some(plausible(csv, row, g, csv.f64_at(row, g)? * factor)?),
        };
        out.push((minutes, glucose));
    }
    Ok(out)
}

/// Minutes since 1970-01-01 00:00 of a local `YYYY-MM-DDThh:mm[:ss]` time (no time zone).
pub(crate) fn parse_timestamp_min(s: &str) -> Option<f64> {
    let s = s.trim();
    let (date, time) = s.split_once(['T', ' '])?;
    let mut d = date.split('-');
    let (y, m, day): (i64, i64, i64) = (
        d.next()?.parse().ok()?,
        d.next()?.parse().ok()?,
        d.next()?.parse().ok()?,
    );
    if d.next().is_some() || !(1..=12).contains(&m) || !(1..=days_in_month(y, m)).contains(&day) {
        return None;
    }
    let mut t = time.split(':');
    let hh: f64 = t.next()?.parse().ok()?;
    let mm: f64 = t.next()?.parse().ok()?;
    let ss: f64 = t.next().map_or(Some(0.0), |x| x.parse().ok())?;
    if t.next().is_some()
        || !(0.0..24.0).contains(&hh)
        || !(0.0..60.0).contains(&mm)
        || !(0.0..61.0).contains(&ss)
    {
        return None;
    }
    Some(crate::calendar::days_from_civil(y, m, day) as f64 * 1440.0 + hh * 60.0 + mm + ss / 60.0)
}

fn days_in_month(y: i64, m: i64) -> i64 {
    let leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
    match m {
        2 if leap => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// The resampling rule of the module documentation.
pub(crate) fn resample(mut readings: Vec<(f64, Option<f64>)>) -> CgmRecord {
    readings.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n_readings = readings.len();
    let start = readings[0].0;
    let last_bin = ((readings[n_readings - 1].0 - start) / SAMPLE_MIN).round() as usize;
    let mut sums = vec![(0.0, 0u32); last_bin + 1];
    for (t, g) in readings {
        if let Some(g) = g {
            let bin = ((t - start) / SAMPLE_MIN).round() as usize;
            sums[bin].0 += g;
            sums[bin].1 += 1;
        }
    }
    CgmRecord {
        start_min: start,
        samples: sums
            .into_iter()
            .map(|(s, c)| (c > 0).then(|| s / f64::from(c)))
            .collect(),
        readings: n_readings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        let a = parse_timestamp_min("2024-02-28T23:55:00").unwrap();
        let b = parse_timestamp_min("2024-02-29 00:05").unwrap();
        assert_eq!(b - a, 10.0);
        assert!(parse_timestamp_min("2024-13-01T00:00:00").is_none());
        assert!(parse_timestamp_min("2023-02-29T00:00:00").is_none());
        assert!(parse_timestamp_min("2024-02-29T00:00:00").is_some());
        assert!(parse_timestamp_min("yesterday").is_none());
    }

    #[test]
    fn irregular_readings_are_binned_and_gaps_are_missing() {
        let r = resample(vec![
            (0.3, Some(100.0)),
            (5.2, Some(110.0)),
            (4.8, Some(120.0)),
            (20.0, Some(90.0)),
        ]);
        assert_eq!(
            r.samples,
            vec![Some(100.0), Some(115.0), None, None, Some(90.0)]
        );
        assert_eq!(r.readings, 4);
    }
}
