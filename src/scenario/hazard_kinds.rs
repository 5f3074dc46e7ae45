//! Every hazard kind, declared once (docs/hazards.md's "Kinds" table is this module's
//! `markdown_table`, a test keeps them equal): its name, what its magnitude is and the values
//! it takes (a [`Domain`] of the settings registry, plus a rule the domain cannot say), an
//! optional extra field, whether it has a timing, what it does, and how its [`HazardKind`] is
//! built. The `[[hazards]]` checker
//! (`super::hazards`) reads nothing else about a kind.

use super::settings::{Domain, Value, positive, real};
use crate::closed_loop::hazards::HazardKind;
use crate::units::CONTROL_PERIOD_MIN;

/// A kind's magnitude: what it is and its values.
pub struct Magnitude {
    /// What it is, with its unit ("drop, mg/dL").
    pub what: &'static str,
    pub domain: Domain,
    /// A rule beyond the domain, as text (", not 0"); the builder enforces it.
    pub rule: &'static str,
}

/// A field of the entry that one kind takes besides the magnitude.
pub struct Extra {
    pub field: &'static str,
    pub domain: Domain,
    /// What it is, for the kind table.
    pub what: &'static str,
}

/// One hazard kind.
pub struct KindEntry {
    pub name: &'static str,
    /// None: the kind takes no magnitude.
    pub magnitude: Option<Magnitude>,
    pub extra: Option<Extra>,
    /// Does an entry give a timing and a duration? (The day-to-day kinds span the run.)
    pub timed: bool,
    /// The duration when the entry gives none (None: the entry must give one).
    pub default_duration_min: Option<u32>,
    /// What it does, for docs/hazards.md.
    pub doc: &'static str,
    /// The kind from a magnitude in its domain (0 when it takes none) and the extra field
    /// (when given, in its domain); `Err` for the rule beyond the domain.
    pub build: fn(f64, Option<f64>) -> Result<HazardKind, String>,
}

impl KindEntry {
    /// The magnitude as the table and the messages state it ("" when it takes none).
    pub fn magnitude_text(&self) -> String {
        self.magnitude.as_ref().map_or(String::new(), |m| {
            format!("{}, {}{}", m.what, m.domain.describe(), m.rule)
        })
    }

    /// Checks a magnitude (in its domain, then the kind's rule) and an extra value, and
    /// builds the kind. `Err((field, why))`.
    pub fn kind(
        &self,
        magnitude: Option<f64>,
        extra: Option<f64>,
    ) -> Result<HazardKind, (&'static str, String)> {
        let m = match (&self.magnitude, magnitude) {
            (Some(spec), Some(v)) => {
                spec.domain.check(&Value::Number(v)).map_err(|_| {
                    (
                        "magnitude",
                        format!("{}: {}", crate::error::number(v), self.magnitude_text()),
                    )
                })?;
                v
            }
            _ => 0.0,
        };
        if let (Some(e), Some(v)) = (&self.extra, extra) {
            e.domain
                .check(&Value::Number(v))
                .map_err(|why| (e.field, why))?;
        }
        (self.build)(m, extra).map_err(|why| ("magnitude", why))
    }
}

/// The kind named `name`.
pub fn find(name: &str) -> Option<&'static KindEntry> {
    KINDS.iter().find(|k| k.name == name)
}

/// Refuses 0 (a magnitude that changes nothing).
fn not_zero(v: f64, kind: HazardKind) -> Result<HazardKind, String> {
    if v == 0.0 {
        Err(format!("{v}: changes nothing"))
    } else {
        Ok(kind)
    }
}

/// A kind without a magnitude.
const fn bare(
    name: &'static str,
    doc: &'static str,
    build: fn(f64, Option<f64>) -> Result<HazardKind, String>,
) -> KindEntry {
    KindEntry {
        name,
        magnitude: None,
        extra: None,
        timed: true,
        default_duration_min: None,
        doc,
        build,
    }
}

/// A timed kind with a magnitude and no extra field.
const fn sized(
    name: &'static str,
    what: &'static str,
    domain: Domain,
    rule: &'static str,
    doc: &'static str,
    build: fn(f64, Option<f64>) -> Result<HazardKind, String>,
) -> KindEntry {
    KindEntry {
        name,
        magnitude: Some(Magnitude { what, domain, rule }),
        extra: None,
        timed: true,
        default_duration_min: None,
        doc,
        build,
    }
}

/// A day-to-day kind: a coefficient of variation, spanning the run.
const fn day_to_day(
    name: &'static str,
    doc: &'static str,
    build: fn(f64, Option<f64>) -> Result<HazardKind, String>,
) -> KindEntry {
    KindEntry {
        name,
        magnitude: Some(Magnitude {
            what: "coefficient of variation",
            domain: positive(0.5),
            rule: "",
        }),
        extra: None,
        timed: false,
        default_duration_min: None,
        doc,
        build,
    }
}

