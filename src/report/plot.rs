//! The paper's two kinds of figure as SVG (for `trial plot` and the report page), drawn by a small writer here (plain
//! SVG lines, polygons and text; no font embedding, no plotting crate to build):
//! - `meal`: one patient's response to one meal under each arm: CGM, insulin and pramlintide
//!   delivered, the detector's boluses (like the paper's Figure 2) and exercise sessions
//!   (shaded);
//! - `profile`: glucose by time of day across all patients and days, median with 25-75% and
//!   5-95% bands, arms overlaid (like the paper's Figure 3).
//!
//! Both read `traces.parquet` of a run made with `--traces`.

use crate::error::InputError;
use crate::run::trace_reader::{ArmTrace, Traces};
use std::collections::BTreeMap;
use std::fmt::Write;

/// The arms' colours, in arm order (the report uses them too).
pub(crate) const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf",
];

/// A rectangular plotting panel in SVG coordinates with data ranges.
struct Panel {
    x0: f64,
    y0: f64,
    w: f64,
    h: f64,
    xr: (f64, f64),
    yr: (f64, f64),
}

impl Panel {
    /// A full-width panel (the figures share their left margin and width).
    fn row(y0: f64, h: f64, xr: (f64, f64), yr: (f64, f64)) -> Self {
        Panel {
            x0: 70.0,
            y0,
            w: 620.0,
            h,
            xr,
            yr,
        }
    }
    fn x(&self, v: f64) -> f64 {
        self.x0 + (v - self.xr.0) / (self.xr.1 - self.xr.0) * self.w
    }
    fn y(&self, v: f64) -> f64 {
        self.y0 + self.h - (v - self.yr.0) / (self.yr.1 - self.yr.0) * self.h
    }
    fn frame(
        &self,
        svg: &mut String,
        ylabel: &str,
        xlabel: &str,
        yticks: &[f64],
        xticks: &[(f64, String)],
    ) {
        let _ = write!(
            svg,
            r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#333"/>"##,
            self.x0, self.y0, self.w, self.h
        );
        for &t in yticks {
            let y = self.y(t);
            let _ = write!(
                svg,
                r##"<line x1="{}" y1="{y}" x2="{}" y2="{y}" stroke="#ddd"/><text x="{}" y="{}" font-size="11" text-anchor="end">{t}</text>"##,
                self.x0,
                self.x0 + self.w,
                self.x0 - 4.0,
                y + 4.0
            );
        }
        for (t, label) in xticks {
            let x = self.x(*t);
            let _ = write!(
                svg,
                r##"<line x1="{x}" y1="{}" x2="{x}" y2="{}" stroke="#ddd"/><text x="{x}" y="{}" font-size="11" text-anchor="middle">{label}</text>"##,
                self.y0,
                self.y0 + self.h,
                self.y0 + self.h + 14.0
            );
        }
        let _ = write!(
            svg,
            r##"<text x="{}" y="{}" font-size="12" transform="rotate(-90 {} {})" text-anchor="middle">{ylabel}</text>"##,
            self.x0 - 42.0,
            self.y0 + self.h / 2.0,
            self.x0 - 42.0,
            self.y0 + self.h / 2.0
        );
        let _ = write!(
            svg,
            r##"<text x="{}" y="{}" font-size="12" text-anchor="middle">{xlabel}</text>"##,
            self.x0 + self.w / 2.0,
            self.y0 + self.h + 30.0
        );
    }
    fn line(&self, svg: &mut String, xs: &[f64], ys: &[f64], colour: &str, width: f64) {
        let pts: Vec<String> = xs
            .iter()
            .zip(ys)
            .filter(|(_, y)| y.is_finite())
            .map(|(x, y)| format!("{:.1},{:.1}", self.x(*x), self.y(*y)))
            .collect();
        let _ = write!(
            svg,
            r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="{width}"/>"#,
            pts.join(" ")
        );
    }
    fn band(
        &self,
        svg: &mut String,
        xs: &[f64],
        lo: &[f64],
        hi: &[f64],
        colour: &str,
        opacity: f64,
    ) {
        let mut pts: Vec<String> = xs
            .iter()
            .zip(hi)
            .map(|(x, y)| format!("{:.1},{:.1}", self.x(*x), self.y(*y)))
            .collect();
        pts.extend(
            xs.iter()
                .zip(lo)
                .rev()
                .map(|(x, y)| format!("{:.1},{:.1}", self.x(*x), self.y(*y))),
        );
        let _ = write!(
            svg,
            r#"<polygon points="{}" fill="{colour}" fill-opacity="{opacity}" stroke="none"/>"#,
            pts.join(" ")
        );
    }
}

