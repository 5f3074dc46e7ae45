//! What a setting is: its key, where it lives (an arm or the whole scenario), the values it
//! takes (its [`Domain`]) and how it reads and writes them. The settings themselves are
//! declared in [`super::arm_settings`] and [`super::world_settings`].

use crate::closed_loop::LoopSettings;
use crate::scenario::Arm;

/// A value of a setting.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Number(f64),
    Word(String),
    Flag(bool),
    /// A range `[low, high]` (the sensor's reporting range).
    Pair(f64, f64),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Number(v) => write!(f, "{v}"),
            Value::Word(w) => write!(f, "{w}"),
            Value::Flag(b) => write!(f, "{b}"),
            Value::Pair(lo, hi) => write!(f, "[{lo}, {hi}]"),
        }
    }
}

impl Value {
    /// The value as TOML source text (for scenario fragments).
    pub fn toml(&self) -> String {
        match self {
            Value::Number(v) if v.fract() == 0.0 && v.abs() < 1e15 => format!("{v:.1}"),
            Value::Number(v) => format!("{v}"),
            Value::Word(w) => format!("{w:?}"),
            Value::Flag(b) => b.to_string(),
            Value::Pair(lo, hi) => format!(
                "[{}, {}]",
                Value::Number(*lo).toml(),
                Value::Number(*hi).toml()
            ),
        }
    }

    /// A TOML value as a setting's value (checked against a domain later).
    pub fn from_toml(v: &toml::Value) -> Result<Value, String> {
        let number = |v: &toml::Value| match v {
            toml::Value::Integer(i) => Some(*i as f64),
            toml::Value::Float(f) => Some(*f),
            _ => None,
        };
        match v {
            toml::Value::String(s) => Ok(Value::Word(s.clone())),
            toml::Value::Boolean(b) => Ok(Value::Flag(*b)),
            toml::Value::Array(a) => match a.as_slice() {
                [lo, hi] if number(lo).is_some() && number(hi).is_some() => {
                    Ok(Value::Pair(number(lo).unwrap(), number(hi).unwrap()))
                }
                _ => Err(format!(
                    "`{v}`: expected a number, a word, true/false or [low, high]"
                )),
            },
            other => number(other).map(Value::Number).ok_or_else(|| {
                format!("`{other}`: expected a number, a word, true/false or [low, high]")
            }),
        }
    }
}

/// The values a setting takes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Domain {
    /// A real number in [lo, hi], or (lo, hi] when `lo_open`.
    Real { lo: f64, hi: f64, lo_open: bool },
    /// A whole number in [lo, hi].
    Whole { lo: i64, hi: i64 },
    /// A real number as `Real`, or the word `word` (e.g. "none": no limit).
    RealOr {
        lo: f64,
        hi: f64,
        lo_open: bool,
        word: &'static str,
    },
    /// One of these words.
    Word(&'static [&'static str]),
    /// true or false.
    Flag,
    /// A file, relative to the scenario file (not sweepable).
    Path,
    /// One of these numbers.
    Choice(&'static [f64]),
    /// A range `[low, high]` with lo <= low < high <= hi, or the word `word` (not sweepable).
    Interval {
        lo: f64,
        hi: f64,
        word: &'static str,
    },
}

