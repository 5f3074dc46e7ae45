//! `trial mdd train`: a deterministic mini-batch Adam trainer for the two-headed network,
//! written here (a training crate would add minutes to every build, and candle's logit BCE is
//! unstable in f32, crate-notes.md). Everything is f64, single-threaded, in a fixed order, so
//! the same data, seed and settings give the same weights bit for bit.
//!
//! Loss per row: BCE(meal logit, label) in its stable form max(z, 0) - z y + ln(1 + e^-|z|),
//! plus `carb_weight` x label x (carb output - grams / carb_scale)^2 (the carbohydrate head
//! learns only from rows with a meal). Weights start Xavier-uniform from the training seed's RNG.

use super::dataset::Rows;
use crate::closed_loop::meal_detector::features::N_FEATURES;
use crate::closed_loop::meal_detector::network::Network;
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TrainSettings {
    pub hidden: Vec<usize>,
    pub epochs: usize,
    pub batch: usize,
    pub learning_rate: f64,
    pub carb_weight: f64,
    pub carb_scale_g: f64,
    pub seed: u64,
    /// Every k-th row is held out for the validation loss.
    pub validation_every: usize,
}

impl Default for TrainSettings {
    fn default() -> Self {
        TrainSettings {
            hidden: vec![32, 16],
            epochs: 12,
            batch: 128,
            learning_rate: 1e-3,
            carb_weight: 1.0,
            carb_scale_g: 50.0,
            seed: 1,
            validation_every: 10,
        }
    }
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TrainReport {
    pub train_rows: usize,
    pub validation_rows: usize,
    pub positive_fraction: f64,
    /// Mean loss over the training rows after each epoch.
    pub train_loss: Vec<f64>,
    pub validation_loss: f64,
}

fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

/// Loss of one row and its gradient with respect to the two outputs.
fn loss_and_grad(out: &[f64], y: f64, carbs_scaled: f64, carb_weight: f64) -> (f64, [f64; 2]) {
    let z = out[0];
    let bce = z.max(0.0) - z * y + (-z.abs()).exp().ln_1p();
    let e = out[1] - carbs_scaled;
    let loss = bce + carb_weight * y * e * e;
    (loss, [sigmoid(z) - y, 2.0 * carb_weight * y * e])
}

/// Adds d(loss)/d(weights) of one row to `grads` (same shape as the layers); returns the loss.
pub(crate) fn accumulate(
    net: &Network,
    x: &[f64],
    y: f64,
    carbs_g: f64,
    carb_weight: f64,
    grads: &mut [(Vec<Vec<f64>>, Vec<f64>)],
) -> f64 {
    let acts = net.activations(x);
    let (loss, g) = loss_and_grad(
        acts.last().expect("output"),
        y,
        carbs_g / net.carb_scale_g,
        carb_weight,
    );
    let mut delta = g.to_vec();
    for l in (0..net.layers.len()).rev() {
        let input = &acts[l];
        let (gw, gb) = &mut grads[l];
        for (o, d) in delta.iter().enumerate() {
            gb[o] += d;
            for (i, a) in input.iter().enumerate() {
                gw[o][i] += d * a;
            }
        }
        if l > 0 {
            let w = &net.layers[l].w;
            delta = (0..input.len())
                .map(|i| {
                    let back: f64 = delta.iter().enumerate().map(|(o, d)| d * w[o][i]).sum();
                    back * (1.0 - input[i] * input[i])
                })
                .collect();
        }
    }
    loss
}

fn zeros_like(net: &Network) -> Vec<(Vec<Vec<f64>>, Vec<f64>)> {
    net.layers
        .iter()
        .map(|l| {
            (
                l.w.iter().map(|r| vec![0.0; r.len()]).collect(),
                vec![0.0; l.b.len()],
            )
        })
        .collect()
}

/// Mean loss of `net` over the rows `idx`.
pub(crate) fn mean_loss(net: &Network, rows: &Rows, idx: &[usize], carb_weight: f64) -> f64 {
    let total: f64 = idx
        .iter()
        .map(|&i| {
            let out = net.activations(&rows.features[i]).pop().expect("output");
            loss_and_grad(
                &out,
                rows.label_meal[i],
                rows.label_carbs_g[i] / net.carb_scale_g,
                carb_weight,
            )
            .0
        })
        .sum();
    total / idx.len().max(1) as f64
}

/// Trains a network on `rows`.
pub fn train(rows: &Rows, s: &TrainSettings) -> (Network, TrainReport) {
    let mut rng = Rng::from_seed(s.seed);
    let mut widths = vec![N_FEATURES];
    widths.extend(&s.hidden);
    widths.push(2);
    let mut net = Network::new(&widths, s.carb_scale_g, |fan_in, fan_out| {
        let limit = (6.0 / (fan_in + fan_out) as f64).sqrt();
        rng.uniform_in(-limit, limit)
    });
    let (mut train_idx, mut val_idx): (Vec<usize>, Vec<usize>) =
        (0..rows.len()).partition(|i| (i + 1) % s.validation_every.max(2) != 0);
    let mut m = zeros_like(&net);
    let mut v = zeros_like(&net);
    let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8);
    let mut step = 0i32;
    let mut train_loss = Vec::with_capacity(s.epochs);
    for _ in 0..s.epochs {
        // Fisher-Yates with our RNG: a fixed order for a fixed seed.
        for i in (1..train_idx.len()).rev() {
            let j = rng.integer_in(0, i as u32) as usize;
            train_idx.swap(i, j);
        }
        let mut epoch_loss = 0.0;
        for batch in train_idx.chunks(s.batch) {
            let mut g = zeros_like(&net);
            for &i in batch {
                epoch_loss += accumulate(
                    &net,
                    &rows.features[i],
                    rows.label_meal[i],
                    rows.label_carbs_g[i],
                    s.carb_weight,
                    &mut g,
                );
            }
            step += 1;
            let scale = 1.0 / batch.len() as f64;
            let (c1, c2) = (1.0 - b1.powi(step), 1.0 - b2.powi(step));
            for (l, layer) in net.layers.iter_mut().enumerate() {
                let params = layer.w.iter_mut().flatten().chain(layer.b.iter_mut());
                let grads = g[l].0.iter().flatten().chain(g[l].1.iter());
                let (mw, mb) = &mut m[l];
                let (vw, vb) = &mut v[l];
                let ms = mw.iter_mut().flatten().chain(mb.iter_mut());
                let vs = vw.iter_mut().flatten().chain(vb.iter_mut());
                for (((p, gr), mi), vi) in params.zip(grads).zip(ms).zip(vs) {
                    let gr = gr * scale;
                    *mi = b1 * *mi + (1.0 - b1) * gr;
                    *vi = b2 * *vi + (1.0 - b2) * gr * gr;
                    *p -= s.learning_rate * (*mi / c1) / ((*vi / c2).sqrt() + eps);
                }
            }
        }
        train_loss.push(epoch_loss / train_idx.len().max(1) as f64);
    }
    val_idx.sort_unstable();
    let report = TrainReport {
        train_rows: train_idx.len(),
        validation_rows: val_idx.len(),
        positive_fraction: rows.label_meal.iter().sum::<f64>() / rows.len().max(1) as f64,
        validation_loss: mean_loss(&net, rows, &val_idx, s.carb_weight),
        train_loss,
    };
    (net, report)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Network {
        let mut rng = Rng::from_seed(5);
        Network::new(&[N_FEATURES, 5, 3, 2], 50.0, |_, _| {
            rng.uniform_in(-0.5, 0.5)
        })
    }