fn legend(svg: &mut String, x: f64, y: f64, names: &[&str]) {
    for (i, n) in names.iter().enumerate() {
        let yy = y + 16.0 * i as f64;
        let _ = write!(
            svg,
            r#"<line x1="{x}" y1="{yy}" x2="{}" y2="{yy}" stroke="{}" stroke-width="3"/><text x="{}" y="{}" font-size="12">{}</text>"#,
            x + 20.0,
            COLOURS[i % COLOURS.len()],
            x + 26.0,
            yy + 4.0,
            super::figure::esc(n)
        );
    }
}

/// A round tick step (1, 2 or 5 x 10^k) giving about `count` ticks over `span`.
fn nice_step(span: f64, count: f64) -> f64 {
    let raw = (span / count).max(1e-12);
    let magnitude = 10f64.powf(raw.log10().floor());
    let unit = raw / magnitude;
    let nice = if unit <= 1.0 {
        1.0
    } else if unit <= 2.0 {
        2.0
    } else if unit <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

fn ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 {
        out.push(t);
        t += step;
    }
    out
}

/// Figure 2-like: one patient, one meal, every arm.
pub(crate) fn meal_figure(
    traces: &[(String, BTreeMap<String, ArmTrace>)],
    patient: &str,
    meal_min: f64,
) -> Result<String, InputError> {
    let (from, to) = (meal_min - 60.0, meal_min + 360.0);
    let mut svg = super::figure::svg_open(
        "fig-meal",
        900.0,
        720.0,
        &format!(
            "Patient {patient}'s response to the meal at minute {meal_min} under each arm: CGM, \
             insulin and pramlintide delivered, detector boluses"
        ),
    );
    let _ = write!(
        svg,
        r#"<text x="450" y="22" font-size="15" text-anchor="middle">Patient {}: response to the meal at minute {meal_min} under each arm</text>"#,
        super::figure::esc(patient)
    );
    let xt: Vec<(f64, String)> = (-1..=6)
        .map(|h| (meal_min + 60.0 * f64::from(h), format!("{h:+}")))
        .collect();
    let panels = [
        Panel::row(40.0, 300.0, (from, to), (40.0, 350.0)),
        Panel::row(400.0, 110.0, (from, to), (0.0, 1.0)),
        Panel::row(570.0, 110.0, (from, to), (0.0, 1.0)),
    ];
    let (names, series) = meal_series(traces, patient, meal_min, (from, to))?;
    let max_cgm = series
        .iter()
        .flat_map(|(s, i)| i.iter().map(|&k| s.cgm[k]))
        .fold(300.0, f64::max);
    let cgm_panel = Panel {
        yr: (40.0, (max_cgm / 50.0).ceil() * 50.0 + 10.0),
        ..panels[0]
    };
    let max_ins = series
        .iter()
        .flat_map(|(s, i)| i.iter().map(|&k| s.insulin[k] * 12.0))
        .fold(0.5, f64::max);
    let max_pram = series
        .iter()
        .flat_map(|(s, i)| i.iter().map(|&k| s.pram[k] * 12.0))
        .fold(1.0, f64::max);
    let ins_panel = Panel {
        yr: (0.0, max_ins * 1.1),
        ..panels[1]
    };
    let pram_panel = Panel {
        yr: (0.0, max_pram * 1.1),
        ..panels[2]
    };
    let cgm_ticks: Vec<f64> = [70.0, 180.0, 250.0]
        .into_iter()
        .chain(ticks(300.0, cgm_panel.yr.1, 100.0))
        .collect();
    cgm_panel.frame(
        &mut svg,
        "CGM (mg/dL)",
        "hours from the meal",
        &cgm_ticks,
        &xt,
    );
    ins_panel.frame(
        &mut svg,
        "insulin (U/h)",
        "hours from the meal",
        &ticks(0.0, max_ins * 1.1, nice_step(max_ins, 3.0)),
        &xt,
    );
    pram_panel.frame(
        &mut svg,
        "pramlintide (mcg/h)",
        "hours from the meal",
        &ticks(0.0, max_pram * 1.1, nice_step(max_pram, 3.0)),
        &xt,
    );
    let exercised = series
        .first()
        .is_some_and(|(s, idx)| exercise_spans(&mut svg, &cgm_panel, s, idx));
    let x = panels[0].x(meal_min);
    let _ = write!(
        svg,
        r##"<line x1="{x}" y1="40" x2="{x}" y2="680" stroke="#999" stroke-dasharray="4 3"/>"##
    );
    for (i, (s, idx)) in series.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let xs: Vec<f64> = idx.iter().map(|&k| s.minutes[k]).collect();
        cgm_panel.line(
            &mut svg,
            &xs,
            &idx.iter().map(|&k| s.cgm[k]).collect::<Vec<_>>(),
            c,
            2.0,
        );
        ins_panel.line(
            &mut svg,
            &xs,
            &idx.iter().map(|&k| s.insulin[k] * 12.0).collect::<Vec<_>>(),
            c,
            1.5,
        );
        pram_panel.line(
            &mut svg,
            &xs,
            &idx.iter().map(|&k| s.pram[k] * 12.0).collect::<Vec<_>>(),
            c,
            1.5,
        );
        for &k in idx.iter().filter(|&&k| s.bolus[k] > 0.0) {
            let _ = write!(
                svg,
                r#"<circle cx="{:.1}" cy="{:.1}" r="6" fill="none" stroke="{c}" stroke-width="2"><title>detector bolus {:.2} U</title></circle>"#,
                cgm_panel.x(s.minutes[k]),
                cgm_panel.y(s.cgm[k]),
                s.bolus[k]
            );
        }
    }
    let with_hazards = series.iter().enumerate().fold(false, |any, (i, (s, idx))| {
        hazard_marks(&mut svg, &cgm_panel, i, s, idx) || any
    });
    meal_legend(&mut svg, &names, with_hazards, exercised);
    svg.push_str("</svg>");
    Ok(svg)
}

