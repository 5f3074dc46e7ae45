//! An affine-invariant ensemble sampler (Goodman and Weare 2010, "Ensemble samplers with
//! affine invariance", the stretch move), with the convergence checks the fit reports: the
//! split R-hat of each coordinate over the walkers' chains (Gelman et al. 2013, BDA3 11.4)
//! and its integrated autocorrelation time from the walkers' mean autocorrelation function,
//! summed up to the first lag M >= 5 tau (Sokal's window), as Foreman-Mackey et al. advise for
//! ensembles. Each half of the ensemble moves together, its walkers' densities evaluated in
//! parallel; every walker draws from its own stream (seed, iteration, walker), so the chain
//! does not depend on the number of threads.

use crate::rng::{Rng, mix};
use rayon::prelude::*;

/// The stretch move's scale (Goodman and Weare's a = 2).
const STRETCH: f64 = 2.0;

/// How a run goes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Plan {
    pub walkers: usize,
    pub burn_in: usize,
    pub iterations: usize,
    pub seed: u64,
}

/// The kept part of a run: `chains[w][t]` is walker w's point at kept iteration t.
#[derive(Clone, Debug)]
pub(crate) struct Chains {
    pub chains: Vec<Vec<Vec<f64>>>,
    pub log_density: Vec<Vec<f64>>,
    /// Accepted moves over proposed ones, burn-in included.
    pub acceptance: f64,
}

/// Runs the ensemble from `start` (one point per walker) on `log_density` (-inf where the
/// density is zero).
pub(crate) fn run(
    plan: Plan,
    start: Vec<Vec<f64>>,
    log_density: &(dyn Fn(&[f64]) -> f64 + Sync),
) -> Chains {
    let w = plan.walkers;
    assert!(w >= 4 && w % 2 == 0 && start.len() == w);
    let dim = start[0].len();
    let mut points = start;
    let mut lp: Vec<f64> = points.par_iter().map(|z| log_density(z)).collect();
    let mut chains = vec![Vec::with_capacity(plan.iterations); w];
    let mut lps = vec![Vec::with_capacity(plan.iterations); w];
    let mut accepted = 0usize;
    let half = w / 2;
    for t in 0..plan.burn_in + plan.iterations {
        for side in 0..2 {
            let (movers, others) = if side == 0 {
                (0..half, half..w)
            } else {
                (half..w, 0..half)
            };
            let others: Vec<Vec<f64>> = points[others].to_vec();
            let moved: Vec<(Vec<f64>, f64, bool)> = movers
                .clone()
                .into_par_iter()
                .map(|k| {
                    let mut rng = Rng::from_seed(mix(mix(plan.seed, t as u64), k as u64));
                    // z ~ g(z) ∝ 1/sqrt(z) on [1/a, a]
                    let u = rng.uniform();
                    let z = ((STRETCH - 1.0) * u + 1.0).powi(2) / STRETCH;
                    let partner = &others[rng.integer_in(0, half as u32 - 1) as usize];
                    let proposal: Vec<f64> = (0..dim)
                        .map(|i| partner[i] + z * (points[k][i] - partner[i]))
                        .collect();
                    let lp_new = log_density(&proposal);
                    let log_ratio = (dim as f64 - 1.0) * z.ln() + lp_new - lp[k];
                    if lp_new.is_finite() && rng.uniform().ln() < log_ratio {
                        (proposal, lp_new, true)
                    } else {
                        (points[k].clone(), lp[k], false)
                    }
                })
                .collect();
            for (k, (p, l, ok)) in movers.zip(moved) {
                points[k] = p;
                lp[k] = l;
                accepted += usize::from(ok);
            }
        }
        if t >= plan.burn_in {
            for k in 0..w {
                chains[k].push(points[k].clone());
                lps[k].push(lp[k]);
            }
        }
    }
    Chains {
        chains,
        log_density: lps,
        acceptance: accepted as f64 / (w * (plan.burn_in + plan.iterations)) as f64,
    }
}

impl Chains {
    /// Coordinate `i` of walker `w`'s chain.
    fn series(&self, w: usize, i: usize) -> Vec<f64> {
        self.chains[w].iter().map(|p| p[i]).collect()
    }

    /// `n` draws spread evenly over the kept iterations, the walkers taken in turn (draw j
    /// is walker j mod W), so that every walker's chain contributes.
    pub(crate) fn draws(&self, n: usize) -> Vec<(Vec<f64>, f64)> {
        let w = self.chains.len();
        let iterations = self.chains[0].len();
        (0..n)
            .map(|j| {
                let t = (j * iterations) / n + iterations / (2 * n);
                let k = j % w;
                (self.chains[k][t].clone(), self.log_density[k][t])
            })
            .collect()
    }

    /// Split R-hat of coordinate `i`: each walker's chain cut in halves, between-chain
    /// against within-chain variance.
    pub(crate) fn split_r_hat(&self, i: usize) -> f64 {
        let halves: Vec<Vec<f64>> = (0..self.chains.len())
            .flat_map(|w| {
                let s = self.series(w, i);
                let n = s.len() / 2;
                [s[..n].to_vec(), s[n..2 * n].to_vec()]
            })
            .collect();
        let n = halves[0].len() as f64;
        let means: Vec<f64> = halves.iter().map(|h| crate::stats::mean(h)).collect();
        let within = halves
            .iter()
            .map(|h| crate::stats::sd(h).powi(2))
            .sum::<f64>()
            / halves.len() as f64;
        let between = n * crate::stats::sd(&means).powi(2);
        let var = (n - 1.0) / n * within + between / n;
        (var / within).sqrt()
    }