    /// The weight (i < inputs) or bias (i == inputs) of output `o` in layer `l`.
    fn param(net: &mut Network, l: usize, o: usize, i: usize) -> &mut f64 {
        if i == net.layers[l].w[o].len() {
            &mut net.layers[l].b[o]
        } else {
            &mut net.layers[l].w[o][i]
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)]
    fn gradients_match_finite_differences() {
        let mut net = tiny();
        let mut rng = Rng::from_seed(6);
        let x: Vec<f64> = (0..N_FEATURES).map(|_| rng.normal()).collect();
        for (y, carbs) in [(1.0, 40.0), (0.0, 0.0)] {
            let mut g = zeros_like(&net);
            accumulate(&net, &x, y, carbs, 1.0, &mut g);
            let loss = |n: &Network| {
                let out = n.activations(&x).pop().unwrap();
                loss_and_grad(&out, y, carbs / n.carb_scale_g, 1.0).0
            };
            for l in 0..net.layers.len() {
                for o in 0..net.layers[l].b.len() {
                    let inputs = net.layers[l].w[o].len();
                    for i in 0..=inputs {
                        let h = 1e-6;
                        let orig = *param(&mut net, l, o, i);
                        *param(&mut net, l, o, i) = orig + h;
                        let up = loss(&net);
                        *param(&mut net, l, o, i) = orig - h;
                        let down = loss(&net);
                        *param(&mut net, l, o, i) = orig;
                        let fd = (up - down) / (2.0 * h);
                        let an = if i == inputs { g[l].1[o] } else { g[l].0[o][i] };
                        assert!(
                            (fd - an).abs() < 1e-6 * (1.0 + fd.abs()),
                            "layer {l} out {o} in {i}: {fd} vs {an}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn training_is_deterministic_and_learns_a_separable_rule() {
        // Label = feature 3 > 0: a learnable toy problem.
        let mut rng = Rng::from_seed(8);
        let mut rows = Rows::default();
        for _ in 0..2000 {
            let f: [f64; N_FEATURES] = std::array::from_fn(|_| rng.normal());
            let y = if f[3] > 0.0 { 1.0 } else { 0.0 };
            rows.patient_id.push(String::new());
            rows.minutes.push(0);
            rows.features.push(f);
            rows.label_meal.push(y);
            rows.label_carbs_g.push(y * (30.0 + 10.0 * f[5]));
        }
        let s = TrainSettings {
            epochs: 15,
            ..Default::default()
        };
        let (a, ra) = train(&rows, &s);
        let (b, _) = train(&rows, &s);
        assert_eq!(a, b, "same data and seed, same weights");
        assert!(
            ra.validation_loss < 0.25,
            "validation loss {}",
            ra.validation_loss
        );
        assert!(ra.train_loss.last().unwrap() < &ra.train_loss[0]);
    }
}