/// The arms' names, and each arm's trace with the steps of it the figure draws.
type MealSeries<'a> = (Vec<&'a str>, Vec<(&'a ArmTrace, Vec<usize>)>);

/// Each arm's trace of `patient` and the steps of it within the window (minutes), with the
/// arm names; refused when an arm lacks the patient, the window misses the trace, or the
/// first arm eats nothing at `meal_min`.
fn meal_series<'a>(
    traces: &'a [(String, BTreeMap<String, ArmTrace>)],
    patient: &str,
    meal_min: f64,
    (from, to): (f64, f64),
) -> Result<MealSeries<'a>, InputError> {
    let mut names = Vec::new();
    let mut series = Vec::new();
    for (arm, patients) in traces {
        let s = patients.get(patient).ok_or_else(|| {
            InputError::arg(
                "--patient",
                format!("arm `{arm}` has no trace of patient `{patient}`"),
            )
        })?;
        let idx: Vec<usize> = (0..s.minutes.len())
            .filter(|&k| s.minutes[k] >= from && s.minutes[k] <= to)
            .collect();
        if idx.is_empty() {
            return Err(InputError::arg(
                "--meal-min",
                format!("minute {meal_min} is outside patient `{patient}`'s trace"),
            ));
        }
        names.push(arm.as_str());
        series.push((s, idx));
    }
    // The meal is the first arm's; a hazard may have skipped or moved it in another.
    let (first_arm, first) = (&traces[0].0, &traces[0].1[patient]);
    let eaten: Vec<f64> = (0..first.minutes.len())
        .filter(|&k| first.carbs_g[k] > 0.0)
        .map(|k| first.minutes[k])
        .collect();
    if !eaten.contains(&meal_min) {
        let listed: Vec<String> = eaten.iter().take(12).map(|m| m.to_string()).collect();
        return Err(InputError::arg(
            "--meal-min",
            format!(
                "patient `{patient}` eats nothing at minute {meal_min} in arm `{first_arm}`; \
                 meals start at minutes {}{}",
                listed.join(", "),
                if eaten.len() > listed.len() {
                    ", ..."
                } else {
                    ""
                }
            ),
        ));
    }
    Ok((names, series))
}

