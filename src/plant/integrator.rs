//! Fixed-step explicit integrators for autonomous-within-a-period ODEs `dx/dt = f(x)`.
//!
//! Inputs are held constant over a control period by the caller, so `f` closes over them.
//! Two methods: forward Euler (what the OHSU code does, with h = 5 min) and classical RK4.
//! Oracle tests against closed-form solutions live beside them.

/// One forward-Euler step of size `h`.
#[inline(always)]
pub(crate) fn euler_step<const N: usize>(
    x: &mut [f64; N],
    h: f64,
    f: impl Fn(&[f64; N]) -> [f64; N],
) {
    let k = f(x);
    for i in 0..N {
        x[i] += h * k[i];
    }
}

/// One classical fourth-order Runge-Kutta step of size `h`.
#[inline(always)]
pub(crate) fn rk4_step<const N: usize>(
    x: &mut [f64; N],
    h: f64,
    f: impl Fn(&[f64; N]) -> [f64; N],
) {
    let k1 = f(x);
    let mut tmp = [0.0; N];
    for i in 0..N {
        tmp[i] = x[i] + 0.5 * h * k1[i];
    }
    let k2 = f(&tmp);
    for i in 0..N {
        tmp[i] = x[i] + 0.5 * h * k2[i];
    }
    let k3 = f(&tmp);
    for i in 0..N {
        tmp[i] = x[i] + h * k3[i];
    }
    let k4 = f(&tmp);
    let h6 = h / 6.0;
    for i in 0..N {
        x[i] += h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A damped oscillator x'' + 2 zeta w x' + w^2 x = 0 with a known solution.
    fn oscillator(x: &[f64; 2]) -> [f64; 2] {
        let (w, zeta) = (0.3, 0.1);
        [x[1], -2.0 * zeta * w * x[1] - w * w * x[0]]
    }

    fn oscillator_exact(t: f64) -> f64 {
        let (w, zeta): (f64, f64) = (0.3, 0.1);
        let wd = w * (1.0 - zeta * zeta).sqrt();
        // x(0) = 1, x'(0) = 0.
        (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin())
    }

    #[test]
    fn rk4_matches_closed_form_with_fourth_order_convergence() {
        let err_at = |h: f64| {
            let mut x = [1.0, 0.0];
            let steps = (60.0 / h).round() as usize;
            for _ in 0..steps {
                rk4_step(&mut x, h, oscillator);
            }
            (x[0] - oscillator_exact(60.0)).abs()
        };
        let (e1, e2) = (err_at(1.0), err_at(0.5));
        // h = 1 against a 21-min period: 1.5e-4 of a unit amplitude after 60 min.
        assert!(e1 < 1e-3, "rk4 error {e1}");
        let order = (e1 / e2).log2();
        assert!((3.7..4.3).contains(&order), "observed order {order}");
    }

    #[test]
    fn euler_matches_closed_form_with_first_order_convergence() {
        let decay = |x: &[f64; 1]| [-0.05 * x[0]];
        let err_at = |h: f64| {
            let mut x = [2.0];
            for _ in 0..(100.0 / h).round() as usize {
                euler_step(&mut x, h, decay);
            }
            (x[0] - 2.0 * (-0.05f64 * 100.0).exp()).abs()
        };
        let (e1, e2) = (err_at(5.0), err_at(2.5));
        // Euler on exponential decay is exactly (1 - k h)^n.
        let mut x = [2.0];
        for _ in 0..20 {
            euler_step(&mut x, 5.0, decay);
        }
        assert!((x[0] - 2.0 * 0.75f64.powi(20)).abs() < 1e-12);
        let order = (e1 / e2).log2();
        assert!((0.8..1.2).contains(&order), "observed order {order}");
    }
}
