//! Linearisation of the process model about the current estimate and exact discretisation.
//!
//! - `foh`: first-order Taylor (the paper's Eqs 17-18), A = DxF(x*), c = F(x*) - A x*;
//! - `zoh`: frozen coefficients (see [`ProcessModel::frozen`]), c = F(x*) - A x*.
//!
//! Both give dx/dt = A x + B u + c, discretised at Ts = 5 min exactly (inputs held over the
//! period): Ad = exp(A Ts), Bd = G B, cd = G c with G the integral of exp(A s) over the
//! period, by balanced scaling and squaring of a Taylor series (its cost: docs/performance.md),
//! checked in the tests against nalgebra's Pade exponential of the augmented system
//! [[A, B, c], [0, 0, 0]] Ts.

use super::model::{N, ProcessModel};
use nalgebra::SMatrix;

/// How the nonlinear model is made linear at each step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Linearization {
    Foh,
    Zoh,
}

/// x+ = ad x + bd u + cd over one control period.
#[derive(Clone, Debug)]
pub struct Discrete {
    pub ad: SMatrix<f64, N, N>,
    pub bd: SMatrix<f64, N, 2>,
    pub cd: SMatrix<f64, N, 1>,
}

/// Continuous-time (A, c) at `x`.
#[inline]
pub(crate) fn continuous(
    model: &ProcessModel,
    x: &[f64; N],
    kind: Linearization,
) -> ([[f64; N]; N], [f64; N]) {
    let a = match kind {
        Linearization::Foh => model.jacobian(x),
        Linearization::Zoh => model.frozen(x),
    };
    let f = model.derivatives(x, 0.0, 0.0);
    let c = std::array::from_fn(|i| f[i] - (0..N).map(|j| a[i][j] * x[j]).sum::<f64>());
    (a, c)
}

/// c = a b, each c(i, j) summed over k ascending; a term whose a(i, k) is exactly 0 is left
/// out, which changes no bit of a nonzero sum (zero_skipping.rs): the model's matrices are
/// mostly zeros. (Leaving out b's zeros too, by the span of each row's nonzeros, was slower:
/// the inner loop of fixed length is what the compiler vectorises.)
#[inline(always)]
fn mul<const M: usize>(a: &[[f64; M]; M], b: &[[f64; M]; M], c: &mut [[f64; M]; M]) {
    *c = [[0.0; M]; M];
    for i in 0..M {
        for k in 0..M {
            let aik = a[i][k];
            if aik == 0.0 {
                continue;
            }
            for j in 0..M {
                c[i][j] += aik * b[k][j];
            }
        }
    }
}

/// A matrix product into its third argument: [`mul`], or a pattern's own (`structure/`),
/// which writes only the pattern's entries.
trait Product<const M: usize>: Fn(&[[f64; M]; M], &[[f64; M]; M], &mut [[f64; M]; M]) + Copy {}
impl<const M: usize, F> Product<M> for F where
    F: Fn(&[[f64; M]; M], &[[f64; M]; M], &mut [[f64; M]; M]) + Copy
{
}

/// exp(X) and phi1(X) = (exp(X) - 1) / X for ||X||_1 <= 1/8 (Taylor, degree 7, by Horner).
#[inline(always)]
fn exp_phi1<const M: usize>(
    x: &[[f64; M]; M],
    mul: impl Product<M>,
) -> ([[f64; M]; M], [[f64; M]; M]) {
    const DEGREE: usize = 7;
    const INV_FACTORIAL: [f64; 9] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40320.0,
    ];
    // Horner from the identity times 1/8!: its first product, x times a multiple of the
    // identity, is that multiple of x, with the same bits (each of its sums has a single
    // term that can be nonzero; a zero's sign aside, zero_skipping.rs).
    let mut first = x.map(|row| row.map(|v| v * INV_FACTORIAL[DEGREE + 1]));
    for (i, row) in first.iter_mut().enumerate() {
        row[i] += INV_FACTORIAL[DEGREE];
    }
    // Two buffers in turn (the references swap, not the matrices).
    let mut other = [[0.0; M]; M];
    let (mut f, mut next) = (&mut first, &mut other);
    for k in (0..DEGREE - 1).rev() {
        mul(x, f, next);
        for (i, row) in next.iter_mut().enumerate() {
            row[i] += INV_FACTORIAL[k + 1];
        }
        std::mem::swap(&mut f, &mut next);
    }
    let mut e = [[0.0; M]; M];
    mul(x, f, &mut e);
    for (i, row) in e.iter_mut().enumerate() {
        row[i] += 1.0;
    }
    (e, *f)
}