/// The meal figure's legend: the arms, what circles, bars and shading mean.
fn meal_legend(svg: &mut String, names: &[&str], with_hazards: bool, exercised: bool) {
    legend(svg, 705.0, 60.0, names);
    let _ = write!(
        svg,
        r#"<text x="705" y="{}" font-size="11">circles: detector boluses</text>"#,
        60.0 + 16.0 * names.len() as f64 + 8.0
    );
    if with_hazards {
        let _ = write!(
            svg,
            r#"<text x="705" y="{}" font-size="11">bars at the foot: hazards</text>"#,
            60.0 + 16.0 * names.len() as f64 + 40.0
        );
    }
    if exercised {
        let _ = write!(
            svg,
            r#"<text x="705" y="{}" font-size="11">shaded: exercise</text>"#,
            60.0 + 16.0 * names.len() as f64 + 24.0
        );
    }
}

/// Marks the periods of `idx` in which a hazard was in effect in arm `i` (docs/hazards.md) as
/// a bar in the arm's colour at the foot of `panel`, one row per arm, the hazards named in
/// its title; whether there were any.
fn hazard_marks(svg: &mut String, panel: &Panel, i: usize, s: &ArmTrace, idx: &[usize]) -> bool {
    let period = f64::from(crate::units::CONTROL_PERIOD_MIN);
    let y = panel.y0 + panel.h - 6.0 * (i as f64 + 1.0);
    let mut any = false;
    let mut k = 0;
    while k < idx.len() {
        let label = s.hazard.get(idx[k]).map_or("", String::as_str);
        if label.is_empty() {
            k += 1;
            continue;
        }
        any = true;
        let start = s.minutes[idx[k]];
        while k < idx.len() && s.hazard.get(idx[k]).map(String::as_str) == Some(label) {
            k += 1;
        }
        let end = (s.minutes[idx[k - 1]] + period).min(panel.xr.1);
        let _ = write!(
            svg,
            r#"<rect x="{:.1}" y="{y:.1}" width="{:.1}" height="5" fill="{}"><title>hazard: {}</title></rect>"#,
            panel.x(start),
            panel.x(end) - panel.x(start),
            COLOURS[i % COLOURS.len()],
            super::figure::esc(label)
        );
    }
    any
}

