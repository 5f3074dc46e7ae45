//! An exact solver for the MPC's small box-constrained QP, min 1/2 u'Hu + g'u subject to
//! lo <= u <= hi with H symmetric positive definite: the primal active-set method (Nocedal &
//! Wright, Numerical Optimization, 2nd ed., Algorithm 16.3) specialised to bounds. Each
//! iteration fixes the working set's variables at their bounds and solves the rest exactly
//! (Cholesky of the free block); a step that would leave the box stops at the first bound it
//! meets and adds it; at a point that solves its working set, the bound whose multiplier has
//! the wrong sign leaves. It ends at the exact KKT point in a finite number of iterations,
//! which for the MPC's 5 or 10 variables is under a microsecond, in buffers the caller keeps
//! ([`BoxWork`]) so that a step allocates nothing. `qp::solve_box` (clarabel) remains the
//! general solver and the reference a test checks this one against on every step of a
//! committed scenario.

use super::cholesky;
use nalgebra::{DMatrix, DVector};

/// Where a variable sits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bound {
    Free,
    Lower,
    Upper,
}

#[derive(Clone, Debug, PartialEq)]
pub(crate) struct BoxSolution {
    pub u: Vec<f64>,
    pub active: Vec<Bound>,
    pub iterations: u32,
}

#[derive(Clone, Debug, PartialEq)]
pub(crate) enum BoxFailure {
    /// Some lo > hi: there is no feasible point.
    Infeasible,
    /// H is not positive definite on the free variables.
    NotPositiveDefinite,
    /// No convergence within the iteration limit (cycling; never seen).
    IterationLimit,
}

/// Solves the QP exactly; see the module documentation.
pub(crate) fn solve(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    lo: &[f64],
    hi: &[f64],
) -> Result<BoxSolution, BoxFailure> {
    let mut work = BoxWork::default();
    let iterations = solve_in(h, g, lo, hi, &mut work)?;
    Ok(BoxSolution {
        u: work.u,
        active: work.active,
        iterations,
    })
}

/// The solver's buffers: a caller that solves one problem after another (the MPC, every
/// step) keeps one, so that a solve allocates nothing once they have grown to its size.
#[derive(Clone, Debug, Default)]
pub(crate) struct BoxWork {
    /// After [`solve_in`]: the solution and where each variable sits.
    pub u: Vec<f64>,
    pub active: Vec<Bound>,
    target: Vec<f64>,
    grad: Vec<f64>,
    free: FreeSystem,
}

/// [`solve`] into `work` (`work.u`, `work.active`), returning the number of iterations: the
/// same operations, so the same bits.
pub(crate) fn solve_in(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    lo: &[f64],
    hi: &[f64],
    work: &mut BoxWork,
) -> Result<u32, BoxFailure> {
    let n = g.len();
    if lo
        .iter()
        .zip(hi)
        .any(|(l, u)| l.partial_cmp(u).is_none_or(|o| o.is_gt()))
    {
        return Err(BoxFailure::Infeasible);
    }
    let BoxWork {
        u,
        active,
        target,
        grad,
        free: system,
    } = work;
    for v in [&mut *u, &mut *target, &mut *grad] {
        v.clear();
        v.resize(n, 0.0);
    }
    active.clear();
    active.resize(n, Bound::Free);
    // Start at the box's projection of the unconstrained minimiser, with the bounds it
    // touches as the working set.
    if system.solve(h, g, active, u).is_none() {
        return Err(BoxFailure::NotPositiveDefinite);
    }
    for i in 0..n {
        if u[i] <= lo[i] || lo[i] == hi[i] {
            u[i] = lo[i];
            active[i] = Bound::Lower;
        } else if u[i] >= hi[i] {
            u[i] = hi[i];
            active[i] = Bound::Upper;
        }
    }
    // With no bound touched, the first working set's solution is the one just computed
    // (the same system from the same numbers), so it is not solved again.
    let mut known = active.iter().all(|&b| b == Bound::Free);
    let limit = 10 * (n as u32 + 1) + 20;
    for iteration in 1..=limit {
        target.copy_from_slice(u);
        if !std::mem::take(&mut known) && system.solve(h, g, active, target).is_none() {
            return Err(BoxFailure::NotPositiveDefinite);
        }
        // The largest step in [0, 1] towards the working set's solution that stays feasible.
        let mut step = 1.0;
        let mut blocking: Option<(usize, Bound)> = None;
        for i in 0..n {
            if active[i] != Bound::Free {
                continue;
            }
            let d = target[i] - u[i];
            if d < 0.0 && target[i] < lo[i] {
                let t = (lo[i] - u[i]) / d;
                if t < step {
                    step = t;
                    blocking = Some((i, Bound::Lower));
                }
            } else if d > 0.0 && target[i] > hi[i] {
                let t = (hi[i] - u[i]) / d;
                if t < step {
                    step = t;
                    blocking = Some((i, Bound::Upper));
                }
            }
        }
        for i in 0..n {
            if active[i] == Bound::Free {
                u[i] += step * (target[i] - u[i]);
            }
        }
        if let Some((i, b)) = blocking {
            u[i] = if b == Bound::Lower { lo[i] } else { hi[i] };
            active[i] = b;
            continue;
        }
        // u solves the working set: check the multipliers of its bounds.
        gradient(h, g, u, grad);
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..n {
            if lo[i] == hi[i] {
                continue; // fixed: no multiplier sign to respect
            }
            // At a lower bound the gradient must be >= 0, at an upper bound <= 0.
            let wrong = match active[i] {
                Bound::Lower => -grad[i],
                Bound::Upper => grad[i],
                Bound::Free => continue,
            };
            let scale = 1e-12 * (1.0 + grad[i].abs() + h[(i, i)].abs() * u[i].abs());
            if wrong > scale && worst.is_none_or(|(_, w)| wrong > w) {
                worst = Some((i, wrong));
            }
        }
        match worst {
            Some((i, _)) => active[i] = Bound::Free,
            None => return Ok(iteration),
        }
    }
    Err(BoxFailure::IterationLimit)
}

