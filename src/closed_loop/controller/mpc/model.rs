//! The MPC's process model (Jacobs et al. 2025, Eqs 1-14 and Table 2): a minimal-model
//! glucose core with two-compartment insulin and meal kinetics and the three-compartment
//! pramlintide PK slowing both gut transfers, plus one state of ours, an unexplained glucose
//! appearance `D` that the estimator uses to absorb unannounced meals and model error.
//!
//! States: Q1, Q2 (mg/kg), xI (mU/kg), I (mU/L), X (1/min), M1, M2 (g), QP1-QP3 (pg/kg),
//! D (mg/kg/min). Inputs: insulin uI (mU/kg/min), pramlintide uP (pg/kg/min). Glucose in
//! mg/dL is Q1 / VdG. Eq 10 is used as in the main text, with its p1 Q1b term; its meal term
//! is K M2 / (1 + SfP2 P), the outflow of M2 in Eq 2 (the supplement's form).
//!
//! p3, absent from Table 2, is personal, from what a clinic knows: the value for which the
//! patient's programmed basal rate holds glucose at 115 mg/dL at steady state (the glucose at
//! which the OHSU rules set that basal). Never from plant parameters.

use crate::cohort::therapy::BASAL_GLUCOSE_MG_DL;
use crate::plant::pramlintide::{K_P2_P1, K_P3_P2, KE2_P2, KE3_P3, SF_P1, SF_P2, VP_ML_PER_KG};
use crate::units::MU_PER_U;

pub const N: usize = 11;
pub mod ix {
    pub const Q1: usize = 0;
    pub const Q2: usize = 1;
    pub const XI: usize = 2;
    pub const I: usize = 3;
    pub const X: usize = 4;
    pub const M1: usize = 5;
    pub const M2: usize = 6;
    pub const QP1: usize = 7;
    pub const QP2: usize = 8;
    pub const QP3: usize = 9;
    pub const D: usize = 10;
}

/// Table 2 of the paper.
pub(crate) const P1: f64 = 0.0122;
pub(crate) const Q1B_MG_PER_KG: f64 = 260.0;
pub(crate) const P2: f64 = 0.035;
pub(crate) const K21: f64 = 0.058;
pub(crate) const K12: f64 = 0.0885;
pub(crate) const KA: f64 = 0.026;
pub(crate) const KE: f64 = 0.013;
pub(crate) const TMAX_G_MIN: f64 = 40.0;
pub(crate) const AG: f64 = 0.8;
pub(crate) const VDI_L_PER_KG: f64 = 1.274;
pub(crate) const VDG_DL_PER_KG: f64 = 1.289;

/// The model of one patient.
#[derive(Clone, Debug, PartialEq)]
pub struct ProcessModel {
    pub weight_kg: f64,
    /// Insulin action gain, /min per mU/L per min.
    pub p3: f64,
    /// Eq 3: K = 5.556 AG 180 / (tmaxG weight), mg/kg/min per g in M2.
    pub k_meal: f64,
    /// Does the model see pramlintide (pram-aware) or ignore it (pram-unaware)?
    pub pram_aware: bool,
    /// Time constant of the unexplained-appearance state, min.
    pub disturbance_tau_min: f64,
}

/// Basal insulin in model units (mU/kg/min) from a pump rate in U/h.
pub(crate) fn u_per_h_to_model(u_per_h: f64, weight_kg: f64) -> f64 {
    u_per_h * MU_PER_U / 60.0 / weight_kg
}

impl ProcessModel {
    pub fn new(
        weight_kg: f64,
        basal_u_per_h: f64,
        pram_aware: bool,
        disturbance_tau_min: f64,
    ) -> Self {
        let ub = u_per_h_to_model(basal_u_per_h, weight_kg);
        // Steady state at basal: I = ub / (VdI ke); X = p1 (Q1b - Q1) / Q1 at 115 mg/dL.
        let i_ss = ub / (VDI_L_PER_KG * KE);
        let q1 = BASAL_GLUCOSE_MG_DL * VDG_DL_PER_KG;
        let x_ss = P1 * (Q1B_MG_PER_KG - q1) / q1;
        ProcessModel {
            weight_kg,
            p3: x_ss * P2 / i_ss,
            k_meal: 5.556 * AG * 180.0 / (TMAX_G_MIN * weight_kg),
            pram_aware,
            disturbance_tau_min,
        }
    }

    /// Steady state at glucose `g_mg_dl` under insulin `ub` (mU/kg/min); D balances dQ1.
    pub fn steady_state(&self, g_mg_dl: f64, ub: f64) -> [f64; N] {
        let mut x = [0.0; N];
        x[ix::Q1] = g_mg_dl * VDG_DL_PER_KG;
        x[ix::Q2] = K21 * x[ix::Q1] / K12;
        x[ix::XI] = ub / KA;
        x[ix::I] = ub / (VDI_L_PER_KG * KE);
        x[ix::X] = self.p3 * x[ix::I] / P2;
        // dQ1 = -(X + p1) Q1 + p1 Q1b + D = 0.
        x[ix::D] = (x[ix::X] + P1) * x[ix::Q1] - P1 * Q1B_MG_PER_KG;
        x
    }

