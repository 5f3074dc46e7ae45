//! Every arm setting, declared once (`[arms.<table>] <name> = ...`): the MPC's, the meal
//! detector's and its dosing, the pramlintide delivery, standard therapy, announcements.

use super::setting::{Domain, Scope, Setting, Value, flag, named, number, positive, real, word};
use crate::closed_loop::controller::mpc::IobCurve;
use crate::closed_loop::controller::mpc::dosing::TwinStart;
use crate::closed_loop::controller::mpc::dosing::{DetectionDose, TwinModel};
use crate::closed_loop::controller::mpc::linearize::Linearization;
use crate::closed_loop::controller::mpc::meal_bolus::MealBolusRule;
use crate::scenario::{Arm, ControllerConfig, PramlintideArm};

fn number_or_none(v: &Value) -> Option<f64> {
    match v {
        Value::Number(x) => Some(*x),
        _ => None,
    }
}

fn some_number_or(v: Option<f64>, word: &str) -> Value {
    v.map_or_else(|| Value::Word(word.into()), Value::Number)
}

fn mpc(arm: &Arm) -> Option<&crate::closed_loop::controller::MpcSettings> {
    match &arm.controller {
        ControllerConfig::Mpc(m) => Some(m),
        _ => None,
    }
}

fn mpc_mut(arm: &mut Arm) -> Result<&mut crate::closed_loop::controller::MpcSettings, String> {
    match &mut arm.controller {
        ControllerConfig::Mpc(m) => Ok(m),
        _ => Err("only used with controller = \"mpc\"".into()),
    }
}

fn mdd(arm: &Arm) -> Option<&crate::closed_loop::controller::mpc::MddSettings> {
    mpc(arm).and_then(|m| m.mdd.as_ref())
}

fn mdd_mut(arm: &mut Arm) -> Result<&mut crate::closed_loop::controller::mpc::MddSettings, String> {
    mpc_mut(arm)?
        .mdd
        .as_mut()
        .ok_or_else(|| "the arm has no meal detector ([arms.mdd] model = ...)".into())
}

fn standard(arm: &Arm) -> Option<&crate::closed_loop::controller::StandardTherapySettings> {
    match &arm.controller {
        ControllerConfig::StandardTherapy(s) => Some(s),
        _ => None,
    }
}

fn standard_mut(
    arm: &mut Arm,
) -> Result<&mut crate::closed_loop::controller::StandardTherapySettings, String> {
    match &mut arm.controller {
        ControllerConfig::StandardTherapy(s) => Ok(s),
        _ => Err("only used with controller = \"standard_therapy\"".into()),
    }
}

