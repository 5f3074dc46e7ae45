//! `trial report RUN`: one self-contained HTML page of a run (inline CSS and SVG, no script
//! or font from the network), for readers of trials rather than of CSV. It shows:
//! - the scenario as run (`run.json`);
//! - per arm, the consensus time-in-ranges bar (< 54, 54-69, 70-180, 181-250, > 250 mg/dL;
//!   Battelino et al. 2019);
//! - the outcome table;
//! - `trial compare`'s paired differences of each arm against the first, as a forest plot of
//!   time in range with 95% CIs and Bonferroni-adjusted p;
//! - with traces, each arm's ambulatory glucose profile ([`agp`]).
//!
//! Every figure has a text alternative and a table of the numbers it draws. A small inline
//! script records script errors and each figure's drawn size in `#trial-selfcheck`, which the
//! browser test reads (tests/report.rs).

pub mod agp;

use crate::compare;
use crate::error::InputError;
use crate::run::record::RunRecord;
use crate::table::parquet::ParquetFile;
use crate::table::{Column, ColumnData};
use std::fmt::Write;
use std::path::Path;

/// The consensus ranges of the stacked bar: label, colour.
const RANGES: [(&str, &str); 5] = [
    ("< 54", "#8b0000"),
    ("54-69", "#e4312b"),
    ("70-180", "#3a9a45"),
    ("181-250", "#f2b01e"),
    ("> 250", "#e07b00"),
];

/// The outcome table's rows (summary columns `<name>_mean`), with their labels.
const OUTCOMES: [(&str, &str); 12] = [
    ("pct_below_54", "% < 54 mg/dL"),
    ("pct_below_70", "% < 70 mg/dL"),
    ("pct_70_180", "% 70-180 mg/dL (TIR)"),
    ("pct_above_180", "% > 180 mg/dL"),
    ("pct_above_250", "% > 250 mg/dL"),
    ("lbgi", "LBGI"),
    ("hbgi", "HBGI"),
    ("mean_mg_dl", "mean glucose, mg/dL"),
    ("sd_mg_dl", "SD, mg/dL"),
    ("cv_pct", "CV, %"),
    ("insulin_u_per_day", "insulin, U/day"),
    ("pramlintide_mcg_per_day", "pramlintide, mcg/day"),
];

/// The report of the run directory `run`.
pub fn page(run: &Path) -> Result<String, InputError> {
    let record = RunRecord::read(run).ok_or_else(|| {
        InputError::new(
            &run.join(crate::run::record::FILE),
            "(file)",
            "not a run directory: no readable run.json (run `trial run` first)",
        )
    })?;
    let summary = ParquetFile::read(&run.join("summary.parquet"), "")?;
    let arms = summary.text("arm")?;
    let mean = |c: &str| -> Result<Vec<f64>, InputError> {
        Ok(summary
            .numbers(&format!("{c}_mean"))?
            .into_iter()
            .map(|v| v.unwrap_or(f64::NAN))
            .collect())
    };
    let mut html = String::new();
    let signal = record.outcome_signal.label();
    let _ = write!(
        html,
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>trial report: \
         {name}</title><style>{CSS}</style></head><body><h1>{name}</h1>",
        name = esc(&record.scenario)
    );
    html.push_str(&scenario_section(&record));
    html.push_str(&tir_section(&arms, &mean, signal)?);
    html.push_str(&outcome_section(&arms, &mean)?);
    if arms.len() > 1 {
        html.push_str(&forest_section(run)?);
    }
    if run.join("traces.parquet").exists() {
        html.push_str(&agp_section(run)?);
    }
    html.push_str("<pre id=\"trial-selfcheck\" hidden></pre>");
    html.push_str(SELF_CHECK);
    html.push_str("</body></html>\n");
    Ok(html)
}

