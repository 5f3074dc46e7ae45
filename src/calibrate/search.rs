//! Where the calibration looks: a grid, a seeded Latin hypercube, and Nelder-Mead refinement.
//! All three are deterministic functions of the protocol (and, for Nelder-Mead, of the losses
//! already measured), so a rerun or a resumed run visits the same settings in the same order.
//!
//! Coordinates: each parameter with a range is a unit interval (on its log scale when the
//! protocol says `log`); a parameter with a list of values is held fixed by Nelder-Mead and
//! drawn uniformly from its list by the hypercube.

use super::protocol::{Parameter, Span};
use crate::rng::Rng;
use crate::scenario::settings::Value;

/// One point of the search: a value per parameter, in protocol order.
pub type Setting = Vec<Value>;

/// The Cartesian product of each parameter's grid (a range: `grid` points from low to high,
/// one point = its middle; a list: every value), first parameter slowest.
pub fn grid(parameters: &[Parameter]) -> Vec<Setting> {
    let axes: Vec<Vec<Value>> = parameters
        .iter()
        .map(|p| match &p.span {
            Span::Range { grid, .. } if *grid == 1 => vec![p.at(0.5)],
            Span::Range { grid, .. } => (0..*grid)
                .map(|i| p.at(i as f64 / (*grid - 1) as f64))
                .collect(),
            Span::Values(v) => v.clone(),
        })
        .collect();
    let mut out: Vec<Setting> = vec![Vec::new()];
    for axis in &axes {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                axis.iter().map(move |v| {
                    let mut s = prefix.clone();
                    s.push(v.clone());
                    s
                })
            })
            .collect();
    }
    dedup(out)
}

/// `n` points of a Latin hypercube over the ranges (one point per stratum of every range, in
/// a seeded random order), lists drawn uniformly; from `seed` alone.
pub(crate) fn latin_hypercube(parameters: &[Parameter], n: usize, seed: u64) -> Vec<Setting> {
    if n == 0 {
        return Vec::new();
    }
    let mut rng = Rng::from_seed(seed);
    let columns: Vec<Vec<Value>> = parameters
        .iter()
        .map(|p| match &p.span {
            Span::Range { .. } => {
                let mut strata: Vec<usize> = (0..n).collect();
                shuffle(&mut strata, &mut rng);
                strata
                    .into_iter()
                    .map(|k| p.at((k as f64 + rng.uniform()) / n as f64))
                    .collect()
            }
            Span::Values(v) => (0..n)
                .map(|_| v[rng.integer_in(0, v.len() as u32 - 1) as usize].clone())
                .collect(),
        })
        .collect();
    dedup(
        (0..n)
            .map(|i| columns.iter().map(|c| c[i].clone()).collect())
            .collect(),
    )
}

fn shuffle<T>(v: &mut [T], rng: &mut Rng) {
    for i in (1..v.len()).rev() {
        let j = rng.integer_in(0, i as u32) as usize;
        v.swap(i, j);
    }
}

/// Keeps the first of equal settings.
fn dedup(settings: Vec<Setting>) -> Vec<Setting> {
    let mut out: Vec<Setting> = Vec::with_capacity(settings.len());
    for s in settings {
        if !out.contains(&s) {
            out.push(s);
        }
    }
    out
}

/// The setting at unit coordinates `x` for the range parameters, the other parameters as in
/// `fixed`.
pub(crate) fn at_coordinates(parameters: &[Parameter], fixed: &Setting, x: &[f64]) -> Setting {
    let mut k = 0;
    parameters
        .iter()
        .zip(fixed)
        .map(|(p, v)| {
            if p.is_range() {
                k += 1;
                p.at(x[k - 1])
            } else {
                v.clone()
            }
        })
        .collect()
}

/// The unit coordinates of a setting's range parameters.
pub(crate) fn coordinates(parameters: &[Parameter], s: &Setting) -> Vec<f64> {
    parameters
        .iter()
        .zip(s)
        .filter(|(p, _)| p.is_range())
        .map(|(p, v)| p.coordinate(v))
        .collect()
}

/// Nelder-Mead on the unit cube (points clamped into it), standard coefficients (reflection
/// 1, expansion 2, contraction 1/2, shrink 1/2), from `start` with an initial simplex of
/// `step` along each axis (inward at a bound). Stops after `budget` calls of `f` or when the
/// simplex is smaller than 1e-3 on every axis. Returns the best point and its value.
pub(crate) fn nelder_mead(
    start: &[f64],
    step: f64,
    budget: usize,
    f: &mut dyn FnMut(&[f64]) -> f64,
) -> (Vec<f64>, f64) {
    let n = start.len();
    let mut f = Counted {
        f,
        calls: 0,
        budget,
    };
    let mut simplex = initial_simplex(start, step, &mut f);
    let order = |s: &mut Vec<(Vec<f64>, f64)>| s.sort_by(|a, b| a.1.total_cmp(&b.1));
    while simplex.len() == n + 1 && !f.spent() {
        order(&mut simplex);
        if is_small(&simplex, n) {
            break;
        }
        let centroid: Vec<f64> = (0..n)
            .map(|k| simplex[..n].iter().map(|p| p.0[k]).sum::<f64>() / n as f64)
            .collect();
        let worst = simplex[n].clone();
        let towards = |t: f64| -> Vec<f64> {
            clamp_to_cube(
                centroid
                    .iter()
                    .zip(&worst.0)
                    .map(|(c, w)| c + t * (c - w))
                    .collect(),
            )
        };
        let xr = towards(1.0);
        let fr = f.eval(&xr);
        if fr < simplex[0].1 {
            if f.spent() {
                simplex[n] = (xr, fr);
                break;
            }
            let xe = towards(2.0);
            let fe = f.eval(&xe);
            simplex[n] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < simplex[n - 1].1 {
            simplex[n] = (xr, fr);
        } else {
            if f.spent() {
                break;
            }
            let xc = towards(if fr < worst.1 { 0.5 } else { -0.5 });
            let fc = f.eval(&xc);
            if fc < worst.1.min(fr) {
                simplex[n] = (xc, fc);
            } else {
                shrink(&mut simplex, &mut f);
            }
        }
    }
    order(&mut simplex);
    simplex.swap_remove(0)
}

/// The function Nelder-Mead minimises, with its calls counted against the budget.
struct Counted<'a> {
    f: &'a mut dyn FnMut(&[f64]) -> f64,
    calls: usize,
    budget: usize,
}

