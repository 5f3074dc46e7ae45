//! The `[[parameters]]`: each a sweepable setting of the one registry with a range or values
//! in its domain, acting on an arm that an anchor or the objective measures.

use super::spec::{ParameterSpec, ProtocolSpec};
use super::*;
use crate::bail_at;
use crate::error::InputError;
use crate::scenario::Scenario;
use crate::scenario::settings::{self, Domain, Value};
use toml::Spanned;

/// The `[[parameters]]`: each a sweepable setting with a range or values in its domain,
/// through the arms' own checks.
pub(super) fn parameters(
    src: &Src<'_>,
    specs: &Spanned<Vec<ParameterSpec>>,
    scenario: &Scenario,
) -> Result<Vec<Parameter>, InputError> {
    if specs.get_ref().is_empty() {
        return Err(src.error(
            specs,
            "parameters",
            "a calibration needs at least one [[parameters]]".into(),
        ));
    }
    let mut parameters: Vec<Parameter> = Vec::new();
    for p in specs.get_ref() {
        let key = p.setting.get_ref();
        let Some(setting) = settings::find(key).filter(|s| s.domain.sweepable()) else {
            bail_at!(
                src,
                &p.setting,
                "parameters.setting",
                "`{key}` is not a setting that can vary; one of {}",
                settings::sweepable_keys().join(", ")
            );
        };
        if parameters.iter().any(|q| &q.setting == key) {
            bail_at!(
                src,
                &p.setting,
                "parameters.setting",
                "`{key}` is declared twice"
            );
        }
        let span = match (&p.range, &p.values) {
            (Some(_), Some(v)) => {
                return Err(src.error(
                    v,
                    "parameters.values",
                    "give either range or values, not both".into(),
                ));
            }
            (None, None) => {
                bail_at!(
                    src,
                    &p.setting,
                    "parameters.range",
                    "`{key}` needs a range = [low, high] or values = [...]"
                );
            }
            (Some(r), None) => range_span(src, p, setting, r)?,
            (None, Some(v)) => values_span(src, p, setting, v)?,
        };
        check_on_arms(scenario, key, &span).map_err(|m| match &p.values {
            Some(v) => src.error(v, "parameters.values", m),
            None => src.error(&p.setting, "parameters.setting", m),
        })?;
        parameters.push(Parameter {
            setting: key.clone(),
            span,
        });
    }

    Ok(parameters)
}

/// A parameter's `range = [low, high]`, checked against its setting's domain.
pub(super) fn range_span(
    src: &Src<'_>,
    p: &ParameterSpec,
    setting: &settings::Setting,
    r: &Spanned<[f64; 2]>,
) -> Result<Span, InputError> {
    let key = p.setting.get_ref();
    let [lo, hi] = *r.get_ref();
    let Some((dlo, dhi)) = setting.domain.numeric_bounds() else {
        bail_at!(
            src,
            r,
            "parameters.range",
            "`{key}` takes words, not a range: use values"
        );
    };
    let domain_ok = |x: f64| setting.domain.check(&Value::Number(x)).is_ok();
    if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) || !domain_ok(lo) || !domain_ok(hi) {
        bail_at!(
            src,
            r,
            "parameters.range",
            "[{lo}, {hi}] must be low < high within {}'s domain [{dlo}, {dhi}]",
            key
        );
    }
    let scale = p.scale.as_ref().map_or(Scale::Linear, |s| *s.get_ref());
    if scale == Scale::Log && lo <= 0.0 {
        return Err(src.error(
            r,
            "parameters.range",
            "a log scale needs a positive low end".into(),
        ));
    }
    let grid = match &p.grid {
        Some(g) => positive_count(src.toml, g, "parameters.grid", 1)?,
        None => 3,
    };
    Ok(Span::Range {
        lo,
        hi,
        scale,
        grid,
        whole: matches!(setting.domain, Domain::Whole { .. }),
    })
}

/// A parameter's `values = [...]`, each checked against its setting's domain.
pub(super) fn values_span(
    src: &Src<'_>,
    p: &ParameterSpec,
    setting: &settings::Setting,
    v: &Spanned<Vec<toml::Value>>,
) -> Result<Span, InputError> {
    let key = p.setting.get_ref();
    if let Some(s) = &p.scale {
        return Err(src.error(s, "parameters.scale", "only used with a range".into()));
    }
    if v.get_ref().is_empty() {
        return Err(src.error(v, "parameters.values", "no values".into()));
    }
    let mut values = Vec::new();
    for raw in v.get_ref() {
        let value = settings::Value::from_toml(raw)
            .and_then(|x| setting.domain.check(&x))
            .map_err(|m| src.error(v, "parameters.values", format!("{m} for {key}")))?;
        if values.contains(&value) {
            bail_at!(src, v, "parameters.values", "{value} is listed twice");
        }
        values.push(value);
    }
    Ok(Span::Values(values))
}

/// A parameter goes through the arms' own checks: it may not change a key a sweep set on an
/// arm, and each of its listed values (or a range's ends) must leave every arm it acts on
/// complete; a scenario-wide one must leave the scenario's world whole.
fn check_on_arms(scenario: &Scenario, key: &str, span: &Span) -> Result<(), String> {
    let Some(setting) = settings::find(key) else {
        return Ok(());
    };
    if setting.is_scenario_wide() {
        let values = match span {
            Span::Values(values) => values.clone(),
            Span::Range { lo, hi, .. } => vec![Value::Number(*lo), Value::Number(*hi)],
        };
        for v in &values {
            scenario
                .settings
                .with_settings([(key, v)], &scenario.patients)
                .map_err(|e| match e {
                    WorldError::Entry { why, .. } => format!("{key} = {v}: {why}"),
                    WorldError::World(f) => {
                        format!("{key} = {v}: {}: {}", f.key_set(|k| k == key), f.why)
                    }
                })?;
        }
        return Ok(());
    }
    for arm in scenario.arms.iter().filter(|a| (setting.get)(a).is_some()) {
        arm.check_not_swept(key)?;
        if let Span::Values(values) = span {
            for v in values {
                arm.with_setting(key, v)
                    .map_err(|m| format!("{key} = {v} on arm `{}`: {m}", arm.name))?;
            }
        }
    }
    Ok(())
}

/// Every parameter must act on an anchored arm (or the objective's), or nothing can
/// identify it.
pub(super) fn check_identifiable(
    src: &Src<'_>,
    spec: &ProtocolSpec,
    parameters: &[Parameter],
    scenario: &Scenario,
    anchors: &[Anchor],
    objective: Option<&Objective>,
) -> Result<(), InputError> {
    for (p, ps) in parameters.iter().zip(spec.parameters.get_ref()) {
        let setting = settings::find(&p.setting).expect("checked");
        let acts = scenario
            .arms
            .iter()
            .filter(|a| {
                anchors.iter().any(|x| x.arm == a.name)
                    || objective.is_some_and(|o| o.arm == a.name)
            })
            .any(|a| setting.acts_on(a));
        if !acts {
            bail_at!(
                src,
                &ps.setting,
                "parameters.setting",
                "`{}` does not act on any anchored arm, so no anchor can identify it",
                p.setting
            );
        }
    }

    Ok(())
}