fn scenario_section(r: &RunRecord) -> String {
    let mut rows = vec![
        ("scenario", r.scenario.clone()),
        ("trial version", r.trial_version.clone()),
        ("seed", r.seed.map_or("-".into(), |s| s.to_string())),
        ("arms", r.arms.join(", ")),
        ("patients", r.patients.to_string()),
        ("patient-days", r.patient_days.to_string()),
        ("failed rows", r.failed.to_string()),
        ("outcomes on", r.outcome_signal.label().to_string()),
        ("fingerprint", r.fingerprint.clone()),
    ];
    if let Some(t) = &r.timings_s {
        rows.push(("simulation, s", format!("{:.2}", t.simulate)));
    }
    for i in &r.inputs {
        rows.push(("input", format!("{} ({})", i.path.display(), i.role)));
    }
    let mut out = String::from("<section><h2>The scenario as run</h2><table class=\"about\">");
    for (k, v) in rows {
        let _ = write!(out, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(&v));
    }
    out.push_str("</table></section>");
    out
}

type Means<'a> = dyn Fn(&str) -> Result<Vec<f64>, InputError> + 'a;

/// The five ranges of each arm, % of time.
fn ranges(mean: &Means<'_>) -> Result<Vec<[f64; 5]>, InputError> {
    let (b54, b70, tir, a180, a250) = (
        mean("pct_below_54")?,
        mean("pct_below_70")?,
        mean("pct_70_180")?,
        mean("pct_above_180")?,
        mean("pct_above_250")?,
    );
    Ok((0..tir.len())
        .map(|i| [b54[i], b70[i] - b54[i], tir[i], a180[i] - a250[i], a250[i]])
        .collect())
}

fn tir_section(arms: &[String], mean: &Means<'_>, signal: &str) -> Result<String, InputError> {
    let r = ranges(mean)?;
    let (w, row_h, left) = (760.0, 34.0, 190.0);
    let h = row_h * arms.len() as f64 + 40.0;
    let mut svg = svg_open(
        "fig-tir",
        w,
        h,
        &format!("Time in ranges per arm ({signal}), % of time; numbers in the table below"),
    );
    for (i, (arm, segs)) in arms.iter().zip(&r).enumerate() {
        let y = 10.0 + row_h * i as f64;
        row_label(&mut svg, left - 8.0, y + 18.0, arm);
        let mut x = left;
        for (v, (label, colour)) in segs.iter().zip(RANGES) {
            let width = (w - left - 20.0) * v.max(0.0) / 100.0;
            let _ = write!(
                svg,
                "<rect x=\"{x:.2}\" y=\"{y}\" width=\"{width:.2}\" height=\"24\" fill=\"{colour}\"><title>{} {label} mg/dL: {v:.1}%</title></rect>",
                esc(arm)
            );
            x += width;
        }
    }
    let legend_y = h - 12.0;
    for (i, (label, colour)) in RANGES.iter().enumerate() {
        let x = left + 110.0 * i as f64;
        let _ = write!(
            svg,
            "<rect x=\"{x}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{colour}\"/><text x=\"{}\" y=\"{legend_y}\">{label}</text>",
            legend_y - 10.0,
            x + 16.0
        );
    }
    svg.push_str("</svg>");
    let mut table = String::from(
        "<table><tr><th>arm</th><th>% &lt; 54</th><th>% 54-69</th><th>% 70-180</th><th>% \
         181-250</th><th>% &gt; 250</th></tr>",
    );
    for (arm, segs) in arms.iter().zip(&r) {
        // The TIR cell carries its exact value for the browser test.
        let _ = write!(
            table,
            "<tr><td>{a}</td><td>{:.2}</td><td>{:.2}</td><td data-arm=\"{a}\" data-tir=\"{}\">{:.2}</td><td>{:.2}</td><td>{:.2}</td></tr>",
            segs[0],
            segs[1],
            segs[2],
            segs[2],
            segs[3],
            segs[4],
            a = esc(arm)
        );
    }
    table.push_str("</table>");
    Ok(format!(
        "<section><h2>Time in ranges ({signal})</h2><figure>{svg}<figcaption>Mean % of time \
         per range over each arm's patients (the international consensus ranges).</figcaption>\
         </figure>{table}</section>"
    ))
}