/// (Ad, G) on the states `idx` (compact, M of them), with `mul` for every matrix product,
/// the balancing started from `d` and left there: see [`discretize`].
fn discretize_states<const M: usize>(
    a: &[[f64; N]; N],
    idx: &[usize; M],
    ts_min: f64,
    d: &mut [f64; M],
    mul: impl Product<M>,
) -> ([[f64; M]; M], [[f64; M]; M]) {
    let mut x = [[0.0; M]; M];
    for (r, &i) in idx.iter().enumerate() {
        for (q, &j) in idx.iter().enumerate() {
            x[r][q] = a[i][j] * ts_min;
        }
    }
    // Balance: X~ = D^-1 X D with D a diagonal of powers of two (exact in floating point),
    // so that the states' units (X in 1/min beside Q1 in mg/kg) do not inflate the norm.
    balance(&mut x, d);
    let d = *d;
    let norm = (0..M)
        .map(|q| (0..M).map(|r| x[r][q].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let (mut squarings, mut scale) = (0, 1.0);
    while norm * scale > 0.125 {
        scale *= 0.5;
        squarings += 1;
    }
    for row in x.iter_mut() {
        for v in row.iter_mut() {
            *v *= scale;
        }
    }
    let (mut e, mut g) = exp_phi1(&x, mul);
    let h = ts_min * scale;
    for row in g.iter_mut() {
        for v in row.iter_mut() {
            *v *= h;
        }
    }
    let (mut eg, mut other) = ([[0.0; M]; M], [[0.0; M]; M]);
    let (mut e, mut squared) = (&mut e, &mut other);
    for _ in 0..squarings {
        mul(e, &g, &mut eg);
        for r in 0..M {
            for q in 0..M {
                g[r][q] += eg[r][q];
            }
        }
        mul(e, e, squared);
        std::mem::swap(&mut e, &mut squared);
    }
    // Undo the balancing: exp(X) = D exp(X~) D^-1, and the same for G. (D's entries are
    // powers of two, so their reciprocals, and every product below, are exact: the same
    // bits as dividing, without 121 divisions.)
    let inv_d = d.map(|v| 1.0 / v);
    for r in 0..M {
        for q in 0..M {
            let f = d[r] * inv_d[q];
            e[r][q] *= f;
            g[r][q] *= f;
        }
    }
    (*e, g)
}

/// Parlett-Reinsch balancing in base 2: scales `x` in place to D^-1 x D, making each state's
/// off-diagonal row and column norms comparable, with D from `d` on (powers of two: the
/// last step's, whose matrix was nearly this one's, so that a sweep usually finds nothing
/// to change) and into `d`.
#[allow(clippy::needless_range_loop)] // row i and column i side by side read best indexed
fn balance<const M: usize>(x: &mut [[f64; M]; M], d: &mut [f64; M]) {
    // Powers of two: multiplying by a reciprocal is exact, and the same bits as dividing.
    let inv_d = d.map(|v| 1.0 / v);
    for i in 0..M {
        for j in 0..M {
            x[i][j] *= d[j] * inv_d[i];
        }
    }
    for _sweep in 0..10 {
        let mut changed = false;
        for i in 0..M {
            let (mut col, mut row) = (0.0, 0.0);
            for j in 0..M {
                if j != i {
                    col += x[j][i].abs();
                    row += x[i][j].abs();
                }
            }
            if col == 0.0 || row == 0.0 {
                continue;
            }
            let mut f = 1.0;
            let total = col + row;
            let (mut c, mut r) = (col, row);
            while c < r / 2.0 {
                c *= 2.0;
                r /= 2.0;
                f *= 2.0;
            }
            while c >= r * 2.0 {
                c /= 2.0;
                r *= 2.0;
                f /= 2.0;
            }
            if (c + r) < 0.95 * total {
                changed = true;
                d[i] *= f;
                let inv_f = 1.0 / f;
                for j in 0..M {
                    x[i][j] *= inv_f;
                    x[j][i] *= f;
                }
            }
        }
        if !changed {
            break;
        }
    }
}

/// The exact discretisation over `ts_min` minutes: Ad = exp(A Ts) and G = the integral over
/// [0, Ts] of exp(A s) ds (so Bd = G B and cd = G c), by a Taylor series of exp and of
/// phi1(z) = (exp(z) - 1) / z on A Ts scaled by 2^-s until its 1-norm is at most 1/8, then s
/// doublings G(2h) = G(h) + exp(A h) G(h), exp(2Ah) = exp(Ah)^2. Truncation after degree 7
/// leaves a relative error below 1e-12. A pram-unaware model's pramlintide states never
/// move, so they are left out of the products. Where A lies on the model's pattern (always,
/// unless the model changes), the products are the pattern's own (`structure/`), with the
/// same bits as the general ones. The balancing starts from nothing; [`discretize_from`]
/// starts it where the step before left it.
pub fn discretize(model: &ProcessModel, a: &[[f64; N]; N], c: &[f64; N], ts_min: f64) -> Discrete {
    discretize_from(model, a, c, ts_min, &mut Balancing::default())
}

/// The balancing's diagonal D, powers of two (on the discretised states, in their order),
/// kept from one step to the next: a warm start. The discretisation's bits depend on D
/// only through the number of squarings it leads to, since scaling by powers of two commutes
/// with every rounding (barring underflow; docs/performance.md, "Rounding allowed to
/// change").
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Balancing([f64; N]);

impl Default for Balancing {
    fn default() -> Self {
        Balancing([1.0; N])
    }
}

/// [`discretize`] with the balancing started from `balancing` and left in it.
pub(crate) fn discretize_from(
    model: &ProcessModel,
    a: &[[f64; N]; N],
    c: &[f64; N],
    ts_min: f64,
    balancing: &mut Balancing,
) -> Discrete {
    use super::kernels::structure::{AWARE, UNAWARE_COMPACT, UNAWARE_STATES, products};
    const ALL: [usize; N] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10];
    const NO_PRAM: [usize; 8] = UNAWARE_STATES;
    let b = model.input_matrix();
    let mut d = Discrete {
        ad: SMatrix::identity(),
        bd: SMatrix::zeros(),
        cd: SMatrix::zeros(),
    };
    fn scatter<const M: usize>(
        d: &mut Discrete,
        idx: &[usize; M],
        e: &[[f64; M]; M],
        g: &[[f64; M]; M],
        b: &[[f64; 2]; N],
        c: &[f64; N],
    ) {
        for (r, &i) in idx.iter().enumerate() {
            for (q, &j) in idx.iter().enumerate() {
                d.ad[(i, j)] = e[r][q];
            }
        }
        // Bd = G B and cd = G c, each entry summed over q ascending from 0, leaving out the
        // terms whose factor from B or c is an exact 0 (zero_skipping.rs: the same bits; B
        // has one nonzero per input, c a few).
        let columns: [[f64; M]; 3] = [
            std::array::from_fn(|q| b[idx[q]][0]),
            std::array::from_fn(|q| b[idx[q]][1]),
            std::array::from_fn(|q| c[idx[q]]),
        ];
        for (col, w) in columns.iter().enumerate() {
            let (mut terms, mut n) = ([0; M], 0);
            for (q, &wq) in w.iter().enumerate() {
                if wq != 0.0 {
                    terms[n] = q;
                    n += 1;
                }
            }
            for (r, &i) in idx.iter().enumerate() {
                let sum = terms[..n].iter().fold(0.0, |sum, &q| sum + g[r][q] * w[q]);
                if col < 2 {
                    d.bd[(i, col)] = sum;
                } else {
                    d.cd[i] = sum;
                }
            }
        }
    }
    if model.pram_aware {
        let dd = &mut balancing.0;
        let (e, g) = if fits_on(a, &ALL, &AWARE) {
            discretize_states(a, &ALL, ts_min, dd, products::aware)
        } else {
            discretize_states(a, &ALL, ts_min, dd, mul)
        };
        scatter(&mut d, &ALL, &e, &g, &b, c);
    } else {
        let dd: &mut [f64; 8] = (&mut balancing.0[..8]).try_into().expect("8 states");
        let (e, g) = if fits_on(a, &NO_PRAM, &UNAWARE_COMPACT) {
            discretize_states(a, &NO_PRAM, ts_min, dd, products::unaware)
        } else {
            discretize_states(a, &NO_PRAM, ts_min, dd, mul)
        };
        scatter(&mut d, &NO_PRAM, &e, &g, &b, c);
    }
    d
}

/// Is every nonzero entry of `a` among the states `idx` on the (compact) mask?
fn fits_on<const M: usize>(a: &[[f64; N]; N], idx: &[usize; M], mask: &[[bool; M]; M]) -> bool {
    (0..M).all(|r| (0..M).all(|q| mask[r][q] || a[idx[r]][idx[q]] == 0.0))
}

#[cfg(test)]
mod tests {
    use super::super::model::{ix, u_per_h_to_model};
    use super::*;
    use crate::plant::integrator::rk4_step;

    const AUG: usize = N + 3;

    /// The same discretisation by nalgebra's Pade exponential of the augmented system: the
    /// tests' oracle.
    pub fn discretize_pade(
        model: &ProcessModel,
        a: &[[f64; N]; N],
        c: &[f64; N],
        ts_min: f64,
    ) -> Discrete {
        let b = model.input_matrix();
        let mut m = SMatrix::<f64, AUG, AUG>::zeros();
        for i in 0..N {
            for j in 0..N {
                m[(i, j)] = a[i][j] * ts_min;
            }
            m[(i, N)] = b[i][0] * ts_min;
            m[(i, N + 1)] = b[i][1] * ts_min;
            m[(i, N + 2)] = c[i] * ts_min;
        }
        let e = m.exp();
        Discrete {
            ad: e.fixed_view::<N, N>(0, 0).into_owned(),
            bd: e.fixed_view::<N, 2>(0, N).into_owned(),
            cd: e.fixed_view::<N, 1>(0, N + 2).into_owned(),
        }
    }

    /// The model's forms the tests cover: (pram-aware, linearisation).
    const FORMS: [(bool, Linearization); 3] = [
        (false, Linearization::Foh),
        (true, Linearization::Foh),
        (true, Linearization::Zoh),
    ];

    /// Both matrices of two (Ad, G) pairs equal bit for bit, or both zero of either sign.
    fn same_bits<const M: usize>(
        p: &([[f64; M]; M], [[f64; M]; M]),
        q: &([[f64; M]; M], [[f64; M]; M]),
    ) -> bool {
        [(&p.0, &q.0), (&p.1, &q.1)].iter().all(|(p, q)| {
            p.as_flattened()
                .iter()
                .zip(q.as_flattened())
                .all(|(p, q)| p.to_bits() == q.to_bits() || (*p == 0.0 && *q == 0.0))
        })
    }

    /// A state of the walk from fasting (f = 0) to a large meal with pramlintide on board
    /// (f = 1), for a model of 75 kg on 1.1 U/h.
    fn walk(m: &ProcessModel, f: f64) -> [f64; N] {
        let ub = u_per_h_to_model(1.1, 75.0);
        let mut x = m.steady_state(60.0 + 300.0 * f, ub * (0.2 + 4.0 * f * f));
        x[ix::M1] = 120.0 * (1.0 - f);
        x[ix::M2] = 60.0 * f;
        x[ix::D] = 0.5 - f;
        if m.pram_aware {
            x[ix::QP1] = 4e5 * f;
            x[ix::QP2] = 3e3 * (1.0 - f);
            x[ix::QP3] = 1e4 * f;
        }
        x
    }

    /// On the model's pattern (its products, `structure/`) the discretisation has the bits
    /// of the general one, over states from fasting to a large meal with pramlintide on
    /// board, in both forms and models.
    #[test]
    fn the_patterns_discretisation_has_the_general_ones_bits() {
        use super::super::kernels::structure::{AWARE, UNAWARE_COMPACT, UNAWARE_STATES, products};
        const ALL: [usize; N] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10];
        let mut compared = 0;
        for (aware, kind) in FORMS {
            let m = ProcessModel::new(75.0, 1.1, aware, 10000.0);
            for step in 0..40 {
                let x = walk(&m, step as f64 / 40.0);
                let (a, _) = continuous(&m, &x, kind);
                if aware {
                    assert!(fits_on(&a, &ALL, &AWARE));
                    let fast = discretize_states(&a, &ALL, 5.0, &mut [1.0; N], products::aware);
                    let general = discretize_states(&a, &ALL, 5.0, &mut [1.0; N], mul);
                    assert!(same_bits(&fast, &general), "{step}");
                } else {
                    assert!(fits_on(&a, &UNAWARE_STATES, &UNAWARE_COMPACT));
                    let states = &UNAWARE_STATES;
                    let fast = discretize_states(&a, states, 5.0, &mut [1.0; 8], products::unaware);
                    let general = discretize_states(&a, states, 5.0, &mut [1.0; 8], mul);
                    assert!(same_bits(&fast, &general), "{step}");
                }
                compared += 1;
            }
        }
        assert_eq!(compared, 120);
    }

    /// The balancing carried from step to step (as the MPC does) leads to the squarings a
    /// fresh one does, so to the same bits, over states from fasting to a large meal with
    /// pramlintide on board, walked both ways; and started from its own result it changes
    /// nothing.
    #[test]
    fn a_warm_balancing_gives_a_cold_ones_bits() {
        let mut compared = 0;
        for (aware, kind) in FORMS {
            let m = ProcessModel::new(75.0, 1.1, aware, 10000.0);
            let mut warm = Balancing::default();
            for step in (0..40).chain((0..40).rev()) {
                let x = walk(&m, step as f64 / 40.0);
                let (a, c) = continuous(&m, &x, kind);
                let cold = discretize(&m, &a, &c, 5.0);
                let hot = discretize_from(&m, &a, &c, 5.0, &mut warm);
                let bits = |d: &Discrete| {
                    let all = d.ad.iter().chain(d.bd.iter()).chain(d.cd.iter());
                    all.map(|v| v.to_bits()).collect::<Vec<_>>()
                };
                assert_eq!(bits(&cold), bits(&hot), "{aware} {kind:?} step {step}");
                let settled = warm.clone();
                discretize_from(&m, &a, &c, 5.0, &mut warm);
                assert_eq!(warm, settled);
                compared += 1;
            }
            assert_ne!(warm, Balancing::default(), "the balancing scales something");
        }
        assert_eq!(compared, 240);
    }

    #[test]
    fn the_taylor_discretisation_equals_the_pade_exponential() {
        for (aware, kind) in FORMS {
            let m = ProcessModel::new(75.0, 1.1, aware, 10000.0);
            let ub = u_per_h_to_model(1.1, 75.0);
            let mut x = m.steady_state(220.0, ub);
            x[ix::M1] = 40.0;
            x[ix::M2] = 30.0;
            if aware {
                x[ix::QP1] = 2e5;
                x[ix::QP2] = 3e3;
                x[ix::QP3] = 1e4;
            }
            let (a, c) = continuous(&m, &x, kind);
            let (fast, pade) = (
                discretize(&m, &a, &c, 5.0),
                discretize_pade(&m, &a, &c, 5.0),
            );
            let close = |p: f64, q: f64| (p - q).abs() <= 1e-12 * (1.0 + p.abs());
            for i in 0..N {
                for j in 0..N {
                    assert!(close(pade.ad[(i, j)], fast.ad[(i, j)]), "ad {i},{j}");
                }
                assert!(close(pade.bd[(i, 0)], fast.bd[(i, 0)]), "bd {i}");
                assert!(close(pade.bd[(i, 1)], fast.bd[(i, 1)]), "bd {i}");
                assert!(close(pade.cd[i], fast.cd[i]), "cd {i}");
            }
        }
    }

    #[test]
    fn discrete_model_matches_integrating_the_linear_ode() {
        let m = ProcessModel::new(75.0, 1.1, true, 60.0);
        let mut x = m.steady_state(170.0, 0.25);
        x[ix::M1] = 50.0;
        x[ix::M2] = 10.0;
        x[ix::QP2] = 2e3;
        x[ix::QP3] = 6e3;
        let b = m.input_matrix();
        let u = [0.4, 900.0];
        for kind in [Linearization::Foh, Linearization::Zoh] {
            let (a, c) = continuous(&m, &x, kind);
            let d = discretize(&m, &a, &c, 5.0);
            let mut y = x;
            for _ in 0..500 {
                rk4_step(&mut y, 0.01, |s| {
                    std::array::from_fn(|i| {
                        (0..N).map(|j| a[i][j] * s[j]).sum::<f64>()
                            + b[i][0] * u[0]
                            + b[i][1] * u[1]
                            + c[i]
                    })
                });
            }
            for (i, yi) in y.iter().enumerate() {
                let exact: f64 = (0..N).map(|j| d.ad[(i, j)] * x[j]).sum::<f64>()
                    + d.bd[(i, 0)] * u[0]
                    + d.bd[(i, 1)] * u[1]
                    + d.cd[i];
                assert!(
                    (exact - yi).abs() <= 1e-8 * (1.0 + yi.abs()),
                    "{kind:?} state {i}: {exact} vs {yi}"
                );
            }
        }
    }

    #[test]
    fn local_error_orders_match_taylor_and_frozen_forms() {
        // From a post-meal state with pramlintide on board, the one-step error of the linear
        // model against the nonlinear one shrinks as h^3 for FOH (the Jacobian matches the
        // second derivative too) and as h^2 for ZOH (only F(x*) matches).
        let m = ProcessModel::new(75.0, 1.1, true, 60.0);
        let ub = u_per_h_to_model(1.1, 75.0);
        let mut x = m.steady_state(200.0, ub);
        x[ix::M1] = 40.0;
        x[ix::M2] = 30.0;
        x[ix::QP2] = 3e3;
        x[ix::QP3] = 1e4;
        let err = |kind, h: f64| {
            let mut truth = x;
            for _ in 0..100 {
                rk4_step(&mut truth, h / 100.0, |s| m.derivatives(s, ub, 0.0));
            }
            let (a, c) = continuous(&m, &x, kind);
            let d = discretize(&m, &a, &c, h);
            let q1: f64 =
                (0..N).map(|j| d.ad[(0, j)] * x[j]).sum::<f64>() + d.bd[(0, 0)] * ub + d.cd[0];
            (q1 - truth[0]).abs()
        };
        let order = |kind| (err(kind, 1.0) / err(kind, 0.5)).log2();
        let (foh, zoh) = (order(Linearization::Foh), order(Linearization::Zoh));
        assert!(foh > 2.7, "FOH local order {foh}");
        assert!((1.7..2.5).contains(&zoh), "ZOH local order {zoh}");
        assert!(err(Linearization::Foh, 5.0) < err(Linearization::Zoh, 5.0));
    }
}