/// Every kind, in docs/hazards.md's order.
pub(crate) static KINDS: &[KindEntry] = &[
    sized(
        "sensor_compression_low",
        "drop, mg/dL",
        positive(200.0),
        "",
        "the reading the controller gets is lower by the drop (a sensor pressed under a \
         sleeping body)",
        |v, _| Ok(HazardKind::SensorCompressionLow { drop_mg_dl: v }),
    ),
    sized(
        "sensor_drift",
        "bias at the window's end, mg/dL",
        real(-200.0, 200.0),
        ", not 0",
        "a bias growing linearly from 0 at the window's start",
        |v, _| not_zero(v, HazardKind::SensorDrift { end_bias_mg_dl: v }),
    ),
    KindEntry {
        name: "sensor_calibration",
        magnitude: Some(Magnitude {
            what: "gain",
            domain: real(0.5, 2.0),
            rule: "",
        }),
        extra: Some(Extra {
            field: "offset_mg_dl",
            domain: real(-100.0, 100.0),
            what: "offset, mg/dL (default 0)",
        }),
        timed: true,
        default_duration_min: None,
        doc: "reading = gain x reading + offset",
        build: |gain, offset| {
            let offset_mg_dl = offset.unwrap_or(0.0);
            if gain == 1.0 && offset_mg_dl == 0.0 {
                return Err("a gain of 1 and no offset change nothing".into());
            }
            Ok(HazardKind::SensorCalibration { gain, offset_mg_dl })
        },
    },
    sized(
        "sensor_noise_burst",
        "noise SD, mg/dL",
        positive(100.0),
        "",
        "Gaussian noise added to each reading (seeded per patient)",
        |v, _| Ok(HazardKind::SensorNoiseBurst { sd_mg_dl: v }),
    ),
    bare(
        "sensor_stuck",
        "the reading stays at the window's first reading",
        |_, _| Ok(HazardKind::SensorStuck),
    ),
    bare(
        "sensor_dropout",
        "no reading: the controller gets NaN (an outside controller `null`), the trace's CGM \
         is empty and the outcomes count the period as a missing sample; the MPC gives basal \
         while its estimator runs on the model alone and its detector stays silent until its \
         window is whole again; pump therapy gives no correction; no rescue is decided",
        |_, _| Ok(HazardKind::SensorDropout),
    ),
    KindEntry {
        name: "pump_occlusion",
        magnitude: None,
        extra: Some(Extra {
            field: "alarm_after_u",
            domain: positive(50.0),
            what: "units missed before the alarm (optional)",
        }),
        timed: true,
        default_duration_min: None,
        doc: "no insulin reaches the body; with an alarm, the occlusion ends after the period \
              in which the units missed reach `alarm_after_u` (the user changes the set)",
        build: |_, alarm_after_u| Ok(HazardKind::PumpOcclusion { alarm_after_u }),
    },
    sized(
        "pump_partial_delivery",
        "fraction delivered",
        real(0.0, 1.0),
        ", below 1",
        "each insulin dose reaches the body times the fraction",
        |v, _| {
            if v < 1.0 {
                Ok(HazardKind::PumpPartial { fraction: v })
            } else {
                Err(format!("{v}: a fraction below 1 (1 delivers everything)"))
            }
        },
    ),
    bare(
        "pramlintide_pump_failure",
        "no pramlintide reaches the body",
        |_, _| Ok(HazardKind::PramlintidePumpFailure),
    ),
    bare(
        "bolus_missed",
        "announcements made in the window are not made (announced arms)",
        |_, _| Ok(HazardKind::BolusMissed),
    ),
    bare(
        "bolus_doubled",
        "announcements made in the window are made twice",
        |_, _| Ok(HazardKind::BolusDoubled),
    ),
    sized(
        "carbs_misestimated",
        "relative error",
        real(-0.9, 2.0),
        ", not 0",
        "announcements made in the window state (1 + error) x the carbohydrate",
        |v, _| not_zero(v, HazardKind::CarbsMisestimated { relative_error: v }),
    ),
    bare(
        "meal_skipped",
        "meals starting in the window are not eaten; their announcements (and so their \
         boluses, and a fixed-ratio arm's pramlintide with them) stay",
        |_, _| Ok(HazardKind::MealSkipped),
    ),
    sized(
        "meal_delayed",
        "delay, min",
        Domain::Whole { lo: 5, hi: 240 },
        ", a multiple of 5",
        "meals starting in the window are eaten that much later (past the run's end: not at \
         all); announcements stay",
        |v, _| {
            if v % f64::from(CONTROL_PERIOD_MIN) == 0.0 {
                Ok(HazardKind::MealDelayed {
                    delay_min: v as u32,
                })
            } else {
                Err(format!("{v}: a multiple of {CONTROL_PERIOD_MIN} minutes"))
            }
        },
    ),
    KindEntry {
        default_duration_min: Some(CONTROL_PERIOD_MIN),
        ..sized(
            "unlogged_snack",
            "carbohydrate, g",
            positive(200.0),
            "",
            "eaten at each window's start, never announced (`duration_min` may be left out: \
             5 minutes)",
            |v, _| Ok(HazardKind::UnloggedSnack { carbs_g: v }),
        )
    },
    day_to_day(
        "insulin_sensitivity_daily",
        "the body's insulin sensitivity is multiplied each day by a factor drawn log-normal \
         with mean 1 and that CV, bounded to [0.5, 2] (times the circadian factor when \
         `[circadian]` is on); the same draw as `variability.sensitivity_daily_cv` \
         (docs/model.md); no timing, no duration",
        |cv, _| Ok(HazardKind::SensitivityDayToDay { cv }),
    ),
    day_to_day(
        "meal_absorption_daily",
        "the meal gut's transfer rates are multiplied each day by a factor drawn the same \
         way: the OHSU model's 1/tmax_G (the rescue gut keeps its own), UVA/Padova's kmax, \
         kmin and kabs (one stomach, so rescues too); pramlintide's slowing applies on top; \
         no timing, no duration",
        |cv, _| Ok(HazardKind::AbsorptionDayToDay { cv }),
    ),
];

