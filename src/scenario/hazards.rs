//! `[[hazards]]` and `[safety]` of a scenario, checked (docs/hazards.md): a known kind with
//! the magnitude it takes in its range, one timing on the 5-minute grid within the run, a
//! duration, patients in the cohort, and no two occurrences of one kind overlapping for a
//! patient. `[safety] design` then gives each arm its hazards: none, all, or one at a time.

use super::Arm;
use super::hazard_kinds::{self, KindEntry};
use super::spec::{HazardSpec, SafetyDesign, SafetySpec};
use crate::bail_at;
use crate::closed_loop::hazards::{Hazard, HazardKind, HazardPlan, MAX_HAZARDS, Timing};
use crate::cohort::VirtualPatient;
use crate::error::InputError;
use crate::toml_input::TomlSource;
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};
use std::path::Path;
use toml::Spanned;

/// The longest occurrence, minutes (a week).
const MAX_DURATION_MIN: u32 = 7 * MIN_PER_DAY;
/// The most random occurrences per day.
const MAX_RATE_PER_DAY: f64 = 24.0;
/// The arm name of every hazard together under `[safety] design = "together"`.
pub(crate) const ALL_HAZARDS: &str = "all";

/// A hazard arm of a `[safety]` design, as data (run.json and shard.json carry it for `trial
/// safety`): the arm, the arm it copies without hazards (its baseline), and the hazard it
/// adds (a hazard's name, or [`ALL_HAZARDS`]).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HazardArm {
    pub arm: String,
    pub baseline: String,
    pub hazard: String,
}

/// The hazard arms of a scenario's arms, in their order.
pub fn hazard_arms(arms: &[Arm]) -> Vec<HazardArm> {
    arms.iter().filter_map(|a| a.hazard_arm.clone()).collect()
}

/// The checked hazards of `specs`; `days` is the longest simulation of any patient.
pub fn plan(
    path: &Path,
    text: &str,
    specs: &[Spanned<HazardSpec>],
    patients: &[VirtualPatient],
    days: u32,
) -> Result<HazardPlan, InputError> {
    let src = TomlSource::new(path, text).under("hazards");
    let horizon_min = days * MIN_PER_DAY;
    let mut plan = HazardPlan::default();
    for (i, entry) in specs.iter().enumerate() {
        if i == MAX_HAZARDS {
            bail_at!(src, entry, "kind", "more than {MAX_HAZARDS} hazards");
        }
        let h = hazard(&src, entry.get_ref(), patients, horizon_min)?;
        if plan.hazards.iter().any(|o| o.name == h.name) {
            let at_name = entry.get_ref().name.as_ref();
            let why = format!(
                "two hazards are named `{}`: name each (`name = ...`)",
                h.name
            );
            return Err(match at_name {
                Some(n) => src.error(n, "name", why),
                None => src.error(&entry.get_ref().kind, "name", why),
            });
        }
        if let Some((other, patient)) = overlapping(&plan, &h, patients, horizon_min) {
            let e = entry.get_ref();
            let (field, span) = match (&e.start_min, &e.daily_at_min) {
                (Some(s), _) => ("start_min", s.span()),
                (None, Some(d)) => ("daily_at_min", d.span()),
                (None, None) => ("kind", e.kind.span()),
            };
            return Err(src.error_in(
                span,
                field,
                format!(
                    "hazard `{}` overlaps `{other}`, of the same kind, for patient `{patient}`: \
                     one occurrence of a kind at a time",
                    h.name
                ),
            ));
        }
        plan.hazards.push(h);
    }
    Ok(plan)
}

fn hazard(
    src: &TomlSource<'_>,
    e: &HazardSpec,
    patients: &[VirtualPatient],
    horizon_min: u32,
) -> Result<Hazard, InputError> {
    let kind_name = e.kind.get_ref().as_str();
    let Some(entry) = hazard_kinds::find(kind_name) else {
        let names: Vec<&str> = hazard_kinds::KINDS.iter().map(|k| k.name).collect();
        bail_at!(
            src,
            &e.kind,
            "kind",
            "unknown kind `{kind_name}`: one of {}",
            names.join(", ")
        );
    };
    let name = match &e.name {
        Some(n) => {
            let ok = super::arms::valid_name(n.get_ref()) && n.get_ref() != ALL_HAZARDS;
            if !ok {
                bail_at!(
                    src,
                    n,
                    "name",
                    "`{}`: letters, digits, `_-.`, starting with a letter or digit, and not \
                         `{ALL_HAZARDS}`",
                    n.get_ref()
                );
            }
            n.get_ref().clone()
        }
        None => kind_name.to_string(),
    };
    let timing = timing(src, e, entry, horizon_min)?;
    let duration_min = duration(src, e, entry, timing, horizon_min)?;
    let kind = kind(src, e, entry)?;
    let patients = super::patient_ids(
        src.path,
        src.text,
        e.patients.as_ref(),
        "hazards.patients",
        patients,
    )?;
    Ok(Hazard {
        name,
        kind,
        timing,
        duration_min,
        patients,
    })
}

