//! State estimation from what a device knows: an extended Kalman filter on the process model.
//!
//! Each period: propagate the estimate through the nonlinear model (RK4, 1-min substeps) with
//! the insulin and pramlintide the pumps actually delivered, and the covariance through the
//! discrete linearisation of the last period; add announced (later: detected) meals to M1;
//! then correct with the CGM reading. Process noise enters only Q1, Q2, X and the
//! unexplained-appearance state D, so an unannounced meal shows up as a rising D (the MPC then
//! sees the glucose rise continue over its horizon), while the insulin and pramlintide states
//! follow the known doses exactly.

use super::covariance;
use super::kernels::zero_skipping::{mat_mat, mat_mat_transposed, mat_vec};
use super::model::{N, ProcessModel, ix};
use crate::plant::integrator::rk4_step;
use nalgebra::{SMatrix, SVector};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorSettings {
    /// CGM noise variance, (mg/dL)^2.
    pub cgm_variance: f64,
    /// Random-walk SD of D per period, mg/kg/min.
    pub disturbance_sd: f64,
    /// SD of Q1 and Q2 per period, mg/kg.
    pub glucose_sd: f64,
    /// SD of a detected meal's size, as a fraction of the detector's estimate. With it the
    /// filter can correct the meal in the gut (a size error, a false detection) instead of
    /// driving the integrating disturbance D away from zero, where it would stay for hours
    /// after the meal (docs/model.md, "Detected meals in the estimator"). 0: certain.
    pub detected_meal_sd_fraction: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        EstimatorSettings {
            cgm_variance: 9.0,
            disturbance_sd: 0.25,
            glucose_sd: 0.5,
            detected_meal_sd_fraction: DETECTED_MEAL_SD_FRACTION,
        }
    }
}

/// The default SD of a detected meal's size relative to the estimate: the insulin-only
/// network's relative RMS carbohydrate error on the held-out cohort under the pinned
/// data-collection controller (`trial mdd eval scenarios/mdd/heldout.toml`, column
/// `mdd_carb_rel_rmse`: 0.69), rounded to 0.05. A property of the detector measured on
/// patients the paper never saw, not a fit to any outcome; a test re-measures it.
pub const DETECTED_MEAL_SD_FRACTION: f64 = 0.7;

#[derive(Clone, Debug)]
pub(crate) struct Estimator {
    pub x: [f64; N],
    p: SMatrix<f64, N, N>,
    q: SMatrix<f64, N, N>,
    r: f64,
    /// Variance added to M1 per gram of a detected meal, squared: (sd fraction)^2.
    meal_variance_per_g2: f64,
    /// Is `p` on the covariance block (covariance.rs), so that its products may skip the
    /// rest? Cleared for good if a transition matrix ever leaves the block.
    on_block: bool,
}

impl Estimator {
    /// Starts from the first reading with the insulin states at their basal steady state and
    /// no unexplained appearance: the model's own physiology then says where glucose goes.
    pub fn new(
        model: &ProcessModel,
        settings: &EstimatorSettings,
        cgm_mg_dl: f64,
        basal_model: f64,
    ) -> Self {
        let mut x = model.steady_state(cgm_mg_dl, basal_model);
        x[ix::D] = 0.0;
        let mut q = SMatrix::<f64, N, N>::zeros();
        q[(ix::Q1, ix::Q1)] = settings.glucose_sd.powi(2);
        q[(ix::Q2, ix::Q2)] = settings.glucose_sd.powi(2);
        q[(ix::X, ix::X)] = (1e-4f64).powi(2);
        q[(ix::D, ix::D)] = settings.disturbance_sd.powi(2);
        let mut p = q * 4.0;
        p[(ix::Q1, ix::Q1)] = 25.0;
        Estimator {
            x,
            on_block: covariance::on_the_block(&p) && covariance::on_the_block(&q),
            p,
            q,
            r: settings.cgm_variance,
            meal_variance_per_g2: settings.detected_meal_sd_fraction.powi(2),
        }
    }