fn outcome_section(arms: &[String], mean: &Means<'_>) -> Result<String, InputError> {
    let mut out =
        String::from("<section><h2>Outcomes (mean over patients)</h2><table><tr><th></th>");
    for a in arms {
        let _ = write!(out, "<th>{}</th>", esc(a));
    }
    out.push_str("</tr>");
    for (column, label) in OUTCOMES {
        let Ok(values) = mean(column) else { continue };
        let _ = write!(out, "<tr><th>{}</th>", esc(label));
        for v in values {
            let _ = write!(out, "<td>{}</td>", cell(v, 2));
        }
        out.push_str("</tr>");
    }
    out.push_str("</table></section>");
    Ok(out)
}

/// A text or float column of a compare table, by name.
fn column<'a>(t: &'a crate::table::Table, name: &str) -> &'a ColumnData {
    &t.columns
        .iter()
        .find(|c: &&Column| c.name == name)
        .expect("compare writes this column")
        .data
}

fn forest_section(run: &Path) -> Result<String, InputError> {
    let metrics = vec!["pct_70_180".to_string()];
    let runs = vec![compare::Run::read(run, &metrics)?];
    let plan = compare::plan(&runs, None, run, None)?;
    let (t, _) = compare::compare(&runs, &plan, &metrics);
    let (
        ColumnData::Text(labels),
        ColumnData::Float(diff),
        ColumnData::Float(lo),
        ColumnData::Float(hi),
        ColumnData::Float(p),
    ) = (
        column(&t, "comparison"),
        column(&t, "mean_diff"),
        column(&t, "ci95_low"),
        column(&t, "ci95_high"),
        column(&t, "t_p_bonferroni"),
    )
    else {
        unreachable!("compare's column types")
    };
    let finite: Vec<f64> = lo.iter().chain(hi.iter()).flatten().copied().collect();
    let span = finite.iter().fold(5.0_f64, |m, v| m.max(v.abs())) * 1.1;
    let (w, row_h, left, right) = (760.0, 30.0, 260.0, 740.0);
    let h = row_h * labels.len() as f64 + 50.0;
    let x = |v: f64| left + (v + span) / (2.0 * span) * (right - left);
    let mut svg = svg_open(
        "fig-forest",
        w,
        h,
        "Paired difference in time in range against the first arm, percentage points, with \
         95% confidence intervals; numbers in the table below",
    );
    let _ = write!(
        svg,
        "<line x1=\"{z:.2}\" x2=\"{z:.2}\" y1=\"5\" y2=\"{}\" stroke=\"#888\"/>",
        h - 30.0,
        z = x(0.0)
    );
    let mut table = String::from(
        "<table><tr><th>comparison</th><th>difference, points</th><th>95% CI</th><th>t p \
         (Bonferroni)</th></tr>",
    );
    for i in 0..labels.len() {
        let y = 20.0 + row_h * i as f64;
        row_label(&mut svg, left - 10.0, y + 5.0, &labels[i]);
        if let (Some(d), Some(l), Some(u)) = (diff[i], lo[i], hi[i]) {
            let _ = write!(
                svg,
                "<line x1=\"{:.2}\" x2=\"{:.2}\" y1=\"{y}\" y2=\"{y}\" stroke=\"#222\" stroke-width=\"2\"/><circle cx=\"{:.2}\" cy=\"{y}\" r=\"5\" fill=\"#1f77b4\"/>",
                x(l),
                x(u),
                x(d)
            );
        }
        let num = |v: Option<f64>| cell(v.unwrap_or(f64::NAN), 2);
        // Every digit, for a reader (or test) that checks the figure against compare.csv.
        let exact = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        let _ = write!(
            table,
            "<tr><td>{}</td><td data-diff=\"{}\">{}</td><td data-lo=\"{}\" \
             data-hi=\"{}\">[{}, {}]</td><td>{}</td></tr>",
            esc(&labels[i]),
            exact(diff[i]),
            num(diff[i]),
            exact(lo[i]),
            exact(hi[i]),
            num(lo[i]),
            num(hi[i]),
            p[i].map_or("-".into(), |p| if p >= 1e-3 {
                format!("{p:.3}")
            } else {
                format!("{p:.1e}")
            })
        );
    }
    let _ = write!(
        svg,
        "<text x=\"{:.2}\" y=\"{}\" text-anchor=\"middle\">{:+.0}</text><text x=\"{:.2}\" \
         y=\"{}\" text-anchor=\"middle\">0</text><text x=\"{:.2}\" y=\"{}\" \
         text-anchor=\"middle\">{:+.0}</text></svg>",
        x(-span),
        h - 12.0,
        -span,
        x(0.0),
        h - 12.0,
        x(span),
        h - 12.0,
        span
    );
    table.push_str("</table>");
    Ok(format!(
        "<section><h2>Paired differences in time in range</h2><figure>{svg}<figcaption>Each \
         arm minus the first, patient by patient (`trial compare`).</figcaption></figure>\
         {table}</section>"
    ))
}

