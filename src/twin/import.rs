//! `trial twin import`: a record on the 5-minute grid as CSV, and what reading it found
//! (span, readings, units, gaps, duplicates, offsets, totals), in words.

use super::record::Record;
use crate::calendar::format_minutes;
use crate::metrics::cgm_file::SAMPLE_MIN;

/// The normalised record's header.
pub const HEADER: &str = "minutes,time,cgm_mg_dl,carbs_g,bolus_u,basal_u_per_h";

/// The record as CSV: a row per 5-minute bin, minutes from the record's start and the local
/// time; an empty `cgm_mg_dl` is no reading, an empty `basal_u_per_h` no basal column.
pub fn to_csv(r: &Record) -> String {
    let mut out = format!("{HEADER}\n");
    for k in 0..r.cgm_mg_dl.len() {
        let minutes = SAMPLE_MIN * k as f64;
        let cgm = r.cgm_mg_dl[k].map_or(String::new(), |g| g.to_string());
        let basal = r
            .basal_u_per_h
            .as_ref()
            .map_or(String::new(), |b| b[k].to_string());
        out.push_str(&format!(
            "{minutes},{},{cgm},{},{},{basal}\n",
            format_minutes(r.start_min + minutes),
            r.carbs_g[k],
            r.bolus_u[k]
        ));
    }
    out
}

/// `x` to 4 decimals without trailing zeros (a sum of doses reads 17.76, not
/// 17.759999999999998).
fn short(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// What reading the record found, a line per point.
pub fn summary(r: &Record) -> Vec<String> {
    let n = r.cgm_mg_dl.len();
    let end = r.start_min + SAMPLE_MIN * (n - 1) as f64;
    let notes = &r.notes;
    let mut lines = vec![format!(
        "{}: {} to {} ({:.2} days), {} rows on {n} 5-min samples",
        r.path.display(),
        format_minutes(r.start_min),
        format_minutes(end),
        SAMPLE_MIN * n as f64 / 1440.0,
        notes.rows
    )];
    let mut cgm = format!(
        "CGM: {} readings{}, {} samples without one",
        notes.readings,
        if notes.mmol_l {
            " in mmol/L (x 18 to mg/dL)"
        } else {
            " in mg/dL"
        },
        r.missing()
    );
    if let Some((k, len)) = r.longest_gap() {
        cgm.push_str(&format!(
            "; longest gap {} min from {}",
            SAMPLE_MIN * len as f64,
            format_minutes(r.start_min + SAMPLE_MIN * k as f64)
        ));
    }
    lines.push(cgm);
    let entries = |v: &[f64]| v.iter().filter(|x| **x > 0.0).count();
    let basal = match &r.basal_u_per_h {
        Some(b) => {
            let (lo, hi) = b
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
                    (l.min(*x), h.max(*x))
                });
            let changes = b.windows(2).filter(|w| w[0] != w[1]).count();
            format!("basal {}-{} U/h ({changes} changes)", short(lo), short(hi))
        }
        None => "no basal column (the basal is unknown)".to_string(),
    };
    lines.push(format!(
        "carbohydrate {} g in {} samples, boluses {} U in {}, {basal}",
        short(r.carbs_g.iter().sum::<f64>()),
        entries(&r.carbs_g),
        short(r.bolus_u.iter().sum::<f64>()),
        entries(&r.bolus_u)
    ));
    if notes.duplicate_times > 0 || notes.out_of_order > 0 {
        lines.push(format!(
            "{} rows share their time with another row (readings averaged, doses summed, \
             the file's last basal kept); {} rows are earlier than the row before them \
             (sorted)",
            notes.duplicate_times, notes.out_of_order
        ));
    }
    match notes.offsets_min.as_slice() {
        [] => lines.push("times: local, without a UTC offset".into()),
        [o] => lines.push(format!("times: UTC offset {} throughout", offset_text(*o))),
        [first, rest @ ..] => lines.push(format!(
            "times: UTC offsets {} then {} (a daylight-saving change?): every time is put \
             on the first offset's clock",
            offset_text(*first),
            rest.iter()
                .map(|o| offset_text(*o))
                .collect::<Vec<_>>()
                .join(", ")
        )),
    }
    lines
}

fn offset_text(o: i32) -> String {
    let sign = if o < 0 { '-' } else { '+' };
    format!("{sign}{:02}:{:02}", o.abs() / 60, o.abs() % 60)
}
