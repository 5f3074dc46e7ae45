//! Pramlintide pharmacokinetics and its slowing of gastric emptying (Jacobs et al. 2025,
//! Eqs 1-2 and 4-9, Table 2). States are pg/kg, concentrations pg/mL, rates per minute.
//!
//! Shared by the plant and, later, by the controller's pram-aware process model, so that the
//! numbers are written once.

/// Subcutaneous depot -> intact plasma pramlintide (1/min).
pub(crate) const K_P2_P1: f64 = 0.036103;
/// Intact -> active metabolite (1/min).
pub(crate) const K_P3_P2: f64 = 0.026_937_35;
/// Elimination of intact pramlintide (1/min).
pub(crate) const KE2_P2: f64 = 0.504307;
/// Elimination of the active metabolite (1/min).
pub(crate) const KE3_P3: f64 = 0.021_994_95;
/// Volume of distribution (mL/kg).
pub(crate) const VP_ML_PER_KG: f64 = 104.478;
/// Sensitivity of the first gut transfer to P ((pg/mL)^-1).
pub(crate) const SF_P1: f64 = 0.028_314_85;
/// Sensitivity of the second gut transfer to P ((pg/mL)^-1).
pub(crate) const SF_P2: f64 = 0.018_983_4;

/// Right-hand side of the three-compartment PK (Eqs 5-7) for an input `up` in pg/kg/min.
#[inline(always)]
pub(crate) fn pk_derivatives(qp: [f64; 3], up_pg_per_kg_min: f64) -> [f64; 3] {
    [
        up_pg_per_kg_min - K_P2_P1 * qp[0],
        K_P2_P1 * qp[0] - (KE2_P2 + K_P3_P2) * qp[1],
        K_P3_P2 * qp[1] - KE3_P3 * qp[2],
    ]
}

/// Active pramlintide concentration P = (QP2 + QP3) / VP in pg/mL (Eq 4).
#[inline(always)]
pub(crate) fn concentration_pg_per_ml(qp2_pg_per_kg: f64, qp3_pg_per_kg: f64) -> f64 {
    (qp2_pg_per_kg + qp3_pg_per_kg) / VP_ML_PER_KG
}

/// Which pramlintide sensitivity slows which gut transfer. The paper's Eqs 1-2 put SfP1 on
/// gut -> second compartment and SfP2 on second compartment -> plasma; the sources leave the
/// reading open, so the alternatives are a scenario setting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GutSlowing {
    /// SfP1 on D1 -> D2, SfP2 on D2 -> plasma (the paper's Eqs 1-2).
    #[default]
    Paper,
    /// SfP2 on D1 -> D2, SfP1 on D2 -> plasma.
    Swapped,
    /// Pramlintide has no effect on the gut (a control experiment).
    None,
}

impl GutSlowing {
    /// Every reading, in the README's order.
    pub const ALL: [GutSlowing; 3] = [GutSlowing::Paper, GutSlowing::Swapped, GutSlowing::None];

    /// The name as a scenario writes it.
    pub fn name(self) -> &'static str {
        match self {
            GutSlowing::Paper => "paper",
            GutSlowing::Swapped => "swapped",
            GutSlowing::None => "none",
        }
    }

    /// Sensitivities applied to the (first, second) gut transfers.
    pub fn sensitivities(self) -> (f64, f64) {
        match self {
            GutSlowing::Paper => (SF_P1, SF_P2),
            GutSlowing::Swapped => (SF_P2, SF_P1),
            GutSlowing::None => (0.0, 0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::integrator::rk4_step;

    /// Exact solution of the linear PK after a bolus `q0` into QP1 at t = 0.
    fn exact(q0: f64, t: f64) -> [f64; 3] {
        let a = K_P2_P1;
        let b = KE2_P2 + K_P3_P2;
        let c = KE3_P3;
        let (ea, eb, ec) = ((-a * t).exp(), (-b * t).exp(), (-c * t).exp());
        let qp1 = q0 * ea;
        let qp2 = q0 * a / (b - a) * (ea - eb);
        // QP3 = K_P3_P2 * q0 * a / (b - a) * [ (ea - ec)/(c - a) - (eb - ec)/(c - b) ].
        let qp3 = K_P3_P2 * q0 * a / (b - a) * ((ea - ec) / (c - a) - (eb - ec) / (c - b));
        [qp1, qp2, qp3]
    }

    /// Largest error over 10 h, as a fraction of the dose, with RK4 substeps of `h` minutes.
    fn worst_error(h: f64) -> f64 {
        let q0 = 45.0e6 / 70.0; // 45 mcg in a 70 kg patient, pg/kg
        let mut x = [q0, 0.0, 0.0];
        let per_minute = (1.0 / h).round() as usize;
        let mut worst: f64 = 0.0;
        for minute in 1..=600 {
            for _ in 0..per_minute {
                rk4_step(&mut x, h, |s| pk_derivatives(*s, 0.0));
            }
            let e = exact(q0, f64::from(minute));
            for i in 0..3 {
                worst = worst.max((x[i] - e[i]).abs() / q0);
            }
        }
        worst
    }

    #[test]
    fn pk_matches_exact_linear_solution() {
        // The fast intact-pramlintide mode (0.53 /min) bounds the accuracy at 1-min steps.
        let (e1, e4) = (worst_error(1.0), worst_error(0.25));
        assert!(e1 < 1e-4, "1-min error {e1}");
        assert!(e4 < 1e-6, "15-s error {e4}");
        let order = (e1 / e4).log(4.0);
        assert!((3.5..4.5).contains(&order), "observed order {order}");
    }

    #[test]
    fn steady_state_concentration_per_infusion_rate() {
        // Derived: P = 0.0401 * UP at steady state.
        let qp1 = 1.0 / K_P2_P1;
        let qp2 = K_P2_P1 * qp1 / (KE2_P2 + K_P3_P2);
        let qp3 = K_P3_P2 * qp2 / KE3_P3;
        let gain = concentration_pg_per_ml(qp2, qp3);
        assert!((gain - 0.0401).abs() < 5e-4, "{gain}");
        let d = pk_derivatives([qp1, qp2, qp3], 1.0);
        assert!(d.iter().all(|v| v.abs() < 1e-12));
    }
}