/// Shades the periods of `idx` in which the patient exercised (the same in every arm);
/// whether there were any.
fn exercise_spans(svg: &mut String, panel: &Panel, s: &ArmTrace, idx: &[usize]) -> bool {
    let period = f64::from(crate::units::CONTROL_PERIOD_MIN);
    let mut any = false;
    let mut k = 0;
    while k < idx.len() {
        let intensity = s.exercise[idx[k]];
        if intensity <= 0.0 {
            k += 1;
            continue;
        }
        any = true;
        let start = s.minutes[idx[k]];
        while k < idx.len() && s.exercise[idx[k]] == intensity {
            k += 1;
        }
        let end = (s.minutes[idx[k - 1]] + period).min(panel.xr.1);
        let _ = write!(
            svg,
            r##"<rect x="{:.1}" y="{}" width="{:.1}" height="{}" fill="#2ca02c" fill-opacity="0.15"><title>exercise at {intensity}% VO2max</title></rect>"##,
            panel.x(start),
            panel.y0,
            panel.x(end) - panel.x(start),
            panel.h
        );
    }
    any
}

/// The AGP of one arm's CGM readings (every patient and day).
pub(crate) fn arm_profile(patients: &BTreeMap<String, ArmTrace>) -> super::agp::Profile {
    super::agp::profile(
        patients
            .values()
            .flat_map(|t| t.minutes.iter().copied().zip(t.cgm.iter().copied())),
    )
}

/// Figure 3-like: CGM by time of day across every patient-day, per arm.
pub(crate) fn profile_figure(traces: &Traces) -> String {
    let mut svg = super::figure::svg_open(
        "fig-profile",
        900.0,
        460.0,
        "CGM by time of day across all patients and days per arm: median, 25-75% and 5-95%",
    );
    let _ = write!(
        svg,
        r#"<text x="450" y="22" font-size="15" text-anchor="middle">CGM by time of day across all patients and days: median, 25-75% and 5-95%</text>"#
    );
    // Every arm's quantiles first, so that the axis holds the highest 95th percentile.
    let profiles: Vec<(&str, super::agp::Profile)> = traces
        .iter()
        .map(|(arm, patients)| (arm.as_str(), arm_profile(patients)))
        .collect();
    let band =
        |p: &super::agp::Profile, i: usize| -> Vec<f64> { p.bands.iter().map(|b| b[i]).collect() };
    let top = profiles
        .iter()
        .flat_map(|(_, p)| band(p, 4))
        .filter(|v| v.is_finite())
        .fold(300.0, f64::max);
    let y_top = (top / 50.0).ceil() * 50.0 + 10.0;
    let p = Panel::row(40.0, 360.0, (0.0, 1440.0), (40.0, y_top));
    let xt: Vec<(f64, String)> = ticks(0.0, 1440.0, 180.0)
        .into_iter()
        .map(|t| (t, format!("{:02}:00", (t / 60.0) as u32)))
        .collect();
    let yt: Vec<f64> = [70.0, 180.0, 250.0]
        .into_iter()
        .chain(ticks(300.0, y_top, 100.0))
        .collect();
    p.frame(&mut svg, "CGM (mg/dL)", "time of day", &yt, &xt);
    let mut names = Vec::new();
    let xs: Vec<f64> = (0..288).map(|k| k as f64 * 5.0).collect();
    for (i, (arm, q)) in profiles.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        p.band(&mut svg, &xs, &band(q, 0), &band(q, 4), c, 0.10);
        p.band(&mut svg, &xs, &band(q, 1), &band(q, 3), c, 0.25);
        p.line(&mut svg, &xs, &band(q, 2), c, 2.0);
        names.push(*arm);
    }
    legend(&mut svg, 705.0, 60.0, &names);
    svg.push_str("</svg>");
    svg
}

#[cfg(test)]
mod tick_tests {
    use super::*;

    #[test]
    fn ticks_fall_on_round_numbers() {
        // Regression: the pramlintide axis read 81, 162, 243.
        assert_eq!(nice_step(243.0, 3.0), 100.0);
        assert_eq!(nice_step(2.4, 3.0), 1.0);
        assert_eq!(nice_step(0.9, 3.0), 0.5);
        assert_eq!(
            ticks(0.0, 270.0, nice_step(243.0, 3.0)),
            vec![0.0, 100.0, 200.0]
        );
    }
}