    /// Glucose estimate, mg/dL.
    pub fn glucose_mg_dl(&self) -> f64 {
        ProcessModel::glucose_mg_dl(&self.x)
    }

    /// One period forward under the delivered inputs (model units); `ad` is the discrete
    /// transition matrix of the last linearisation.
    pub fn predict(
        &mut self,
        model: &ProcessModel,
        u_i: f64,
        u_p: f64,
        period_min: f64,
        ad: &SMatrix<f64, N, N>,
    ) {
        let substeps = period_min.round() as usize;
        for _ in 0..substeps {
            rk4_step(&mut self.x, period_min / substeps as f64, |s| {
                model.derivatives(s, u_i, u_p)
            });
        }
        self.clamp();
        // ad P ad' + Q, on the covariance's block where it stays there, else skipping exact
        // zeros: the same bits either way (covariance.rs, zero_skipping.rs).
        self.on_block &= covariance::keeps_the_block(ad);
        if self.on_block {
            covariance::propagate(&mut self.p, ad, &self.q);
        } else {
            self.p = mat_mat_transposed(&mat_mat(ad, &self.p), ad) + self.q;
        }
    }

    /// Announced carbohydrate, grams, into the first gut compartment.
    pub fn add_meal(&mut self, carbs_g: f64) {
        self.x[ix::M1] += carbs_g;
    }

    /// A detected meal of about `carbs_g` grams, into the first gut compartment, with its
    /// size uncertain (variance added to M1).
    pub fn add_detected_meal(&mut self, carbs_g: f64) {
        self.x[ix::M1] += carbs_g;
        self.p[(ix::M1, ix::M1)] += self.meal_variance_per_g2 * carbs_g * carbs_g;
    }

    /// Kalman update with a CGM reading (mg/dL), Joseph form.
    pub fn update(&mut self, cgm_mg_dl: f64) {
        let mut h = SVector::<f64, N>::zeros();
        h[ix::Q1] = 1.0 / super::model::VDG_DL_PER_KG;
        let ph = mat_vec(&self.p, &h);
        let s = h.dot(&ph) + self.r;
        let k = ph / s;
        let innovation = cgm_mg_dl - self.glucose_mg_dl();
        for i in 0..N {
            self.x[i] += k[i] * innovation;
        }
        if self.on_block {
            covariance::correct(&mut self.p, &k, h[ix::Q1], self.r);
        } else {
            let ikh = SMatrix::<f64, N, N>::identity() - k * h.transpose();
            self.p = mat_mat_transposed(&mat_mat(&ikh, &self.p), &ikh) + k * k.transpose() * self.r;
        }
        self.clamp();
    }

    /// Keeps masses and concentrations physical.
    fn clamp(&mut self) {
        for i in [
            ix::Q2,
            ix::XI,
            ix::I,
            ix::X,
            ix::M1,
            ix::M2,
            ix::QP1,
            ix::QP2,
            ix::QP3,
        ] {
            self.x[i] = self.x[i].max(0.0);
        }
        self.x[ix::Q1] = self.x[ix::Q1].max(10.0 * super::model::VDG_DL_PER_KG);
    }
}

#[cfg(test)]
mod tests {
    use super::super::linearize::{Linearization, continuous, discretize};
    use super::super::model::u_per_h_to_model;
    use super::*;
    use crate::cohort::{OhsuPhysiology, therapy};
    use crate::plant::steady_state::steady_state;
    use crate::plant::{OhsuParams, OhsuPlant, Plant, PlantSettings};