/// Every arm setting. Order: the README's.
pub static ARM_SETTINGS: &[Setting] = &[
    Setting {
        key: "announce.fraction",
        scope: Scope::Arm,
        domain: real(0.0, 1.0),
        unit: "",
        doc: "probability that a meal is announced (1 all, 0 none)",
        get: |a| Some(Value::Number(a.announce.fraction)),
        set: |a, v| {
            a.announce.fraction = number(v);
            Ok(())
        },
    },
    Setting {
        key: "announce.delay_min",
        scope: Scope::Arm,
        domain: Domain::Whole { lo: 0, hi: 1440 },
        unit: "min",
        doc: "minutes between the meal and its announcement",
        get: |a| Some(Value::Number(f64::from(a.announce.delay_min))),
        set: |a, v| {
            a.announce.delay_min = number(v) as u32;
            Ok(())
        },
    },
    Setting {
        key: "standard_therapy.correction",
        scope: Scope::Arm,
        domain: Domain::Flag,
        unit: "",
        doc: "add max(0, (CGM - target) / CF) to meal boluses",
        get: |a| standard(a).map(|s| Value::Flag(s.correction)),
        set: |a, v| {
            standard_mut(a)?.correction = flag(v);
            Ok(())
        },
    },
    Setting {
        key: "standard_therapy.less_on_board",
        scope: Scope::Arm,
        domain: Domain::Flag,
        unit: "",
        doc: "the bolus calculator subtracts insulin on board (above basal, 4 h linear) from \
              meal + correction, at least 0, as modern pumps' calculators do",
        get: |a| standard(a).map(|s| Value::Flag(s.less_on_board)),
        set: |a, v| {
            standard_mut(a)?.less_on_board = flag(v);
            Ok(())
        },
    },
    Setting {
        key: "standard_therapy.correction_target_mg_dl",
        scope: Scope::Arm,
        domain: real(70.0, 250.0),
        unit: "mg/dL",
        doc: "target of that correction",
        get: |a| standard(a).map(|s| Value::Number(s.correction_target_mg_dl)),
        set: |a, v| {
            standard_mut(a)?.correction_target_mg_dl = number(v);
            Ok(())
        },
    },
    Setting {
        key: "pramlintide.delivery",
        scope: Scope::Arm,
        domain: Domain::Word(&["none", "fixed_ratio", "basal", "independent"]),
        unit: "",
        doc: "`fixed_ratio`: `mcg_per_u` per delivered U; `basal`: `mcg_per_h_per_u_h` x the \
              patient's basal U/h; `independent`: the MPC decides (needs `mpc.model = \"aware\"`)",
        get: |a| {
            Some(Value::Word(
                match a.pramlintide {
                    PramlintideArm::None => "none",
                    PramlintideArm::FixedRatio { .. } => "fixed_ratio",
                    PramlintideArm::Basal { .. } => "basal",
                    PramlintideArm::Independent => "independent",
                }
                .into(),
            ))
        },
        set: |a, v| {
            a.pramlintide = match word(v) {
                "none" => PramlintideArm::None,
                "fixed_ratio" => PramlintideArm::FixedRatio {
                    mcg_per_u: CO_FORMULATION,
                },
                // The rate must follow (checked when the arm is complete).
                "basal" => PramlintideArm::Basal {
                    mcg_per_h_per_u_h: f64::NAN,
                },
                _ => PramlintideArm::Independent,
            };
            Ok(())
        },
    },
    Setting {
        key: "pramlintide.mcg_per_u",
        scope: Scope::Arm,
        domain: positive(30.0),
        unit: "mcg/U",
        doc: "fixed ratio: pramlintide per delivered unit of insulin",
        get: |a| match a.pramlintide {
            PramlintideArm::FixedRatio { mcg_per_u } => Some(Value::Number(mcg_per_u)),
            _ => None,
        },
        set: |a, v| match &mut a.pramlintide {
            PramlintideArm::FixedRatio { mcg_per_u } => {
                *mcg_per_u = number(v);
                Ok(())
            }
            _ => Err("only used with delivery = \"fixed_ratio\"".into()),
        },
    },
    Setting {
        key: "pramlintide.mcg_per_h_per_u_h",
        scope: Scope::Arm,
        domain: positive(100.0),
        unit: "mcg/h per U/h",
        doc: "basal: pramlintide rate per unit of the patient's basal insulin rate (the paper's \
              \"x IIR\"); required with delivery = \"basal\"",
        get: |a| match a.pramlintide {
            PramlintideArm::Basal { mcg_per_h_per_u_h } => Some(Value::Number(mcg_per_h_per_u_h)),
            _ => None,
        },
        set: |a, v| match &mut a.pramlintide {
            PramlintideArm::Basal { mcg_per_h_per_u_h } => {
                *mcg_per_h_per_u_h = number(v);
                Ok(())
            }
            _ => Err("only used with delivery = \"basal\"".into()),
        },
    },
    Setting {
        key: "mpc.model",
        scope: Scope::Arm,
        domain: Domain::Word(&["unaware", "aware"]),
        unit: "",
        doc: "`aware`: the process model has the pramlintide PK/PD, driven by the pramlintide \
              delivered",
        get: |a| mpc(a).map(|m| Value::Word(if m.pram_aware { "aware" } else { "unaware" }.into())),
        set: |a, v| {
            mpc_mut(a)?.pram_aware = word(v) == "aware";
            Ok(())
        },
    },
    Setting {
        key: "mpc.linearization",
        scope: Scope::Arm,
        domain: Domain::Word(&["foh", "zoh"]),
        unit: "",
        doc: "`foh`: Jacobian (the paper's Eqs 17-18); `zoh`: frozen coefficients",
        get: |a| {
            mpc(a).map(|m| {
                Value::Word(
                    match m.linearization {
                        Linearization::Foh => "foh",
                        Linearization::Zoh => "zoh",
                    }
                    .into(),
                )
            })
        },
        set: |a, v| {
            mpc_mut(a)?.linearization = if word(v) == "zoh" {
                Linearization::Zoh
            } else {
                Linearization::Foh
            };
            Ok(())
        },
    },
    Setting {
        key: "mpc.target_mg_dl",
        scope: Scope::Arm,
        domain: real(80.0, 180.0),
        unit: "mg/dL",
        doc: "glucose target of the reference trajectory",
        get: |a| mpc(a).map(|m| Value::Number(m.target_mg_dl)),
        set: |a, v| {
            mpc_mut(a)?.target_mg_dl = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.reference_tau_min",
        scope: Scope::Arm,
        domain: positive(600.0),
        unit: "min",
        doc: "time constant of the reference's exponential approach to target from below",
        get: |a| mpc(a).map(|m| Value::Number(m.reference_tau_min)),
        set: |a, v| {
            mpc_mut(a)?.reference_tau_min = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.insulin_weight",
        scope: Scope::Arm,
        domain: positive(100_000.0),
        unit: "(mg/dL)^2",
        doc: "cost of ((u - basal) / basal)^2 per period, against (mg/dL)^2 of tracking error",
        get: |a| mpc(a).map(|m| Value::Number(m.insulin_weight)),
        set: |a, v| {
            mpc_mut(a)?.insulin_weight = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.max_basal_multiple",
        scope: Scope::Arm,
        domain: real(1.0, 100.0),
        unit: "",
        doc: "insulin per period at most this x basal",
        get: |a| mpc(a).map(|m| Value::Number(m.max_basal_multiple)),
        set: |a, v| {
            mpc_mut(a)?.max_basal_multiple = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.max_iob_fraction_tdi",
        scope: Scope::Arm,
        domain: Domain::RealOr {
            lo: 0.0,
            hi: 1.0,
            lo_open: false,
            word: "none",
        },
        unit: "x TDI",
        doc: "insulin above basal only while insulin on board < this x TDI; `\"none\"`: no limit",
        get: |a| mpc(a).map(|m| some_number_or(m.max_iob_fraction_tdi, "none")),
        set: |a, v| {
            mpc_mut(a)?.max_iob_fraction_tdi = number_or_none(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.meal_bolus",
        scope: Scope::Arm,
        domain: Domain::Word(&["none", "calculator"]),
        unit: "",
        doc: "what an announced meal brings: `none` (model input only) or `calculator` (the \
              hybrid closed loop: carbs / ICR + correction - insulin on board, at least 0, \
              delivered at the announcement and known to the QP)",
        get: |a| mpc(a).map(|m| Value::Word(m.meal_bolus.rule.name().into())),
        set: |a, v| {
            mpc_mut(a)?.meal_bolus.rule = named(&MealBolusRule::ALL, MealBolusRule::name, v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.bolus_correction",
        scope: Scope::Arm,
        domain: Domain::Flag,
        unit: "",
        doc: "the calculator adds (CGM - target) / CF, negative below the target",
        get: |a| mpc(a).map(|m| Value::Flag(m.meal_bolus.correction)),
        set: |a, v| {
            mpc_mut(a)?.meal_bolus.correction = flag(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.bolus_target_mg_dl",
        scope: Scope::Arm,
        domain: real(80.0, 180.0),
        unit: "mg/dL",
        doc: "the calculator's correction target",
        get: |a| mpc(a).map(|m| Value::Number(m.meal_bolus.target_mg_dl)),
        set: |a, v| {
            mpc_mut(a)?.meal_bolus.target_mg_dl = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.iob_curve",
        scope: Scope::Arm,
        domain: Domain::Word(&["linear_4h", "ohsu_2022"]),
        unit: "",
        doc: "insulin on board behind the IOB limit: `linear_4h` (weight 1 falling to 0 at 4 h) \
              or `ohsu_2022` (Mosquera-Lopez & Jacobs 2022: up over 30 min, 1 for 1 h, then \
              exp(-0.012/min))",
        get: |a| {
            mpc(a).map(|m| {
                Value::Word(
                    match m.iob_curve {
                        IobCurve::Linear4h => "linear_4h",
                        IobCurve::Ohsu2022 => "ohsu_2022",
                    }
                    .into(),
                )
            })
        },
        set: |a, v| {
            mpc_mut(a)?.iob_curve = if word(v) == "ohsu_2022" {
                IobCurve::Ohsu2022
            } else {
                IobCurve::Linear4h
            };
            Ok(())
        },
    },
    Setting {
        key: "mpc.pramlintide_weight",
        scope: Scope::Arm,
        domain: positive(100_000.0),
        unit: "(mg/dL)^2 per mcg^2",
        doc: "independent arm: cost of (p / 1 mcg)^2 per period (a small regulariser: the daily \
              budget sets the operating point)",
        get: |a| mpc(a).map(|m| Value::Number(m.pramlintide_weight)),
        set: |a, v| {
            mpc_mut(a)?.pramlintide_weight = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.max_pramlintide_mcg_per_step",
        scope: Scope::Arm,
        domain: positive(150.0),
        unit: "mcg",
        doc: "independent arm: most pramlintide per period (60: the label's largest single dose \
              in type 1 diabetes)",
        get: |a| mpc(a).map(|m| Value::Number(m.max_pramlintide_mcg_per_step)),
        set: |a, v| {
            mpc_mut(a)?.max_pramlintide_mcg_per_step = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.pramlintide_budget_mcg_per_u_tdi",
        scope: Scope::Arm,
        domain: Domain::RealOr {
            lo: 0.0,
            hi: 100.0,
            lo_open: true,
            word: "none",
        },
        unit: "mcg per U/day",
        doc: "independent arm: pramlintide over any 24 h at most this x TDI (6: what a 6:1 \
              co-formulation brings with the usual daily insulin); `\"none\"`: no budget",
        get: |a| mpc(a).map(|m| some_number_or(m.pramlintide_budget_mcg_per_u_tdi, "none")),
        set: |a, v| {
            mpc_mut(a)?.pramlintide_budget_mcg_per_u_tdi = number_or_none(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.disturbance_tau_min",
        scope: Scope::Arm,
        domain: positive(10_000.0),
        unit: "min",
        doc: "estimator: time constant of the unexplained-appearance state (10000: integrating)",
        get: |a| mpc(a).map(|m| Value::Number(m.disturbance_tau_min)),
        set: |a, v| {
            mpc_mut(a)?.disturbance_tau_min = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.disturbance_sd_mg_per_kg_min",
        scope: Scope::Arm,
        domain: positive(100.0),
        unit: "mg/kg/min",
        doc: "estimator: random-walk SD of the unexplained appearance per period",
        get: |a| mpc(a).map(|m| Value::Number(m.estimator.disturbance_sd)),
        set: |a, v| {
            mpc_mut(a)?.estimator.disturbance_sd = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.glucose_sd_mg_per_kg",
        scope: Scope::Arm,
        domain: positive(100.0),
        unit: "mg/kg",
        doc: "estimator: process noise SD of the glucose masses Q1, Q2 per period",
        get: |a| mpc(a).map(|m| Value::Number(m.estimator.glucose_sd)),
        set: |a, v| {
            mpc_mut(a)?.estimator.glucose_sd = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.cgm_variance_mg_dl2",
        scope: Scope::Arm,
        domain: positive(10_000.0),
        unit: "(mg/dL)^2",
        doc: "estimator: CGM noise variance",
        get: |a| mpc(a).map(|m| Value::Number(m.estimator.cgm_variance)),
        set: |a, v| {
            mpc_mut(a)?.estimator.cgm_variance = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mpc.detected_meal_sd_fraction",
        scope: Scope::Arm,
        domain: real(0.0, 10.0),
        unit: "x estimate",
        doc: "estimator: SD of a detected meal's size, as a fraction of the detector's estimate \
              (0: taken as certain)",
        get: |a| mpc(a).map(|m| Value::Number(m.estimator.detected_meal_sd_fraction)),
        set: |a, v| {
            mpc_mut(a)?.estimator.detected_meal_sd_fraction = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mdd.model",
        scope: Scope::Arm,
        domain: Domain::Path,
        unit: "",
        doc: "detector weights (`models/*.json`): turns on meal detection and dosing (MPC only)",
        get: |a| mdd(a).map(|_| Value::Word("(weights file)".into())),
        set: |_, _| Err("set when the arm is read".into()),
    },
    Setting {
        key: "mdd.threshold",
        scope: Scope::Arm,
        domain: real(0.0, 1.0),
        unit: "",
        doc: "the detector fires at this meal probability",
        get: |a| mdd(a).map(|m| Value::Number(m.detector.threshold)),
        set: |a, v| {
            mdd_mut(a)?.detector.threshold = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mdd.lockout_min",
        scope: Scope::Arm,
        domain: Domain::Whole { lo: 0, hi: 1440 },
        unit: "min",
        doc: "after a detection, no other for this long",
        get: |a| mdd(a).map(|m| Value::Number(f64::from(m.detector.lockout_min))),
        set: |a, v| {
            mdd_mut(a)?.detector.lockout_min = number(v) as u32;
            Ok(())
        },
    },
    Setting {
        key: "mdd.dose",
        scope: Scope::Arm,
        domain: Domain::Word(&["twin", "ratio", "none"]),
        unit: "",
        doc: "`twin`: a detection brings a twin-chosen bolus; `ratio`: carbs / ICR x \
              `ratio_fraction` less insulin on board (`mpc.iob_curve`); `none`: the detected \
              meal only informs the MPC's model",
        get: |a| {
            mdd(a).map(|m| {
                Value::Word(
                    match m.dosing.dose {
                        DetectionDose::Twin => "twin",
                        DetectionDose::Ratio => "ratio",
                        DetectionDose::None => "none",
                    }
                    .into(),
                )
            })
        },
        set: |a, v| {
            mdd_mut(a)?.dosing.dose = match word(v) {
                "none" => DetectionDose::None,
                "ratio" => DetectionDose::Ratio,
                _ => DetectionDose::Twin,
            };
            Ok(())
        },
    },
    Setting {
        key: "mdd.ratio_fraction",
        scope: Scope::Arm,
        domain: positive(1.0),
        unit: "",
        doc: "`dose = \"ratio\"`: fraction of the full carbohydrate bolus",
        get: |a| mdd(a).map(|m| Value::Number(m.dosing.ratio_fraction)),
        set: |a, v| {
            mdd_mut(a)?.dosing.ratio_fraction = number(v);
            Ok(())
        },
    },
    Setting {
        key: "mdd.twin_start",
        scope: Scope::Arm,
        domain: Domain::Word(&["estimate", "basal"]),
        unit: "",
        doc: "with `dose = \"twin\"`: state the twin replays doses from: `estimate` (the MPC's, \
              insulin and meals on board) or `basal` (insulin at basal steady state, only the \
              detected meal in the gut)",
        get: |a| {
            mdd(a).map(|m| {
                Value::Word(
                    match m.dosing.twin_start {
                        TwinStart::Estimate => "estimate",
                        TwinStart::Basal => "basal",
                    }
                    .into(),
                )
            })
        },
        set: |a, v| {
            mdd_mut(a)?.dosing.twin_start = if word(v) == "basal" {
                TwinStart::Basal
            } else {
                TwinStart::Estimate
            };
            Ok(())
        },
    },
    Setting {
        key: "mdd.twin_model",
        scope: Scope::Arm,
        domain: Domain::Word(&["insulin_only", "controller"]),
        unit: "",
        doc: "with `dose = \"twin\"`: model the dosing twin replays on: `insulin_only` (no \
              pramlintide, a separate MDD component as in the paper) or `controller` (the MPC's \
              own, pram-aware in aware arms)",
        get: |a| {
            mdd(a).map(|m| {
                Value::Word(
                    match m.dosing.twin_model {
                        TwinModel::InsulinOnly => "insulin_only",
                        TwinModel::Controller => "controller",
                    }
                    .into(),
                )
            })
        },
        set: |a, v| {
            mdd_mut(a)?.dosing.twin_model = if word(v) == "controller" {
                TwinModel::Controller
            } else {
                TwinModel::InsulinOnly
            };
            Ok(())
        },
    },
    Setting {
        key: "mdd.dose_target_high_mg_dl",
        scope: Scope::Arm,
        domain: real(100.0, 300.0),
        unit: "mg/dL",
        doc: "with `dose = \"twin\"`: predicted glucose above this costs the twin",
        get: |a| mdd(a).map(|m| Value::Number(m.dosing.target_high_mg_dl)),
        set: |a, v| {
            mdd_mut(a)?.dosing.target_high_mg_dl = number(v);
            Ok(())
        },
    },
];

/// The paper's co-formulation ratio, the default of `pramlintide.mcg_per_u`.
const CO_FORMULATION: f64 = crate::closed_loop::controller::mpc::CO_FORMULATION_MCG_PER_U;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::settings::apply;

    #[test]
    fn every_setting_reads_back_what_it_writes_on_an_arm_that_has_it() {
        for s in ARM_SETTINGS.iter().filter(|s| s.domain.sweepable()) {
            let mut arms = crate::scenario::default_arms();
            // Basal pramlintide has no default rate: make an arm that has the key.
            let mut basal = arms[1].clone();
            apply(
                &mut basal,
                "pramlintide.delivery",
                &Value::Word("basal".into()),
            )
            .unwrap();
            arms.push(basal);
            let mut arm = arms
                .into_iter()
                .find(|a| (s.get)(a).is_some())
                .unwrap_or_else(|| panic!("no default arm has {}", s.key));
            let v = match s.domain {
                Domain::Real { lo, hi, .. } | Domain::RealOr { lo, hi, .. } => {
                    Value::Number(lo + 0.37 * (hi - lo))
                }
                Domain::Whole { lo, hi } => Value::Number(((lo + hi) / 2) as f64),
                Domain::Word(w) => Value::Word(w[w.len() - 1].into()),
                Domain::Flag => Value::Flag(true),
                Domain::Path | Domain::Choice(_) | Domain::Interval { .. } => unreachable!(),
            };
            apply(&mut arm, s.key, &v).unwrap_or_else(|e| panic!("{}: {e}", s.key));
            if s.key == "pramlintide.delivery" {
                continue; // re-creates the delivery, checked by the arm parser
            }
            assert_eq!((s.get)(&arm), Some(v), "{}", s.key);
        }
    }
}