/// The entry's timing: exactly one for a timed kind, none for the whole-run kinds.
fn timing(
    src: &TomlSource<'_>,
    e: &HazardSpec,
    entry: &KindEntry,
    horizon_min: u32,
) -> Result<Timing, InputError> {
    let kind_name = entry.name;
    let given: Vec<&str> = [
        ("start_min", e.start_min.is_some()),
        ("daily_at_min", e.daily_at_min.is_some()),
        ("rate_per_day", e.rate_per_day.is_some()),
    ]
    .into_iter()
    .filter_map(|(k, g)| g.then_some(k))
    .collect();
    if !entry.timed {
        if let Some(k) = given.first() {
            bail_at!(
                src,
                &e.kind,
                k,
                "`{kind_name}` spans the whole run: leave out {}",
                given.join(", ")
            );
        }
        return Ok(Timing::WholeRun);
    }
    if given.len() != 1 {
        bail_at!(
            src,
            &e.kind,
            "start_min",
            "give exactly one of start_min, daily_at_min, rate_per_day (this entry has {})",
            if given.is_empty() {
                "none".to_string()
            } else {
                given.join(", ")
            }
        );
    }
    if let Some(s) = &e.start_min {
        let v = *s.get_ref();
        if v % CONTROL_PERIOD_MIN != 0 || v >= horizon_min {
            bail_at!(
                src,
                s,
                "start_min",
                "{v}: use a multiple of {CONTROL_PERIOD_MIN} below the simulation's length \
                     ({horizon_min} min)"
            );
        }
        Ok(Timing::At(v))
    } else if let Some(s) = &e.daily_at_min {
        let v = *s.get_ref();
        if v % CONTROL_PERIOD_MIN != 0 || v >= MIN_PER_DAY {
            bail_at!(
                src,
                s,
                "daily_at_min",
                "{v}: a minute of the day, a multiple of {CONTROL_PERIOD_MIN} below {MIN_PER_DAY}"
            );
        }
        Ok(Timing::Daily(v))
    } else {
        let s = e.rate_per_day.as_ref().expect("one timing");
        let v = *s.get_ref();
        if !(v > 0.0 && v <= MAX_RATE_PER_DAY) {
            bail_at!(
                src,
                s,
                "rate_per_day",
                "{v}: occurrences per day in (0, {MAX_RATE_PER_DAY}]"
            );
        }
        Ok(Timing::Random(v))
    }
}

/// Each occurrence's length: the run for a whole-run kind, else the entry's (or the kind's
/// default).
fn duration(
    src: &TomlSource<'_>,
    e: &HazardSpec,
    entry: &KindEntry,
    timing: Timing,
    horizon_min: u32,
) -> Result<u32, InputError> {
    let kind_name = entry.name;
    match (&e.duration_min, entry.timed) {
        (Some(d), false) => {
            bail_at!(
                src,
                d,
                "duration_min",
                "`{kind_name}` spans the whole run: leave out duration_min"
            );
        }
        (None, false) => Ok(horizon_min),
        (None, true) => entry.default_duration_min.ok_or_else(|| {
            src.error(
                &e.kind,
                "duration_min",
                format!("`{kind_name}` needs duration_min, minutes"),
            )
        }),
        (Some(d), true) => {
            let v = *d.get_ref();
            if v == 0 || v % CONTROL_PERIOD_MIN != 0 || v > MAX_DURATION_MIN {
                bail_at!(
                    src,
                    d,
                    "duration_min",
                    "{v}: use a multiple of {CONTROL_PERIOD_MIN} in [{CONTROL_PERIOD_MIN}, \
                         {MAX_DURATION_MIN}]"
                );
            }
            if matches!(timing, Timing::Daily(_)) && v >= MIN_PER_DAY {
                bail_at!(
                    src,
                    d,
                    "duration_min",
                    "{v}: a daily hazard lasting a day or more overlaps itself"
                );
            }
            Ok(v)
        }
    }
}