fn agp_section(run: &Path) -> Result<String, InputError> {
    let traces = crate::plot::read_traces(run)?;
    let mut out = String::from("<section><h2>Ambulatory glucose profiles</h2>");
    for (i, (arm, patients)) in traces.iter().enumerate() {
        let p = agp::profile(
            patients
                .values()
                .flat_map(|t| t.minutes.iter().copied().zip(t.cgm.iter().copied())),
        );
        out.push_str(&agp_figure(i, arm, &p));
    }
    out.push_str("</section>");
    Ok(out)
}

fn agp_figure(index: usize, arm: &str, p: &agp::Profile) -> String {
    let (w, h, left, top, bottom) = (760.0, 260.0, 50.0, 10.0, 230.0);
    let (g_lo, g_hi) = (40.0, 400.0);
    let x = |bin: usize| left + (w - left - 10.0) * bin as f64 / (agp::BINS - 1) as f64;
    let y = |g: f64| bottom - (bottom - top) * (g.clamp(g_lo, g_hi) - g_lo) / (g_hi - g_lo);
    let band = |a: usize, b: usize| -> String {
        let mut d = String::new();
        let pts: Vec<usize> = (0..agp::BINS)
            .filter(|&k| p.bands[k][a].is_finite())
            .collect();
        for (j, &k) in pts.iter().enumerate() {
            let _ = write!(
                d,
                "{}{:.1},{:.1}",
                if j == 0 { "M" } else { "L" },
                x(k),
                y(p.bands[k][a])
            );
        }
        for &k in pts.iter().rev() {
            let _ = write!(d, "L{:.1},{:.1}", x(k), y(p.bands[k][b]));
        }
        d
    };
    let median: String = (0..agp::BINS)
        .filter(|&k| p.bands[k][2].is_finite())
        .enumerate()
        .map(|(j, k)| {
            format!(
                "{}{:.1},{:.1}",
                if j == 0 { "M" } else { "L" },
                x(k),
                y(p.bands[k][2])
            )
        })
        .collect();
    let id = format!("fig-agp-{index}");
    let mut svg = svg_open(
        &id,
        w,
        h,
        &format!(
            "Ambulatory glucose profile of {arm}: median, 25-75% and 5-95% of CGM by time of \
             day over {n} readings; hourly numbers in the table below",
            n = p.readings
        ),
    );
    let _ = write!(
        svg,
        "<rect x=\"{left}\" y=\"{y180:.1}\" width=\"{bw}\" height=\"{bh:.1}\" fill=\"#e8f5e9\"/>\
         <path d=\"{outer}\" fill=\"#c6dbef\"/><path d=\"{inner}\" fill=\"#6baed6\"/>\
         <path d=\"{median}\" fill=\"none\" stroke=\"#08306b\" stroke-width=\"2\"/>",
        y180 = y(180.0),
        bw = w - left - 10.0,
        bh = y(70.0) - y(180.0),
        outer = band(0, 4),
        inner = band(1, 3),
    );
    for g in [70.0, 180.0, 250.0, 400.0] {
        let _ = write!(
            svg,
            "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{g}</text>",
            left - 4.0,
            y(g) + 4.0
        );
    }
    for hour in [0, 6, 12, 18, 24] {
        let anchor = match hour {
            0 => "start",
            24 => "end",
            _ => "middle",
        };
        let _ = write!(
            svg,
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"{anchor}\">{hour:02}:00</text>",
            x((hour * 12).min(agp::BINS - 1)),
            h - 10.0
        );
    }
    svg.push_str("</svg>");
    let mut table = String::from(
        "<details><summary>hourly percentiles, mg/dL</summary><table><tr><th>time</th><th>5%</th>\
         <th>25%</th><th>50%</th><th>75%</th><th>95%</th></tr>",
    );
    for hour in 0..24 {
        let b = p.bands[hour * 12];
        let _ = write!(table, "<tr><td>{hour:02}:00</td>");
        for v in b {
            let _ = write!(table, "<td>{}</td>", cell(v, 1));
        }
        table.push_str("</tr>");
    }
    table.push_str("</table></details>");
    format!(
        "<h3>{}</h3><figure>{svg}<figcaption>Median (line), 25-75% (dark) and 5-95% (light) \
         of every reading at each 5-minute time of day; the green band is 70-180 mg/dL.\
         </figcaption></figure>{table}",
        esc(arm)
    )
}