/// The exact minimiser for a given active set (the bounded variables at their bounds, the
/// others solved), if it satisfies the KKT conditions: within the box, and every bound's
/// multiplier of the right sign (to 1e-9 relative). Used to certify another solver's answer.
pub(crate) fn polish(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    lo: &[f64],
    hi: &[f64],
    active: &[Bound],
) -> Option<Vec<f64>> {
    let n = g.len();
    let at: Vec<f64> = (0..n)
        .map(|i| match active[i] {
            Bound::Lower => lo[i],
            Bound::Upper => hi[i],
            Bound::Free => 0.0,
        })
        .collect();
    let mut u = at;
    FreeSystem::default().solve(h, g, active, &mut u)?;
    let mut grad = vec![0.0; n];
    gradient(h, g, &u, &mut grad);
    for i in 0..n {
        let tol = 1e-9 * (1.0 + g[i].abs() + h[(i, i)] * u[i].abs());
        let ok = match active[i] {
            Bound::Free => lo[i] - 1e-12 <= u[i] && u[i] <= hi[i] + 1e-12,
            _ if lo[i] == hi[i] => true,
            Bound::Lower => grad[i] >= -tol,
            Bound::Upper => grad[i] <= tol,
        };
        if !ok {
            return None;
        }
    }
    Some(u)
}

/// The objective's gradient H u + g at `u`, into `grad`.
fn gradient(h: &DMatrix<f64>, g: &DVector<f64>, u: &[f64], grad: &mut [f64]) {
    for (i, gi) in grad.iter_mut().enumerate() {
        *gi = g[i] + (0..u.len()).map(|j| h[(i, j)] * u[j]).sum::<f64>();
    }
}

/// The system of the free variables, in buffers kept from one solve to the next.
#[derive(Clone, Debug, Default)]
struct FreeSystem {
    /// The free variables' indices.
    free: Vec<usize>,
    /// H_FF (column-major, m x m), then the right-hand side (m).
    system: Vec<f64>,
}