    /// Integrated autocorrelation time of coordinate `i`, in iterations (module header).
    pub(crate) fn autocorrelation_time(&self, i: usize) -> f64 {
        let w = self.chains.len();
        let n = self.chains[0].len();
        let mut rho = vec![0.0; n];
        let mut moving = 0usize;
        for k in 0..w {
            let s = self.series(k, i);
            let m = crate::stats::mean(&s);
            let c0: f64 = s.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n as f64;
            if c0 <= 0.0 {
                continue;
            }
            moving += 1;
            for (lag, r) in rho.iter_mut().enumerate().take(n / 2) {
                let c: f64 = (0..n - lag)
                    .map(|t| (s[t] - m) * (s[t + lag] - m))
                    .sum::<f64>()
                    / n as f64;
                *r += c / c0;
            }
        }
        if moving == 0 {
            // No walker moved: no estimate (the fit report flags it).
            return f64::NAN;
        }
        // The mean over the walkers that moved.
        for r in &mut rho {
            *r /= moving as f64;
        }
        let mut tau = 1.0;
        for (lag, r) in rho.iter().enumerate().take(n / 2).skip(1) {
            tau += 2.0 * r;
            if lag as f64 >= 5.0 * tau {
                return tau.max(1.0);
            }
        }
        // The window never closed within half the chain: tau is longer than it can say.
        f64::NAN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A correlated 2-D normal: the sampler's mean and covariance must come out right, and
    /// the same seed gives the same chain on 1 thread and on 2.
    #[test]
    fn samples_a_correlated_normal_and_does_not_depend_on_threads() {
        // Covariance [[1, 0.9 * 3], [0.9 * 3, 9]], mean (1, -2).
        let lp = |z: &[f64]| {
            let (x, y) = (z[0] - 1.0, (z[1] + 2.0) / 3.0);
            -0.5 * (x * x - 1.8 * x * y + y * y) / (1.0 - 0.81)
        };
        let plan = Plan {
            walkers: 16,
            burn_in: 300,
            iterations: 3000,
            seed: 7,
        };
        // A small ball away from the mode (not a line: the walkers never leave the affine
        // span of their start).
        let mut rng = Rng::from_seed(3);
        let start: Vec<Vec<f64>> = (0..16)
            .map(|_| vec![0.01 * rng.normal(), 0.01 * rng.normal()])
            .collect();
        let run_on = |threads| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| run(plan, start.clone(), &lp))
        };
        let c = run_on(2);
        assert_eq!(c.chains, run_on(1).chains);
        let all: Vec<&Vec<f64>> = c.chains.iter().flatten().collect();
        let mean = |i: usize| all.iter().map(|p| p[i]).sum::<f64>() / all.len() as f64;
        let (mx, my) = (mean(0), mean(1));
        let var = |i: usize, m: f64| {
            all.iter().map(|p| (p[i] - m).powi(2)).sum::<f64>() / all.len() as f64
        };
        let cov = all.iter().map(|p| (p[0] - mx) * (p[1] - my)).sum::<f64>() / all.len() as f64;
        assert!(
            (mx - 1.0).abs() < 0.1 && (my + 2.0).abs() < 0.3,
            "{mx} {my}"
        );
        assert!((var(0, mx) - 1.0).abs() < 0.15, "{}", var(0, mx));
        assert!((var(1, my) - 9.0).abs() < 1.4, "{}", var(1, my));
        let rho = cov / (var(0, mx) * var(1, my)).sqrt();
        assert!((rho - 0.9).abs() < 0.03, "{rho}");
        assert!(c.split_r_hat(0) < 1.05 && c.split_r_hat(1) < 1.05);
        let tau = c.autocorrelation_time(0);
        assert!(tau > 1.0 && tau < 150.0, "{tau}");
        assert!(c.acceptance > 0.2 && c.acceptance < 0.9, "{}", c.acceptance);
        let draws = c.draws(100);
        assert_eq!(draws.len(), 100);
        // Every walker contributes (draw j is walker j mod 16).
        for (j, (z, _)) in draws.iter().enumerate() {
            let t = (j * 3000) / 100 + 15;
            assert_eq!(z, &c.chains[j % 16][t]);
        }
    }

    #[test]
    fn split_r_hat_flags_walkers_stuck_apart() {
        // Half the walkers at one mode, half at another: R-hat far above 1.
        let chains = Chains {
            chains: (0..8)
                .map(|w| {
                    (0..200)
                        .map(|t| vec![if w < 4 { 0.0 } else { 10.0 } + (t % 7) as f64 * 0.1])
                        .collect()
                })
                .collect(),
            log_density: vec![vec![0.0; 200]; 8],
            acceptance: 0.3,
        };
        assert!(chains.split_r_hat(0) > 3.0);
    }
}