/// docs/hazards.md's kind table.
#[cfg(test)]
fn markdown_table() -> String {
    let mut out = String::from("| kind | magnitude | what it does |\n|---|---|---|\n");
    for k in KINDS {
        let mut magnitude = match k.magnitude_text() {
            m if m.is_empty() => "-".to_string(),
            m => m,
        };
        if let Some(e) = &k.extra {
            magnitude.push_str(&format!(
                "; `{}`: {}, {}",
                e.field,
                e.what,
                e.domain.describe()
            ));
        }
        out.push_str(&format!("| `{}` | {magnitude} | {} |\n", k.name, k.doc));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_builds_in_its_domain_and_refuses_outside_it_and_its_rule() {
        // (kind, a magnitude it takes, one outside its domain, one its rule refuses)
        let cases: [(&str, f64, f64, Option<f64>); 9] = [
            ("sensor_compression_low", 40.0, 0.0, None),
            ("sensor_drift", -30.0, 201.0, Some(0.0)),
            ("sensor_calibration", 1.2, 2.5, Some(1.0)),
            ("sensor_noise_burst", 10.0, 101.0, None),
            ("pump_partial_delivery", 0.5, -0.1, Some(1.0)),
            ("carbs_misestimated", 0.3, -0.95, Some(0.0)),
            ("meal_delayed", 30.0, 245.0, Some(32.0)),
            ("unlogged_snack", 20.0, 0.0, None),
            ("insulin_sensitivity_daily", 0.2, 0.6, None),
        ];
        for (name, ok, outside, ruled) in cases {
            let k = find(name).unwrap();
            assert!(k.kind(Some(ok), None).is_ok(), "{name} {ok}");
            let (field, why) = k.kind(Some(outside), None).unwrap_err();
            assert_eq!(field, "magnitude");
            assert!(why.contains(&k.magnitude_text()), "{why}");
            if let Some(r) = ruled {
                assert_eq!(
                    k.kind(Some(r), None).unwrap_err().0,
                    "magnitude",
                    "{name} {r}"
                );
            }
        }
        assert_eq!(
            find("meal_delayed").unwrap().kind(Some(30.0), None),
            Ok(HazardKind::MealDelayed { delay_min: 30 })
        );
        let cal = find("sensor_calibration").unwrap();
        assert_eq!(
            cal.kind(Some(1.0), Some(5.0)),
            Ok(HazardKind::SensorCalibration {
                gain: 1.0,
                offset_mg_dl: 5.0
            })
        );
        assert_eq!(
            cal.kind(Some(1.1), Some(101.0)).unwrap_err().0,
            "offset_mg_dl"
        );
        let occlusion = find("pump_occlusion").unwrap();
        assert_eq!(
            occlusion.kind(None, Some(0.0)).unwrap_err().0,
            "alarm_after_u"
        );
        assert_eq!(
            occlusion.kind(None, None),
            Ok(HazardKind::PumpOcclusion {
                alarm_after_u: None
            })
        );
    }

    #[test]
    fn names_are_unique_and_only_the_day_to_day_kinds_span_the_run() {
        for (i, k) in KINDS.iter().enumerate() {
            assert!(KINDS[..i].iter().all(|o| o.name != k.name), "{}", k.name);
            assert_eq!(k.timed, !k.name.ends_with("_daily"), "{}", k.name);
        }
    }

    #[test]
    fn the_docs_kind_table_is_this_registry() {
        let docs = include_str!("../../docs/hazards.md");
        let start = docs.find("<!-- kinds:start -->\n").expect("start marker") + 21;
        let end = docs.find("<!-- kinds:end -->").expect("end marker");
        assert!(
            docs[start..end] == markdown_table(),
            "docs/hazards.md's kind table differs from hazard_kinds::markdown_table():\n{}",
            markdown_table()
        );
    }
}