    pub fn glucose_mg_dl(x: &[f64; N]) -> f64 {
        x[ix::Q1] / VDG_DL_PER_KG
    }

    /// (P, 1 + SfP1 P, 1 + SfP2 P): zero effect when the model ignores pramlintide.
    fn pram_effect(&self, x: &[f64; N]) -> (f64, f64, f64) {
        if !self.pram_aware {
            return (0.0, 1.0, 1.0);
        }
        let p = (x[ix::QP2] + x[ix::QP3]) / VP_ML_PER_KG;
        (p, 1.0 + SF_P1 * p, 1.0 + SF_P2 * p)
    }

    /// The right-hand side F(x, u).
    pub fn derivatives(&self, x: &[f64; N], u_i: f64, u_p: f64) -> [f64; N] {
        let (_, e1, e2) = self.pram_effect(x);
        let out1 = x[ix::M1] / (TMAX_G_MIN * e1);
        let out2 = x[ix::M2] / (TMAX_G_MIN * e2);
        let u_p = if self.pram_aware { u_p } else { 0.0 };
        let mut d = [0.0; N];
        d[ix::Q1] = -(x[ix::X] + P1 + K21) * x[ix::Q1]
            + K12 * x[ix::Q2]
            + P1 * Q1B_MG_PER_KG
            + self.k_meal * TMAX_G_MIN * out2
            + x[ix::D];
        d[ix::Q2] = K21 * x[ix::Q1] - K12 * x[ix::Q2];
        d[ix::XI] = u_i - KA * x[ix::XI];
        d[ix::I] = KA * x[ix::XI] / VDI_L_PER_KG - KE * x[ix::I];
        d[ix::X] = self.p3 * x[ix::I] - P2 * x[ix::X];
        d[ix::M1] = -out1;
        d[ix::M2] = out1 - out2;
        d[ix::QP1] = u_p - K_P2_P1 * x[ix::QP1];
        d[ix::QP2] = K_P2_P1 * x[ix::QP1] - (KE2_P2 + K_P3_P2) * x[ix::QP2];
        d[ix::QP3] = K_P3_P2 * x[ix::QP2] - KE3_P3 * x[ix::QP3];
        d[ix::D] = -x[ix::D] / self.disturbance_tau_min;
        d
    }

    /// Input matrix: columns insulin (mU/kg/min) and pramlintide (pg/kg/min).
    pub fn input_matrix(&self) -> [[f64; 2]; N] {
        let mut b = [[0.0; 2]; N];
        b[ix::XI][0] = 1.0;
        if self.pram_aware {
            b[ix::QP1][1] = 1.0;
        }
        b
    }

    /// The linear (input-free) part shared by both linearisations: every row but the
    /// nonlinear entries of Q1, M1 and M2.
    #[inline]
    fn linear_part(&self) -> [[f64; N]; N] {
        let mut a = [[0.0; N]; N];
        a[ix::Q1][ix::Q2] = K12;
        a[ix::Q1][ix::D] = 1.0;
        a[ix::Q2][ix::Q1] = K21;
        a[ix::Q2][ix::Q2] = -K12;
        a[ix::XI][ix::XI] = -KA;
        a[ix::I][ix::XI] = KA / VDI_L_PER_KG;
        a[ix::I][ix::I] = -KE;
        a[ix::X][ix::I] = self.p3;
        a[ix::X][ix::X] = -P2;
        if self.pram_aware {
            a[ix::QP1][ix::QP1] = -K_P2_P1;
            a[ix::QP2][ix::QP1] = K_P2_P1;
            a[ix::QP2][ix::QP2] = -(KE2_P2 + K_P3_P2);
            a[ix::QP3][ix::QP2] = K_P3_P2;
            a[ix::QP3][ix::QP3] = -KE3_P3;
        }
        a[ix::D][ix::D] = -1.0 / self.disturbance_tau_min;
        a
    }

    /// The Jacobian DxF at `x` ("FOH", the paper's Eq 17-18): the frozen form below plus the
    /// derivatives it leaves out, of X Q1 in Q1 and of the pramlintide slowing in P.
    #[inline]
    pub fn jacobian(&self, x: &[f64; N]) -> [[f64; N]; N] {
        let mut a = self.frozen(x);
        a[ix::Q1][ix::Q1] = -(x[ix::X] + P1 + K21);
        if self.pram_aware {
            let (_, e1, e2) = self.pram_effect(x);
            // d/dQP2 = d/dQP3 = d/dP / VP.
            let dm1 = x[ix::M1] * SF_P1 / (VP_ML_PER_KG * TMAX_G_MIN * e1 * e1);
            let dm2 = x[ix::M2] * SF_P2 / (VP_ML_PER_KG * TMAX_G_MIN * e2 * e2);
            for q in [ix::QP2, ix::QP3] {
                a[ix::Q1][q] = -self.k_meal * TMAX_G_MIN * dm2;
                a[ix::M1][q] = dm1;
                a[ix::M2][q] = dm2 - dm1;
            }
        }
        a
    }

