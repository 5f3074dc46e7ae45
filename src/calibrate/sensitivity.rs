//! Global sensitivity by Morris's elementary effects (Morris 1991; the screening design of
//! Campolongo et al. 2007 without their trajectory selection): which free constant or reading
//! moves each arm's time in range, and each arm's gain over insulin-only, the most.
//!
//! On the unit cube of the free parameters (a range on its own scale, a list of values by
//! position), `levels` levels {0, 1/(p-1), ..., 1} and the step Delta = p / (2 (p - 1)).
//! Each of `trajectories` seeded trajectories starts at a random level point with every
//! coordinate in the lower half, then moves one parameter at a time by +Delta in a random
//! order, so k free parameters cost k + 1 settings a trajectory. The elementary effect of
//! parameter i on output y is (y(x + Delta e_i) - y(x)) / Delta; mu* is the mean of its
//! absolute values over the trajectories, sigma their SD (interaction or non-linearity), mu
//! the signed mean. Parameters with a single value (pinned readings) are not moved.

use super::protocol::Parameter;
use super::search::Setting;
use crate::rng::Rng;

/// One trajectory: its settings' unit coordinates, and which parameter moved into each
/// setting after the first.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub points: Vec<Vec<f64>>,
    pub moved: Vec<usize>,
}

/// Can the design move this parameter?
pub(crate) fn movable(p: &Parameter) -> bool {
    match &p.span {
        super::protocol::Span::Values(v) => v.len() > 1,
        super::protocol::Span::Range { .. } => true,
    }
}

pub(crate) fn delta(levels: usize) -> f64 {
    levels as f64 / (2.0 * (levels as f64 - 1.0))
}

/// The seeded design (`levels` even, at least 2).
pub(crate) fn design(
    parameters: &[Parameter],
    trajectories: usize,
    levels: usize,
    seed: u64,
) -> Vec<Trajectory> {
    let mut rng = Rng::from_seed(seed);
    let d = delta(levels);
    let active: Vec<usize> = (0..parameters.len())
        .filter(|&i| movable(&parameters[i]))
        .collect();
    (0..trajectories)
        .map(|_| {
            let mut x: Vec<f64> = parameters
                .iter()
                .map(|p| {
                    if movable(p) {
                        let lower = (levels / 2) as u32;
                        f64::from(rng.integer_in(0, lower - 1)) / (levels as f64 - 1.0)
                    } else {
                        0.0
                    }
                })
                .collect();
            let mut order = active.clone();
            for i in (1..order.len()).rev() {
                let j = rng.integer_in(0, i as u32) as usize;
                order.swap(i, j);
            }
            let mut points = vec![x.clone()];
            for &i in &order {
                x[i] = (x[i] + d).min(1.0);
                points.push(x.clone());
            }
            Trajectory {
                points,
                moved: order,
            }
        })
        .collect()
}

/// The setting at unit coordinates `x`.
pub(crate) fn setting_at(parameters: &[Parameter], x: &[f64]) -> Setting {
    parameters.iter().zip(x).map(|(p, &t)| p.at(t)).collect()
}

/// One parameter's effect on one output.
#[derive(Clone, Debug, PartialEq)]
pub struct Effect {
    pub output: String,
    pub parameter: String,
    pub mu_star: f64,
    pub mu: f64,
    pub sigma: f64,
    /// Trajectories whose effect could be computed (both settings had the output).
    pub n: usize,
}

/// The effects on each output, from `y[t][j]` = the output at point j of trajectory t
/// (`None` where a patient failed); outputs named by `outputs`, `y` indexed [output][t][j].
pub fn effects(
    parameters: &[Parameter],
    design: &[Trajectory],
    levels: usize,
    outputs: &[String],
    y: &[Vec<Vec<Option<f64>>>],
) -> Vec<Effect> {
    let d = delta(levels);
    let mut out = Vec::new();
    for (o, name) in outputs.iter().enumerate() {
        for (i, p) in parameters.iter().enumerate().filter(|(_, p)| movable(p)) {
            let ee: Vec<f64> = design
                .iter()
                .enumerate()
                .filter_map(|(t, tr)| {
                    let j = tr.moved.iter().position(|&m| m == i)?;
                    Some((y[o][t][j + 1]? - y[o][t][j]?) / d)
                })
                .collect();
            let n = ee.len();
            let (mu, mu_star, sigma) = if n == 0 {
                (f64::NAN, f64::NAN, f64::NAN)
            } else {
                let mu = crate::stats::mean(&ee);
                let abs: Vec<f64> = ee.iter().map(|e| e.abs()).collect();
                let var = if n > 1 {
                    ee.iter().map(|e| (e - mu).powi(2)).sum::<f64>() / (n - 1) as f64
                } else {
                    0.0
                };
                (mu, crate::stats::mean(&abs), var.sqrt())
            };
            out.push(Effect {
                output: name.clone(),
                parameter: p.setting.clone(),
                mu_star,
                mu,
                sigma,
                n,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::protocol::{Scale, Span};
    use super::*;
    use crate::scenario::settings::Value;

    fn range(name: &str) -> Parameter {
        Parameter {
            setting: name.into(),
            span: Span::Range {
                lo: 0.0,
                hi: 1.0,
                scale: Scale::Linear,
                grid: 1,
                whole: false,
            },
        }
    }

    #[test]
    fn trajectories_move_each_movable_parameter_once_by_delta() {
        let mut params = vec![range("a"), range("b"), range("c")];
        params.push(Parameter {
            setting: "pinned".into(),
            span: Span::Values(vec![Value::Word("x".into())]),
        });
        let design = design(&params, 5, 4, 9);
        assert_eq!(design.len(), 5);
        for t in &design {
            assert_eq!(t.points.len(), 4);
            let mut moved = t.moved.clone();
            moved.sort();
            assert_eq!(moved, vec![0, 1, 2]);
            for (j, &i) in t.moved.iter().enumerate() {
                let step = t.points[j + 1][i] - t.points[j][i];
                assert!((step - 2.0 / 3.0).abs() < 1e-12);
                assert_eq!(t.points[j + 1][3], 0.0);
            }
        }
    }

    /// For y = 3 a + b^2 (b in [0, 1]) and nothing from c: mu*(a) = 3 exactly, mu*(c) = 0,
    /// and b's effects are (x + D)^2 - x^2 over D = 2x + D: 2/3 or 4/3, so sigma > 0 when
    /// both starts occur.
    #[test]
    fn elementary_effects_recover_a_known_function() {
        let params = vec![range("a"), range("b"), range("c")];
        let design = design(&params, 40, 4, 3);
        let f = |x: &[f64]| 3.0 * x[0] + x[1] * x[1];
        let y = vec![
            design
                .iter()
                .map(|t| t.points.iter().map(|x| Some(f(x))).collect())
                .collect::<Vec<_>>(),
        ];
        let e = effects(&params, &design, 4, &["y".into()], &y);
        let get = |n: &str| e.iter().find(|x| x.parameter == n).unwrap();
        assert!((get("a").mu_star - 3.0).abs() < 1e-9);
        assert!(get("a").sigma < 1e-9);
        assert_eq!(get("c").mu_star, 0.0);
        let b = get("b");
        assert!(
            b.mu_star > 2.0 / 3.0 - 1e-9 && b.mu_star < 4.0 / 3.0 + 1e-9,
            "{b:?}"
        );
        assert!(b.sigma > 0.0);
    }
}
