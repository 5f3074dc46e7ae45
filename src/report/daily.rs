//! Per-patient small multiples of daily time in range: one panel per patient, a line per arm,
//! TIR (70-180 mg/dL on the run's outcome signal) of each simulated day, computed by the
//! metrics module over that day's 5-minute readings, so the mean of a patient's days equals
//! the patient's TIR when every day is whole.

use super::figure::{Figure, esc, svg_open};
use crate::closed_loop::OutcomeSignal;
use crate::metrics;
use crate::report::plot::COLOURS;
use crate::run::trace_reader::Traces;
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};
use std::fmt::Write;

/// Per arm, per patient (in `patients` order), each day's TIR, %.
pub(crate) fn daily_tir(
    traces: &Traces,
    patients: &[String],
    signal: OutcomeSignal,
) -> Vec<Vec<Vec<f64>>> {
    let tir = metrics::COLUMNS
        .iter()
        .position(|c| *c == crate::metrics::columns::TIR)
        .expect("a metrics column");
    traces
        .iter()
        .map(|(_, by_patient)| {
            patients
                .iter()
                .map(|pid| {
                    let Some(t) = by_patient.get(pid) else {
                        return Vec::new();
                    };
                    let mut by_day: Vec<Vec<Option<f64>>> = Vec::new();
                    for (m, g) in t.minutes.iter().zip(t.glucose(signal)) {
                        let d = (m / f64::from(MIN_PER_DAY)).floor() as usize;
                        if by_day.len() <= d {
                            by_day.resize(d + 1, Vec::new());
                        }
                        by_day[d].push(g.is_finite().then_some(*g));
                    }
                    by_day
                        .iter()
                        .map(|samples| {
                            metrics::from_cgm(samples, f64::from(CONTROL_PERIOD_MIN)).values[tir]
                                .unwrap_or(f64::NAN)
                        })
                        .collect()
                })
                .collect()
        })
        .collect()
}

/// The small multiples of `traces` (arms labelled), patients in `patients` order; each panel
/// has the id `daily-<k>` of the patient's position.
pub fn figure(traces: &Traces, patients: &[String], signal: OutcomeSignal) -> Figure {
    let tir = daily_tir(traces, patients, signal);
    let days = tir.iter().flatten().map(Vec::len).max().unwrap_or(0).max(1);
    let (cols, pw, ph, gap) = (6usize, 118.0, 70.0, 8.0);
    // The legend: three arms to a line.
    let top = 16.0 * traces.len().div_ceil(3) as f64 + 14.0;
    let rows = patients.len().div_ceil(cols).max(1);
    let w = cols as f64 * (pw + gap) + gap;
    let h = top + rows as f64 * (ph + 22.0) + 10.0;
    let mut svg = svg_open(
        "fig-daily",
        w,
        h,
        &format!(
            "Daily time in range ({}) per patient, a line per arm, one panel per patient; \
             numbers in the table below",
            signal.label()
        ),
    );
    for (a, (arm, _)) in traces.iter().enumerate() {
        let (x, y) = (gap + 250.0 * (a % 3) as f64, 14.0 + 16.0 * (a / 3) as f64);
        let _ = write!(
            svg,
            "<line x1=\"{x}\" x2=\"{}\" y1=\"{y}\" y2=\"{y}\" stroke=\"{c}\" stroke-width=\"3\"/>\
             <text x=\"{}\" y=\"{}\">{}</text>",
            x + 16.0,
            x + 20.0,
            y + 4.0,
            esc(arm),
            c = COLOURS[a % COLOURS.len()]
        );
    }
    for (k, pid) in patients.iter().enumerate() {
        let (x0, y0) = (
            gap + (k % cols) as f64 * (pw + gap),
            top + (k / cols) as f64 * (ph + 22.0) + 14.0,
        );
        let _ = write!(
            svg,
            "<g id=\"daily-{k}\"><text x=\"{x0}\" y=\"{:.1}\" font-size=\"10\">{}</text>\
             <rect x=\"{x0}\" y=\"{y0}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" \
             stroke=\"#bbb\"/>",
            y0 - 3.0,
            esc(pid)
        );
        let x = |d: usize| x0 + 4.0 + (pw - 8.0) * (d as f64 + 0.5) / days as f64;
        let y = |v: f64| y0 + ph - ph * v / 100.0;
        for (a, arm_days) in tir.iter().enumerate() {
            let pts: Vec<String> = arm_days[k]
                .iter()
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .map(|(d, v)| format!("{:.1},{:.1}", x(d), y(*v)))
                .collect();
            let _ = write!(
                svg,
                "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\"/>",
                pts.join(" "),
                COLOURS[a % COLOURS.len()]
            );
        }
        svg.push_str("</g>");
    }
    svg.push_str("</svg>");
    let mut f = Figure::new(
        "fig-daily",
        svg,
        &format!(
            "Each panel is a patient; each line an arm's % time 70-180 mg/dL ({}) on each \
             simulated day (0 to 100%).",
            signal.label()
        ),
    );
    let pairs: Vec<(usize, usize)> = (0..patients.len())
        .flat_map(|k| (0..traces.len()).map(move |a| (k, a)))
        .collect();
    f.text_column(
        "patient_id",
        "patient",
        pairs.iter().map(|&(k, _)| patients[k].clone()).collect(),
    );
    f.text_column(
        "arm",
        "arm",
        pairs.iter().map(|&(_, a)| traces[a].0.clone()).collect(),
    );
    for d in 0..days {
        f.float_column(
            &format!("day_{}", d + 1),
            &format!("day {}", d + 1),
            1,
            pairs
                .iter()
                .map(|&(k, a)| tir[a][k].get(d).copied().unwrap_or(f64::NAN))
                .collect(),
        );
    }
    f
}