/// An SVG figure's opening: its id, size, and the title that is its text alternative.
fn svg_open(id: &str, w: f64, h: f64, title: &str) -> String {
    format!(
        "<svg id=\"{id}\" role=\"img\" aria-labelledby=\"{id}-title\" viewBox=\"0 0 {w} {h}\" \
         width=\"{w}\" height=\"{h}\"><title id=\"{id}-title\">{}</title>",
        esc(title)
    )
}

/// A right-aligned label at the left of a figure's row.
fn row_label(svg: &mut String, x: f64, y: f64, text: &str) {
    let _ = write!(
        svg,
        "<text x=\"{x}\" y=\"{y}\" text-anchor=\"end\">{}</text>",
        esc(text)
    );
}

/// A number for a table cell, `-` when there is none.
fn cell(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "-".into()
    }
}

/// Text for HTML.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

const CSS: &str = "body{font-family:system-ui,sans-serif;max-width:820px;margin:2em auto;\
    color:#222}table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid \
    #ccc;padding:2px 8px;text-align:right}th{background:#f4f4f4;white-space:nowrap}\
    table.about td{text-align:left;word-break:break-all}svg text{font-size:12px}\
    figure{margin:0}figcaption{font-size:90%;color:#555}section{overflow-x:auto}";

/// Records script errors and each figure's drawn size (read by tests/report.rs).
const SELF_CHECK: &str = "<script>\
    var trialErrors=[];window.addEventListener('error',function(e){trialErrors.push(String(e.message));});\
    window.addEventListener('load',function(){var f=[].map.call(document.querySelectorAll('figure svg'),\
    function(s){var r=s.getBoundingClientRect();return {id:s.id,width:r.width,height:r.height};});\
    var t=[].map.call(document.querySelectorAll('[data-tir]'),function(e){return [e.dataset.arm,e.dataset.tir];});\
    document.getElementById('trial-selfcheck').textContent=JSON.stringify({errors:trialErrors,figures:f,tir:t});});\
    </script>";
