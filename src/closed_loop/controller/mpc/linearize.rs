//! Linearisation of the process model about the current estimate and exact discretisation.
//!
//! - `foh`: first-order Taylor (seed Eqs 17-18), A = DxF(x*), c = F(x*) - A x*;
//! - `zoh`: frozen coefficients (see [`ProcessModel::frozen`]), c = F(x*) - A x*.
//!
//! Both give dx/dt = A x + B u + c, discretised at Ts = 5 min exactly (inputs held over the
//! period) by the matrix exponential of the augmented system [[A, B, c], [0, 0, 0]] Ts.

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

const AUG: usize = N + 3;

/// Continuous-time (A, c) at `x`.
pub fn continuous(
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

/// The exact discretisation over `ts_min` minutes.
pub fn discretize(model: &ProcessModel, a: &[[f64; N]; N], c: &[f64; N], ts_min: f64) -> Discrete {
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

#[cfg(test)]
mod tests {
    use super::super::model::{ix, u_per_h_to_model};
    use super::*;
    use crate::closed_loop::plant::integrator::rk4_step;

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