    /// The frozen-coefficient matrix ("ZOH"): the gut rates frozen at the current pramlintide
    /// level, and the product X Q1 written as Q1* X, so that insulin still acts on predicted
    /// glucose through the frozen glucose level. F(x*) = A x* + p1 Q1b e_Q1 holds exactly.
    #[inline]
    pub fn frozen(&self, x: &[f64; N]) -> [[f64; N]; N] {
        let mut a = self.linear_part();
        let (_, e1, e2) = self.pram_effect(x);
        a[ix::Q1][ix::Q1] = -(P1 + K21);
        a[ix::Q1][ix::X] = -x[ix::Q1];
        a[ix::Q1][ix::M2] = self.k_meal / e2;
        a[ix::M1][ix::M1] = -1.0 / (TMAX_G_MIN * e1);
        a[ix::M2][ix::M1] = 1.0 / (TMAX_G_MIN * e1);
        a[ix::M2][ix::M2] = -1.0 / (TMAX_G_MIN * e2);
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(aware: bool) -> ProcessModel {
        ProcessModel::new(70.0, 1.0, aware, 60.0)
    }

    fn mat_vec(a: &[[f64; N]; N], x: &[f64; N]) -> [f64; N] {
        std::array::from_fn(|i| (0..N).map(|j| a[i][j] * x[j]).sum())
    }

    #[test]
    fn basal_holds_115_without_disturbance() {
        let m = model(true);
        let ub = u_per_h_to_model(1.0, 70.0);
        let x = m.steady_state(115.0, ub);
        assert!(x[ix::D].abs() < 1e-12, "D = {}", x[ix::D]);
        assert!(m.derivatives(&x, ub, 0.0).iter().all(|d| d.abs() < 1e-12));
    }

    #[test]
    fn analytic_jacobian_matches_finite_differences() {
        let m = model(true);
        let mut x = m.steady_state(150.0, 0.3);
        x[ix::M1] = 40.0;
        x[ix::M2] = 25.0;
        x[ix::QP1] = 3e5;
        x[ix::QP2] = 4e3;
        x[ix::QP3] = 9e3;
        let a = m.jacobian(&x);
        for j in 0..N {
            let h = 1e-6 * x[j].abs().max(1e-3);
            let (mut xp, mut xm) = (x, x);
            xp[j] += h;
            xm[j] -= h;
            let (fp, fm) = (m.derivatives(&xp, 0.3, 10.0), m.derivatives(&xm, 0.3, 10.0));
            for i in 0..N {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                assert!(
                    (fd - a[i][j]).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "d{i}/d{j}: {fd} vs {}",
                    a[i][j]
                );
            }
        }
    }

    #[test]
    fn frozen_form_reproduces_f_at_the_point() {
        let m = model(true);
        let mut x = m.steady_state(180.0, 0.2);
        x[ix::M1] = 30.0;
        x[ix::QP2] = 5e3;
        let f = m.derivatives(&x, 0.0, 0.0);
        let mut ax = mat_vec(&m.frozen(&x), &x);
        ax[ix::Q1] += P1 * Q1B_MG_PER_KG;
        for i in 0..N {
            assert!((f[i] - ax[i]).abs() < 1e-9 * (1.0 + f[i].abs()), "row {i}");
        }
    }

    #[test]
    fn more_basal_means_lower_personal_sensitivity() {
        assert!(
            ProcessModel::new(70.0, 2.0, false, 60.0).p3
                < ProcessModel::new(70.0, 1.0, false, 60.0).p3
        );
    }

    #[test]
    fn pram_aware_model_predicts_a_slower_rise_for_the_same_pramlintide_on_board() {
        // A 60 g meal just eaten with 30 mcg pramlintide delivered 10 min before.
        let rise = |aware: bool| {
            let m = model(aware);
            let ub = u_per_h_to_model(1.0, 70.0);
            let mut x = m.steady_state(115.0, ub);
            x[ix::M1] = 60.0;
            let up = 30.0 * 1e6 / 70.0 / 5.0;
            for minute in 0..70 {
                let u_p = if minute < 5 { up } else { 0.0 };
                crate::plant::integrator::rk4_step(&mut x, 1.0, |s| m.derivatives(s, ub, u_p));
            }
            ProcessModel::glucose_mg_dl(&x) - 115.0
        };
        let (aware, unaware) = (rise(true), rise(false));
        assert!(
            unaware > 10.0,
            "a 60 g meal must raise predicted glucose: {unaware}"
        );
        assert!(aware < 0.7 * unaware, "aware {aware} vs unaware {unaware}");
    }
}