impl FreeSystem {
    /// The minimiser over the free variables with the others fixed at `x` (their bounds),
    /// into `x`'s free entries: H_FF x_F = -(g_F + H_FB x_B). `None` if H_FF is not positive
    /// definite. Solved by `cholesky.rs`, with the bits of nalgebra's factorisation.
    fn solve(
        &mut self,
        h: &DMatrix<f64>,
        g: &DVector<f64>,
        active: &[Bound],
        x: &mut [f64],
    ) -> Option<()> {
        let n = g.len();
        self.free.clear();
        self.free
            .extend((0..n).filter(|&i| active[i] == Bound::Free));
        let free = &self.free[..];
        let m = free.len();
        if m == 0 {
            return Some(());
        }
        // Every entry used is written below, so the buffer only grows.
        if self.system.len() < m * m + m {
            self.system.resize(m * m + m, 0.0);
        }
        let (a, b) = self.system[..m * m + m].split_at_mut(m * m);
        // Column-major, as nalgebra's matrices.
        for (c, &j) in free.iter().enumerate() {
            for (r, &i) in free.iter().enumerate() {
                a[c * m + r] = h[(i, j)];
            }
        }
        for (r, &i) in free.iter().enumerate() {
            b[r] = -g[i]
                - (0..n)
                    .filter(|&j| active[j] != Bound::Free)
                    .map(|j| h[(i, j)] * x[j])
                    .sum::<f64>();
        }
        cholesky::solve(a, m, b)?;
        for (r, &i) in free.iter().enumerate() {
            x[i] = b[r];
        }
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn solves_a_box_qp_with_active_bounds() {
        // min (u0 - 3)^2 + (u1 + 1)^2 on [0, 2]^2: u = (2, 0), both bounds active.
        let h = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 2.0]);
        let g = DVector::from_vec(vec![-6.0, 2.0]);
        let s = solve(&h, &g, &[0.0, 0.0], &[2.0, 2.0]).unwrap();
        assert_eq!(s.u, vec![2.0, 0.0]);
        assert_eq!(s.active, vec![Bound::Upper, Bound::Lower]);
    }

    #[test]
    fn a_variable_with_equal_bounds_stays_fixed() {
        let h = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
        let g = DVector::from_vec(vec![-6.0, -6.0]);
        let s = solve(&h, &g, &[0.0, 1.0], &[5.0, 1.0]).unwrap();
        assert_eq!(s.u[1], 1.0);
        assert!((s.u[0] - 2.5).abs() < 1e-12, "{:?}", s.u);
    }

    #[test]
    fn an_empty_box_is_infeasible() {
        let h = DMatrix::from_row_slice(1, 1, &[1.0]);
        let g = DVector::from_vec(vec![0.0]);
        assert_eq!(solve(&h, &g, &[1.0], &[0.0]), Err(BoxFailure::Infeasible));
    }

    proptest! {
        /// On random strictly convex problems the answer satisfies the KKT conditions and
        /// agrees with clarabel (regression: the failing case of proptest-regressions/, where
        /// clarabel stopped 1.6e-8 inside an active bound).
        #[test]
        fn matches_the_kkt_conditions_and_clarabel(
            entries in proptest::collection::vec(-1.0f64..1.0, 25),
            g in proptest::collection::vec(-3.0f64..3.0, 5),
            width in proptest::collection::vec(0.0f64..2.0, 5),
        ) {
            let m = DMatrix::from_row_slice(5, 5, &entries);
            let h = &m * m.transpose() + DMatrix::identity(5, 5) * 0.1;
            let g = DVector::from_vec(g);
            let lo = vec![-0.5; 5];
            let hi: Vec<f64> = width.iter().map(|w| -0.5 + w).collect();
            let s = solve(&h, &g, &lo, &hi).unwrap();
            let grad = &h * DVector::from_vec(s.u.clone()) + &g;
            for i in 0..5 {
                prop_assert!(lo[i] <= s.u[i] && s.u[i] <= hi[i]);
                if lo[i] == hi[i] {
                    continue;
                }
                match s.active[i] {
                    Bound::Free => prop_assert!(grad[i].abs() < 1e-9, "free gradient {}", grad[i]),
                    Bound::Lower => prop_assert!(grad[i] >= -1e-9),
                    Bound::Upper => prop_assert!(grad[i] <= 1e-9),
                }
            }
            // clarabel's raw answer is an interior point (a bound it reaches is missed by up
            // to ~1e-8): compare as the scenario check does, on clarabel's own active set
            // where it is decisive, its solution polished there; and no objective worse than
            // clarabel's beyond what its ~1e-8 bound violations can gain (1e-9 relative).
            let check = super::super::compare_with_clarabel(&h, &g, &lo, &hi);
            if check.decisive {
                prop_assert!(check.same_active_set, "{check:?}");
                prop_assert!(check.max_abs_difference < 1e-8, "{check:?}");
            }
            prop_assert!(check.objective_excess < 1e-9, "{check:?}");
        }
    }
}