    #[test]
    fn converges_to_the_plants_glucose_on_a_basal_day() {
        // The plant at 160 mg/dL on its programmed basal; the estimator starts 40 mg/dL off.
        let phys = OhsuPhysiology {
            weight_kg: 80.0,
            sf1_per_min_per_mu_l: 0.0019,
            sf2_per_min_per_mu_l: 0.0003,
            sf3_per_mu_l: 0.019,
        };
        let th = therapy::derive(&phys).unwrap();
        let params = OhsuParams::from_physiology(&phys);
        let mut plant = OhsuPlant::new(
            params.clone(),
            PlantSettings::default(),
            steady_state(&params, 160.0).unwrap().state,
        );
        let model = ProcessModel::new(80.0, th.basal_u_per_h, false, 10000.0);
        let basal_u = th.basal_u_per_h / 12.0;
        let ub = u_per_h_to_model(th.basal_u_per_h, 80.0);
        let mut est = Estimator::new(&model, &EstimatorSettings::default(), 200.0, ub);
        let mut worst_late: f64 = 0.0;
        for k in 0..288 {
            if k > 0 {
                let (a, c) = continuous(&model, &est.x, Linearization::Foh);
                let ad = discretize(&model, &a, &c, 5.0).ad;
                est.predict(&model, ub, 0.0, 5.0, &ad);
            }
            est.update(plant.glucose_mg_dl());
            if k >= 24 {
                worst_late = worst_late.max((est.glucose_mg_dl() - plant.glucose_mg_dl()).abs());
            }
            plant.advance(k * 5, 5, basal_u, 0.0).unwrap();
        }
        // After 2 h the estimate follows plasma glucose within 1 mg/dL for the rest of the day.
        assert!(worst_late < 1.0, "worst error after 2 h: {worst_late}");
    }

    /// The covariance on its block (covariance.rs) against the full products, bit for bit
    /// (a zero's sign aside), over a day of a pram-aware model with pramlintide on board
    /// and detected meals; and a transition matrix off the block takes the full products
    /// from then on.
    #[test]
    fn the_covariance_block_gives_the_full_products_bits() {
        let model = ProcessModel::new(75.0, 1.1, true, 10000.0);
        let ub = u_per_h_to_model(1.1, 75.0);
        let mut fast = Estimator::new(&model, &EstimatorSettings::default(), 180.0, ub);
        assert!(fast.on_block);
        let mut full = fast.clone();
        full.on_block = false;
        let same = |p: f64, q: f64| p.to_bits() == q.to_bits() || (p == 0.0 && q == 0.0);
        let mut compared = 0;
        for k in 0..288 {
            let (a, c) = continuous(&model, &fast.x, Linearization::Foh);
            let ad = discretize(&model, &a, &c, 5.0).ad;
            let pram = if k % 36 == 0 { 3e4 } else { 0.0 };
            fast.predict(&model, ub, pram, 5.0, &ad);
            full.predict(&model, ub, pram, 5.0, &ad);
            if k % 72 == 10 {
                fast.add_detected_meal(45.0);
                full.add_detected_meal(45.0);
            }
            let cgm = 150.0 + 40.0 * (k as f64 / 20.0).sin();
            fast.update(cgm);
            full.update(cgm);
            assert!(fast.on_block, "step {k}");
            for i in 0..N {
                assert!(same(fast.x[i], full.x[i]), "step {k}: x {i}");
                for j in 0..N {
                    assert!(same(fast.p[(i, j)], full.p[(i, j)]), "step {k}: p {i},{j}");
                    compared += usize::from(fast.p[(i, j)] != 0.0);
                }
            }
        }
        // Not vacuous: the block's 36 entries are mostly nonzero sums, the meal's included.
        assert!(compared > 288 * 30, "{compared}");
        assert!(fast.p[(ix::M2, ix::Q1)] != 0.0);
        // A transition matrix that takes M2 into the insulin chain leaves the block.
        let (a, c) = continuous(&model, &fast.x, Linearization::Foh);
        let mut ad = discretize(&model, &a, &c, 5.0).ad;
        ad[(ix::I, ix::M2)] = 1e-3;
        fast.predict(&model, ub, 0.0, 5.0, &ad);
        full.predict(&model, ub, 0.0, 5.0, &ad);
        assert!(!fast.on_block);
        assert!(fast.p[(ix::I, ix::Q1)] != 0.0);
        for i in 0..N {
            for j in 0..N {
                assert!(
                    same(fast.p[(i, j)], full.p[(i, j)]),
                    "off the block: p {i},{j}"
                );
            }
        }
    }
}
