//! The condensed MPC problem, min 1/2 u'Hu + g'u subject to lo <= u <= hi, solved with
//! clarabel (interior point): the reference the exact active-set solver ([`super::box_qp`],
//! the one every scenario uses) is checked against (`MpcSettings::check_qp`), and a library
//! option (`MpcSettings::qp_solver`; not a scenario setting). A solve that does not converge
//! is a status, not an error.

use super::box_qp;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use nalgebra::{DMatrix, DVector};

#[derive(Clone, Debug, PartialEq)]
pub(crate) struct QpSolution {
    pub u: Vec<f64>,
    pub iterations: u32,
    /// Per variable: its upper bound's and its lower bound's (dual, slack) at the solution.
    pub upper: Vec<(f64, f64)>,
    pub lower: Vec<(f64, f64)>,
}

#[derive(Clone, Debug, PartialEq)]
pub(crate) enum QpFailure {
    Setup(String),
    Status(SolverStatus),
}

/// Solves the box-constrained QP. `h` must be symmetric positive semidefinite.
pub(crate) fn solve_box(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    lo: &[f64],
    hi: &[f64],
) -> Result<QpSolution, QpFailure> {
    solve_box_to(h, g, lo, hi, Accuracy::Default)
}

/// How closely clarabel solves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Accuracy {
    /// clarabel's default tolerances (1e-8).
    Default,
    /// Tolerances of 1e-12: a reference to check the exact active-set solver against.
    Reference,
}

/// [`solve_box`] at the chosen accuracy.
pub(crate) fn solve_box_to(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    lo: &[f64],
    hi: &[f64],
    accuracy: Accuracy,
) -> Result<QpSolution, QpFailure> {
    let n = g.len();
    // Upper triangle of H, column by column.
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..=j {
            rowval.push(i);
            nzval.push(h[(i, j)]);
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(n, n, colptr, rowval, nzval);
    // u <= hi and -u <= -lo as A u + s = b, s >= 0.
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..n {
        rowval.extend([j, n + j]);
        nzval.extend([1.0, -1.0]);
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(2 * n, n, colptr, rowval, nzval);
    let b: Vec<f64> = hi.iter().copied().chain(lo.iter().map(|l| -l)).collect();
    let mut builder = DefaultSettingsBuilder::default();
    builder
        .verbose(false)
        .presolve_enable(false)
        .iterative_refinement_enable(false)
        .max_iter(50);
    if accuracy == Accuracy::Reference {
        builder
            .iterative_refinement_enable(true)
            .max_iter(200)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-12)
            .tol_feas(1e-12)
            .tol_ktratio(1e-10);
    }
    let settings = builder
        .build()
        .map_err(|e| QpFailure::Setup(format!("{e:?}")))?;
    let q: Vec<f64> = g.iter().copied().collect();
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &[NonnegativeConeT(2 * n)], settings)
        .map_err(|e| QpFailure::Setup(format!("{e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let (z, sl) = (&solver.solution.z, &solver.solution.s);
            Ok(QpSolution {
                u: solver.solution.x.clone(),
                iterations: solver.solution.iterations,
                upper: (0..n).map(|i| (z[i], sl[i])).collect(),
                lower: (0..n).map(|i| (z[n + i], sl[n + i])).collect(),
            })
        }
        s => Err(QpFailure::Status(s)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_box_qp_with_active_bounds() {
        // min (u0 - 3)^2 + (u1 + 1)^2 on [0, 2]^2: u = (2, 0).
        let h = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 2.0]);
        let g = DVector::from_vec(vec![-6.0, 2.0]);
        let s = solve_box(&h, &g, &[0.0, 0.0], &[2.0, 2.0]).unwrap();
        assert!(
            (s.u[0] - 2.0).abs() < 1e-6 && s.u[1].abs() < 1e-6,
            "{:?}",
            s.u
        );
    }

    #[test]
    fn an_unsolvable_problem_is_a_status() {
        // Empty box: lo > hi.
        let h = DMatrix::from_row_slice(1, 1, &[1.0]);
        let g = DVector::from_vec(vec![0.0]);
        assert!(matches!(
            solve_box(&h, &g, &[1.0], &[0.0]),
            Err(QpFailure::Status(_))
        ));
    }
}

/// The active-set solution compared with clarabel at reference accuracy (one step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpCheck {
    /// Does clarabel classify every bound decisively (dual and slack 1e4 apart)? A bound
    /// the optimum touches with a multiplier near zero (weakly active) is not decisive: an
    /// interior-point method cannot tell it from a free variable a hair inside.
    pub decisive: bool,
    /// Where decisive: do both solvers put the same variables at the same bounds?
    pub same_active_set: bool,
    /// Where decisive: largest |difference| from clarabel's solution polished on its active
    /// set (U or mcg).
    pub max_abs_difference: f64,
    /// Objective of the active-set solution minus clarabel's, relative to |objective|: never
    /// meaningfully positive if the active-set solution is the minimiser.
    pub objective_excess: f64,
}

/// Solves the QP with both solvers and compares them. clarabel (at 1e-12 tolerances) gives
/// the reference active set independently from complementarity: a bound is active when its
/// dual exceeds its slack 1e4-fold, inactive when the slack exceeds the dual 1e4-fold.
/// When every bound is so classified, clarabel's solution is polished to the exact
/// minimiser on that active set, certified by the KKT conditions, and compared.
pub(super) fn compare_with_clarabel(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    lo: &[f64],
    hi: &[f64],
) -> QpCheck {
    const DECISIVE: f64 = 1e4;
    let exact = box_qp::solve(h, g, lo, hi).expect("solved above");
    let objective = |u: &[f64]| {
        let u = DVector::from_column_slice(u);
        0.5 * u.dot(&(h * &u)) + g.dot(&u)
    };
    let Ok(reference) = solve_box_to(h, g, lo, hi, Accuracy::Reference) else {
        return QpCheck {
            decisive: false,
            same_active_set: false,
            max_abs_difference: f64::INFINITY,
            objective_excess: f64::INFINITY,
        };
    };
    let (fe, fc) = (objective(&exact.u), objective(&reference.u));
    let objective_excess = (fe - fc) / fc.abs().max(1e-300);
    let n = g.len();
    let mut decisive = true;
    let active: Vec<box_qp::Bound> = (0..n)
        .map(|i| {
            let (zu, su) = reference.upper[i];
            let (zl, sl) = reference.lower[i];
            if lo[i] == hi[i] || zl > DECISIVE * sl {
                box_qp::Bound::Lower
            } else if zu > DECISIVE * su {
                box_qp::Bound::Upper
            } else {
                decisive &= sl > DECISIVE * zl && su > DECISIVE * zu;
                box_qp::Bound::Free
            }
        })
        .collect();
    if !decisive {
        return QpCheck {
            decisive,
            same_active_set: true,
            max_abs_difference: 0.0,
            objective_excess,
        };
    }
    let Some(polished) = box_qp::polish(h, g, lo, hi, &active) else {
        return QpCheck {
            decisive,
            same_active_set: false,
            max_abs_difference: f64::INFINITY,
            objective_excess,
        };
    };
    QpCheck {
        decisive,
        same_active_set: active == exact.active,
        max_abs_difference: (0..n)
            .map(|i| (polished[i] - exact.u[i]).abs())
            .fold(0.0, f64::max),
        objective_excess,
    }
}