impl Counted<'_> {
    fn eval(&mut self, x: &[f64]) -> f64 {
        self.calls += 1;
        (self.f)(x)
    }

    fn spent(&self) -> bool {
        self.calls >= self.budget
    }
}

fn clamp_to_cube(x: Vec<f64>) -> Vec<f64> {
    x.into_iter().map(|v| v.clamp(0.0, 1.0)).collect()
}

/// The start (clamped into the cube) and one point `step` from it along each axis (inward
/// at a bound), as far as the budget goes.
fn initial_simplex(start: &[f64], step: f64, f: &mut Counted<'_>) -> Vec<(Vec<f64>, f64)> {
    let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(start.len() + 1);
    let x0 = clamp_to_cube(start.to_vec());
    let f0 = f.eval(&x0);
    simplex.push((x0.clone(), f0));
    for i in 0..start.len() {
        if f.spent() {
            break;
        }
        let mut x = x0.clone();
        x[i] = if x[i] + step <= 1.0 {
            x[i] + step
        } else {
            x[i] - step
        };
        let fx = f.eval(&x);
        simplex.push((x, fx));
    }
    simplex
}

/// Is the simplex narrower than 1e-3 on every axis?
fn is_small(simplex: &[(Vec<f64>, f64)], n: usize) -> bool {
    (0..n).all(|k| {
        let (lo, hi) = simplex
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                (l.min(p.0[k]), h.max(p.0[k]))
            });
        hi - lo < 1e-3
    })
}

/// Every point but the best moved halfway towards it (sorted simplex), as far as the budget
/// goes.
fn shrink(simplex: &mut [(Vec<f64>, f64)], f: &mut Counted<'_>) {
    let best = simplex[0].0.clone();
    for p in simplex.iter_mut().skip(1) {
        if f.spent() {
            break;
        }
        let x: Vec<f64> = best
            .iter()
            .zip(&p.0)
            .map(|(b, v)| b + 0.5 * (v - b))
            .collect();
        let fx = f.eval(&x);
        *p = (x, fx);
    }
}

#[cfg(test)]
mod tests {
    use super::super::protocol::Scale;
    use super::*;

    fn range(lo: f64, hi: f64, scale: Scale, grid: usize) -> Parameter {
        Parameter {
            setting: "x".into(),
            span: Span::Range {
                lo,
                hi,
                scale,
                grid,
                whole: false,
            },
        }
    }

    #[test]
    fn grids_span_the_range_on_its_scale_and_lists_every_value() {
        let ps = [
            range(100.0, 10_000.0, Scale::Log, 3),
            Parameter {
                setting: "y".into(),
                span: Span::Values(vec![Value::Word("none".into()), Value::Number(0.1)]),
            },
        ];
        let g = grid(&ps);
        assert_eq!(g.len(), 6);
        assert_eq!(g[0][0], Value::Number(100.0));
        assert_eq!(g[2][0], Value::Number(1000.0));
        assert_eq!(g[5][0], Value::Number(10_000.0));
        assert_eq!(g[1][1], Value::Number(0.1));
    }

    #[test]
    fn a_latin_hypercube_puts_one_point_in_every_stratum_and_repeats_with_its_seed() {
        let ps = [
            range(0.0, 1.0, Scale::Linear, 2),
            range(0.0, 1.0, Scale::Linear, 2),
        ];
        let a = latin_hypercube(&ps, 10, 7);
        assert_eq!(a, latin_hypercube(&ps, 10, 7));
        assert_ne!(a, latin_hypercube(&ps, 10, 8));
        for axis in 0..2 {
            let mut strata: Vec<usize> = a
                .iter()
                .map(|s| match s[axis] {
                    Value::Number(x) => (x * 10.0) as usize,
                    _ => unreachable!(),
                })
                .collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>());
        }
    }

    #[test]
    fn nelder_mead_finds_the_minimum_of_a_bowl_within_its_budget() {
        let mut calls = 0;
        let (x, fx) = nelder_mead(&[0.9, 0.1], 0.2, 200, &mut |x| {
            calls += 1;
            (x[0] - 0.3).powi(2) + 2.0 * (x[1] - 0.6).powi(2)
        });
        assert!(calls <= 200);
        assert!(
            (x[0] - 0.3).abs() < 0.01 && (x[1] - 0.6).abs() < 0.01,
            "{x:?}"
        );
        assert!(fx < 1e-4);
        // The budget is a hard limit.
        let mut calls = 0;
        nelder_mead(&[0.9, 0.1], 0.2, 7, &mut |x| {
            calls += 1;
            x[0] + x[1]
        });
        assert_eq!(calls, 7);
    }

    #[test]
    fn nelder_mead_stays_inside_the_unit_cube() {
        nelder_mead(&[0.95, 0.05], 0.2, 100, &mut |x| {
            assert!(x.iter().all(|v| (0.0..=1.0).contains(v)), "{x:?}");
            -x[0] + x[1]
        });
    }
}