impl Domain {
    /// Checks a value and brings it to the setting's form.
    pub fn check(&self, v: &Value) -> Result<Value, String> {
        let in_range = |x: f64, lo: f64, hi: f64, lo_open: bool| {
            x.is_finite() && (if lo_open { x > lo } else { x >= lo }) && x <= hi
        };
        let range_text = |lo: f64, hi: f64, lo_open: bool| {
            format!("{}{lo}, {hi}]", if lo_open { "(" } else { "[" })
        };
        // A number as typed may have hundreds of digits: messages show six significant.
        let num = crate::error::number;
        match (self, v) {
            (Domain::Real { lo, hi, lo_open }, Value::Number(x)) => {
                if in_range(*x, *lo, *hi, *lo_open) {
                    Ok(v.clone())
                } else {
                    Err(format!(
                        "{} is outside {}",
                        num(*x),
                        range_text(*lo, *hi, *lo_open)
                    ))
                }
            }
            (Domain::Whole { lo, hi }, Value::Number(x)) => {
                if x.fract() != 0.0 || !x.is_finite() {
                    Err(format!("{} is not a whole number", num(*x)))
                } else if (*lo as f64..=*hi as f64).contains(x) {
                    Ok(v.clone())
                } else {
                    Err(format!("{} is outside [{lo}, {hi}]", num(*x)))
                }
            }
            (
                Domain::RealOr {
                    lo,
                    hi,
                    lo_open,
                    word,
                },
                _,
            ) => match v {
                Value::Number(x) if in_range(*x, *lo, *hi, *lo_open) => Ok(v.clone()),
                Value::Number(x) => Err(format!(
                    "{} is outside {} (or use \"{word}\")",
                    num(*x),
                    range_text(*lo, *hi, *lo_open)
                )),
                Value::Word(w) if w == word => Ok(v.clone()),
                other => Err(format!(
                    "`{other}`: expected a number in {} or \"{word}\"",
                    range_text(*lo, *hi, *lo_open)
                )),
            },
            (Domain::Word(words), Value::Word(w)) if words.contains(&w.as_str()) => Ok(v.clone()),
            (Domain::Word(words), other) => Err(format!(
                "`{other}`: expected one of {}",
                words
                    .iter()
                    .map(|w| format!("\"{w}\""))
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
            (Domain::Flag, Value::Flag(_)) => Ok(v.clone()),
            (Domain::Choice(xs), Value::Number(x)) if xs.contains(x) => Ok(v.clone()),
            (Domain::Choice(xs), other) => Err(format!(
                "`{other}`: expected one of {}",
                Domain::Choice(xs).describe()
            )),
            (Domain::Interval { lo, hi, .. }, Value::Pair(a, b)) => {
                if a.is_finite() && b.is_finite() && lo <= a && a < b && b <= hi {
                    Ok(v.clone())
                } else {
                    Err(format!(
                        "[{a}, {b}] is not a range {lo} <= low < high <= {hi}"
                    ))
                }
            }
            (Domain::Interval { word, .. }, Value::Word(w)) if w == word => Ok(v.clone()),
            (Domain::Interval { word, .. }, other) => {
                Err(format!("`{other}`: expected [low, high] or \"{word}\""))
            }
            (Domain::Path, Value::Word(_)) => Ok(v.clone()),
            (Domain::Real { .. } | Domain::Whole { .. }, other) => {
                Err(format!("`{other}`: expected a number"))
            }
            (Domain::Flag, other) => Err(format!("`{other}`: expected true or false")),
            (Domain::Path, other) => Err(format!("`{other}`: expected a file path")),
        }
    }

    /// The domain as the README shows it.
    pub fn describe(&self) -> String {
        let range = |lo: f64, hi: f64, lo_open: bool| {
            format!("{}{lo}, {hi}]", if lo_open { "(" } else { "[" })
        };
        match self {
            Domain::Real { lo, hi, lo_open } => range(*lo, *hi, *lo_open),
            Domain::Whole { lo, hi } => format!("whole, [{lo}, {hi}]"),
            Domain::RealOr {
                lo,
                hi,
                lo_open,
                word,
            } => format!("{} or `\"{word}\"`", range(*lo, *hi, *lo_open)),
            Domain::Word(words) => words
                .iter()
                .map(|w| format!("`{w}`"))
                .collect::<Vec<_>>()
                .join(", "),
            Domain::Flag => "true, false".into(),
            Domain::Path => "file".into(),
            Domain::Choice(xs) => xs
                .iter()
                .map(|x| format!("`{x}`"))
                .collect::<Vec<_>>()
                .join(", "),
            Domain::Interval { lo, hi, word } => {
                format!("`[low, high]` within [{lo}, {hi}], or `\"{word}\"`")
            }
        }
    }

    /// Can `[[sweeps]]` and `trial calibrate` vary it?
    pub fn sweepable(&self) -> bool {
        !matches!(self, Domain::Path | Domain::Interval { .. })
    }

    /// Bounds of a numeric domain (for calibration ranges).
    pub fn numeric_bounds(&self) -> Option<(f64, f64)> {
        match *self {
            Domain::Real { lo, hi, .. } | Domain::RealOr { lo, hi, .. } => Some((lo, hi)),
            Domain::Whole { lo, hi } => Some((lo as f64, hi as f64)),
            _ => None,
        }
    }
}

/// Where a setting lives.
pub enum Scope {
    /// In each arm, `[arms.<table>] <name> = ...`.
    Arm,
    /// Scenario-wide, in the scenario's own `[<table>]`, shared by every arm (the sensor, the
    /// circadian cycle, the outcome signal). Its `get`/`set` on an arm answer `None`/refuse.
    Scenario {
        get: fn(&LoopSettings) -> Value,
        set: fn(&mut LoopSettings, &Value) -> Result<(), String>,
    },
}

/// One setting.
pub struct Setting {
    /// `table.name`: `[arms.<table>] <name> = ...` in a scenario (or `[<table>] <name>` for a
    /// scenario-wide setting).
    pub key: &'static str,
    pub scope: Scope,
    pub domain: Domain,
    pub unit: &'static str,
    pub doc: &'static str,
    /// The setting's value in `arm`, or `None` when the arm has no such setting (an MPC
    /// setting of a standard-therapy arm, a detector setting without a detector, ...).
    pub get: fn(&Arm) -> Option<Value>,
    /// Writes a checked value; `Err` says why it does not apply to this arm.
    pub set: fn(&mut Arm, &Value) -> Result<(), String>,
}

impl Setting {
    pub fn is_scenario_wide(&self) -> bool {
        matches!(self.scope, Scope::Scenario { .. })
    }

    /// Does the setting act on this arm of a scenario? (A scenario-wide one acts on all.)
    pub fn acts_on(&self, arm: &Arm) -> bool {
        self.is_scenario_wide() || (self.get)(arm).is_some()
    }

    /// The value in force: the scenario's for a scenario-wide setting, else the first arm's
    /// that has it.
    pub fn value_in(&self, loop_settings: &LoopSettings, arms: &[Arm]) -> Option<Value> {
        match self.scope {
            Scope::Scenario { get, .. } => Some(get(loop_settings)),
            Scope::Arm => arms.iter().find_map(|a| (self.get)(a)),
        }
    }

    /// Writes a checked value of a scenario-wide setting; `Err` for an arm setting.
    pub fn set_scenario(&self, s: &mut LoopSettings, v: &Value) -> Result<(), String> {
        match self.scope {
            Scope::Scenario { set, .. } => set(s, v),
            Scope::Arm => Err(format!(
                "`{}` is set per arm, under [arms.{}]",
                self.key,
                self.table()
            )),
        }
    }

    pub fn table(&self) -> &'static str {
        self.key.split('.').next().expect("keys are table.name")
    }
    pub fn name(&self) -> &'static str {
        self.key.split_once('.').expect("keys are table.name").1
    }
}

pub(crate) fn number(v: &Value) -> f64 {
    match v {
        Value::Number(x) => *x,
        _ => unreachable!("checked against a numeric domain"),
    }
}

pub(crate) fn word(v: &Value) -> &str {
    match v {
        Value::Word(w) => w,
        _ => unreachable!("checked against a word domain"),
    }
}

pub(crate) fn flag(v: &Value) -> bool {
    matches!(v, Value::Flag(true))
}

/// The member of `all` whose name is the checked word `v`.
pub(crate) fn named<T: Copy>(all: &[T], name: fn(T) -> &'static str, v: &Value) -> T {
    *all.iter()
        .find(|x| name(**x) == word(v))
        .expect("checked against the domain")
}

pub(crate) const fn real(lo: f64, hi: f64) -> Domain {
    Domain::Real {
        lo,
        hi,
        lo_open: false,
    }
}

pub(crate) const fn positive(hi: f64) -> Domain {
    Domain::Real {
        lo: 0.0,
        hi,
        lo_open: true,
    }
}