/// The kind with its magnitude and extra field, checked by the kind's entry.
fn kind(src: &TomlSource<'_>, e: &HazardSpec, entry: &KindEntry) -> Result<HazardKind, InputError> {
    let kind_name = entry.name;
    // The extra fields belong to one kind each.
    for (field, value) in [
        ("offset_mg_dl", e.offset_mg_dl.as_ref()),
        ("alarm_after_u", e.alarm_after_u.as_ref()),
    ] {
        if let Some(v) = value
            && entry.extra.as_ref().is_none_or(|x| x.field != field)
        {
            let owner = hazard_kinds::KINDS
                .iter()
                .find(|k| k.extra.as_ref().is_some_and(|x| x.field == field))
                .map_or("", |k| k.name);
            bail_at!(src, v, field, "only `{owner}` takes {field}");
        }
    }
    let extra = e.offset_mg_dl.as_ref().or(e.alarm_after_u.as_ref());
    match (&e.magnitude, &entry.magnitude) {
        (Some(m), None) => {
            bail_at!(src, m, "magnitude", "`{kind_name}` takes no magnitude");
        }
        (None, Some(_)) => {
            bail_at!(
                src,
                &e.kind,
                "magnitude",
                "`{kind_name}` needs a magnitude: {}",
                entry.magnitude_text()
            );
        }
        _ => {}
    }
    entry
        .kind(
            e.magnitude.as_ref().map(|m| *m.get_ref()),
            extra.map(|x| *x.get_ref()),
        )
        .map_err(|(field, why)| {
            let at = match field {
                "magnitude" => e.magnitude.as_ref().or(extra),
                _ => extra,
            };
            match at {
                Some(v) => src.error(v, field, why),
                None => src.error(&e.kind, field, why),
            }
        })
}

/// A hazard of the same kind at fixed times in `plan` whose occurrences overlap `h`'s for a
/// patient both concern: its name and that patient. Random occurrences are drawn per patient
/// and never overlap their own kind's entry; they are not checked against others.
fn overlapping(
    plan: &HazardPlan,
    h: &Hazard,
    patients: &[VirtualPatient],
    horizon_min: u32,
) -> Option<(String, String)> {
    if matches!(h.timing, Timing::Random(_)) {
        return None;
    }
    let mine = h.windows(0, 0, horizon_min);
    plan.hazards
        .iter()
        .filter(|o| std::mem::discriminant(&o.kind) == std::mem::discriminant(&h.kind))
        .filter(|o| !matches!(o.timing, Timing::Random(_)))
        .find_map(|o| {
            let theirs = o.windows(0, 0, horizon_min);
            let overlaps = mine
                .iter()
                .any(|a| theirs.iter().any(|b| a.0 < b.1 && b.0 < a.1));
            if !overlaps {
                return None;
            }
            patients
                .iter()
                .find(|p| h.applies_to(&p.id) && o.applies_to(&p.id))
                .map(|p| (o.name.clone(), p.id.clone()))
        })
}

/// Gives each arm its hazards: with no `[safety]`, every arm all of them; with `design =
/// "together"`, each arm `A` without and a copy `A+all` with all of them; with `"each"`,
/// `A` without and a copy `A+<name>` per hazard with that one alone.
pub(crate) fn assign(
    path: &Path,
    text: &str,
    arms: Vec<Arm>,
    plan: &HazardPlan,
    safety: Option<&Spanned<SafetySpec>>,
) -> Result<Vec<Arm>, InputError> {
    let src = TomlSource::new(path, text);
    let Some(safety) = safety else {
        return Ok(arms
            .into_iter()
            .map(|a| Arm {
                hazards: plan.clone(),
                ..a
            })
            .collect());
    };
    if plan.is_empty() {
        return Err(src.error(
            safety,
            "safety",
            "[safety] needs at least one [[hazards]]".into(),
        ));
    }
    let variants: Vec<(String, HazardPlan)> = match safety.get_ref().design.get_ref() {
        SafetyDesign::Together => vec![(ALL_HAZARDS.to_string(), plan.clone())],
        SafetyDesign::Each => plan
            .hazards
            .iter()
            .map(|h| {
                (
                    h.name.clone(),
                    HazardPlan {
                        hazards: vec![h.clone()],
                    },
                )
            })
            .collect(),
    };
    // Each baseline, then its hazard arms.
    let mut out = Vec::new();
    for arm in arms {
        for (suffix, hazards) in &variants {
            let name = format!("{}+{suffix}", arm.name);
            out.push(Arm {
                hazard_arm: Some(HazardArm {
                    arm: name.clone(),
                    baseline: arm.name.clone(),
                    hazard: suffix.clone(),
                }),
                name,
                hazards: hazards.clone(),
                ..arm.clone()
            });
        }
        let at = out.len() - variants.len();
        out.insert(
            at,
            Arm {
                hazards: HazardPlan::default(),
                ..arm
            },
        );
    }
    Ok(out)
}
