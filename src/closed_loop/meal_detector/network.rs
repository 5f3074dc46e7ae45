//! The meal-detection network: fully connected layers (tanh) with two linear outputs, a meal
//! logit and a carbohydrate estimate (in units of `carb_scale_g`), as Mosquera-Lopez et al.
//! 2023 describe. Inference is written by hand from exported weights, laid out for it
//! ([`Inference`]: about half a microsecond per call, `trial bench`); training is in `crate::mdd`.
//!
//! The weights file is JSON (format `trial-mdd-v1`): the feature names it was trained on,
//! the layers, and a `training` record (command, data hash, seed, figures).

use super::features::{N_FEATURES, NAMES};
use crate::error::InputError;
use std::path::Path;

pub(crate) const FORMAT: &str = "trial-mdd-v1";
/// Widest layer a weights file may have.
pub(crate) const MAX_WIDTH: usize = 256;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Layer {
    /// Row-major, `outputs x inputs`.
    pub w: Vec<Vec<f64>>,
    pub b: Vec<f64>,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Network {
    pub format: String,
    pub features: Vec<String>,
    /// The carbohydrate head predicts grams / carb_scale_g.
    pub carb_scale_g: f64,
    pub layers: Vec<Layer>,
    /// Provenance: command, data hash, seed, loss, ... (free-form).
    #[serde(default)]
    pub training: serde_json::Value,
}

/// The two outputs of one forward pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Output {
    pub logit: f64,
    pub carbs_g: f64,
}

impl Output {
    pub fn probability(&self) -> f64 {
        1.0 / (1.0 + (-self.logit).exp())
    }
}

impl Network {
    /// A network of the given layer widths (inputs first, 2 outputs last) with weights from `init`.
    pub fn new(
        widths: &[usize],
        carb_scale_g: f64,
        mut init: impl FnMut(usize, usize) -> f64,
    ) -> Self {
        let layers = widths
            .windows(2)
            .map(|w| Layer {
                w: (0..w[1])
                    .map(|_| (0..w[0]).map(|_| init(w[0], w[1])).collect())
                    .collect(),
                b: vec![0.0; w[1]],
            })
            .collect();
        Network {
            format: FORMAT.to_string(),
            features: NAMES.iter().map(|s| s.to_string()).collect(),
            carb_scale_g,
            layers,
            training: serde_json::Value::Null,
        }
    }

    /// Forward pass keeping every layer's activations (inputs first): for training.
    pub fn activations(&self, x: &[f64]) -> Vec<Vec<f64>> {
        let mut acts = vec![x.to_vec()];
        let last = self.layers.len() - 1;
        for (li, layer) in self.layers.iter().enumerate() {
            let input = acts.last().expect("at least the input");
            let out: Vec<f64> = layer
                .w
                .iter()
                .zip(&layer.b)
                .map(|(row, b)| {
                    let z = b + row.iter().zip(input).map(|(w, x)| w * x).sum::<f64>();
                    if li == last { z } else { z.tanh() }
                })
                .collect();
            acts.push(out);
        }
        acts
    }

    /// The in-loop form of these weights ([`Inference`]).
    pub fn inference(&self) -> Inference {
        let layers = self
            .layers
            .iter()
            .map(|layer| {
                let width = layer.w.first().map_or(0, Vec::len);
                let groups = layer.b.len().div_ceil(SIDE);
                let mut w = vec![0.0; groups * width * SIDE];
                let mut b = vec![0.0; groups * SIDE];
                for (o, (row, &bias)) in layer.w.iter().zip(&layer.b).enumerate() {
                    let (group, c) = (o / SIDE, o % SIDE);
                    for (i, &v) in row.iter().enumerate() {
                        w[(group * width + i) * SIDE + c] = v;
                    }
                    b[o] = bias;
                }
                Packed {
                    width,
                    outputs: layer.b.len(),
                    w,
                    b,
                }
            })
            .collect();
        Inference {
            widest: self.layers.iter().map(|l| l.b.len()).max().unwrap_or(0),
            layers,
            carb_scale_g: self.carb_scale_g,
        }
    }

    /// Loads and checks a weights file; every problem names the file and the field.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        let text = crate::input_file::read_to_string(path, "(file)")?;
        let net: Network = crate::error::parse_json(text.as_bytes(), "(json)").map_err(|e| {
            InputError::new(path, e.field, format!("not a weights file: {}", e.message))
                .at(e.line, e.column)
        })?;
        if net.format != FORMAT {
            return Err(InputError::new(
                path,
                "format",
                format!("`{}` is not `{FORMAT}`", net.format),
            ));
        }
        if net.features != NAMES {
            return Err(InputError::new(
                path,
                "features",
                "trained on other features than this version computes",
            ));
        }
        if !(net.carb_scale_g.is_finite() && net.carb_scale_g > 0.0) {
            return Err(InputError::new(
                path,
                "carb_scale_g",
                "must be a positive number",
            ));
        }
        let mut width = N_FEATURES;
        for (i, l) in net.layers.iter().enumerate() {
            let bad = l.b.is_empty()
                || l.b.len() > MAX_WIDTH
                || l.w.len() != l.b.len()
                || l.w.iter().any(|r| r.len() != width);
            if bad {
                return Err(InputError::new(
                    path,
                    format!("layers[{i}]"),
                    format!(
                        "expected {} x {width} weights and as many biases",
                        l.b.len()
                    ),
                ));
            }
            if l.w.iter().flatten().chain(&l.b).any(|v| !v.is_finite()) {
                return Err(InputError::new(
                    path,
                    format!("layers[{i}]"),
                    "weights must be finite",
                ));
            }
            width = l.b.len();
        }
        if net.layers.is_empty() || width != 2 {
            return Err(InputError::new(
                path,
                "layers",
                "the last layer must have 2 outputs (meal logit, carbohydrate)",
            ));
        }
        Ok(net)
    }

    /// The JSON text written to `models/` (floats in shortest round-trip form: reloads bit for bit).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a network serialises") + "\n"
    }
}

/// Outputs computed side by side in the in-loop pass: each its own sum in its own order, so
/// that the sums do not wait on one another (eight keep the adder busy while each waits on
/// its last addition), and adjacent in memory, so that two go in one instruction.
const SIDE: usize = 8;

/// One layer's weights in groups of [`SIDE`] outputs, input by input: `w[(group * width +
/// i) * SIDE + c]` is output `group * SIDE + c`'s weight of input i; a short last group is
/// padded with zero weights, whose sums are dropped.
#[derive(Clone, Debug, PartialEq)]
struct Packed {
    width: usize,
    outputs: usize,
    w: Vec<f64>,
    b: Vec<f64>,
}

/// A network laid out for the in-loop pass ([`Network::inference`]): one forward pass
/// without allocating, each output's sum in the order of [`Network::activations`] (from
/// -0.0, as `Iterator::sum` starts, over the inputs in turn, then the bias).
#[derive(Clone, Debug, PartialEq)]
pub struct Inference {
    layers: Vec<Packed>,
    /// The widest layer's number of outputs.
    widest: usize,
    carb_scale_g: f64,
}

impl Inference {
    /// One forward pass with the detector's own tanh (`super::tanh`: the same bits on every
    /// machine, within a few units in the last place of libm's, which training keeps).
    pub fn forward(&self, x: &[f64; N_FEATURES]) -> Output {
        self.forward_with(x, super::tanh::tanh_each)
    }

    /// [`Inference::forward`] with a given activation of sixteen values at once: with libm's
    /// tanh on each, the bits of [`Network::activations`].
    #[inline(always)]
    pub fn forward_with(
        &self,
        x: &[f64; N_FEATURES],
        tanh: impl Fn(&mut [f64; TANH_SIDE]),
    ) -> Output {
        // The layers' outputs on the stack, as wide as the widest layer needs (rounded up
        // to a width compiled for), so that a pass does not zero more than it uses.
        if self.widest <= NARROW {
            self.pass::<NARROW>(x, tanh)
        } else {
            self.pass::<MAX_WIDTH>(x, tanh)
        }
    }

    /// The forward pass with output buffers of W entries (at least the widest layer's).
    #[inline(always)]
    fn pass<const W: usize>(
        &self,
        x: &[f64; N_FEATURES],
        tanh: impl Fn(&mut [f64; TANH_SIDE]),
    ) -> Output {
        // The first layer reads the features; each after it the buffer the one before wrote.
        let mut buffers = [[0.0f64; W]; 2];
        let last = self.layers.len() - 1;
        for (li, layer) in self.layers.iter().enumerate() {
            let [even, odd] = &mut buffers;
            let (input, output): (&[f64], &mut [f64; W]) = match li {
                0 => (x, even),
                _ if li % 2 == 1 => (&even[..layer.width], odd),
                _ => (&odd[..layer.width], even),
            };
            layer.apply(input, output, li != last, &tanh);
        }
        let out = &buffers[last % 2];
        Output {
            logit: out[0],
            carbs_g: out[1] * self.carb_scale_g,
        }
    }
}

impl Packed {
    /// This layer's outputs from `input` into `output`, through `tanh` if `activate`.
    #[inline(always)]
    fn apply(
        &self,
        input: &[f64],
        output: &mut [f64],
        activate: bool,
        tanh: &impl Fn(&mut [f64; TANH_SIDE]),
    ) {
        let groups = self.w.chunks_exact(self.width * SIDE);
        for (o0, (w, biases)) in groups.zip(self.b.chunks_exact(SIDE)).enumerate() {
            let mut sums = [-0.0f64; SIDE];
            for (wi, xi) in w.chunks_exact(SIDE).zip(input) {
                let wi: &[f64; SIDE] = wi.try_into().expect("a group's weights");
                sums = std::array::from_fn(|c| sums[c] + wi[c] * xi);
            }
            let sums: [f64; SIDE] = std::array::from_fn(|c| biases[c] + sums[c]);
            let o = o0 * SIDE;
            let kept = SIDE.min(self.outputs - o);
            // (A whole group by a copy of fixed length, which the compiler writes as moves,
            // not as a call to memcpy.)
            if kept == SIDE {
                output[o..o + SIDE].copy_from_slice(&sums);
            } else {
                output[o..o + kept].copy_from_slice(&sums[..kept]);
            }
        }
        // The activation over TANH_SIDE outputs at a time: tanh is a chain of some thirty
        // dependent operations, and that many side by side keep the processor busy while
        // each waits on its last result.
        if activate {
            let used = self.outputs.div_ceil(TANH_SIDE) * TANH_SIDE;
            for chunk in output[..used].chunks_exact_mut(TANH_SIDE) {
                tanh(chunk.try_into().expect("a chunk of TANH_SIDE"));
            }
        }
    }
}

/// Outputs activated side by side (the output buffers' widths are multiples of it).
const TANH_SIDE: usize = 16;
const _: () = assert!(NARROW % TANH_SIDE == 0 && MAX_WIDTH % TANH_SIDE == 0);

/// The output buffers' width for networks no wider than it (the committed ones are 32 wide).
const NARROW: usize = 32;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_json_bit_for_bit() {
        let mut k = 0.0;
        let net = Network::new(&[N_FEATURES, 4, 2], 50.0, |_, _| {
            k += 0.1;
            (k * 7.3f64).sin() / 3.0
        });
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.json");
        std::fs::write(&p, net.to_json()).unwrap();
        let back = Network::load(&p).unwrap();
        assert_eq!(back, net);
    }

    /// The in-loop pass (outputs summed eight side by side, from packed weights) gives the training path's bits on
    /// random inputs with libm's tanh, and within 1e-14 of them with the detector's own,
    /// with the committed weights (layers of 32, 16 and 2: whole groups and a short one),
    /// with layers of 13 and 5, and with one wider than the narrow buffers.
    #[test]
    fn the_in_loop_pass_is_the_training_pass() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/mdd_insulin_only.json");
        let committed = Network::load(Path::new(path)).unwrap();
        let mut k = 0.0;
        let odd = Network::new(&[N_FEATURES, 13, 5, 2], 50.0, |_, _| {
            k += 0.37;
            (k * 3.1f64).sin()
        });
        // Wider than the narrow buffers (`NARROW`): the pass with the widest.
        let wide = Network::new(&[N_FEATURES, NARROW + 6, 2], 50.0, |_, _| {
            k += 0.29;
            (k * 1.7f64).sin() / 4.0
        });
        let mut rng = crate::rng::Rng::from_seed(5);
        let mut worst = 0.0f64;
        for net in [&committed, &odd, &wide] {
            let inference = net.inference();
            for _ in 0..500 {
                let x: [f64; N_FEATURES] = std::array::from_fn(|_| 2.0 * rng.normal());
                let out = inference.forward_with(&x, |v| v.iter_mut().for_each(|v| *v = v.tanh()));
                let acts = net.activations(&x).pop().unwrap();
                assert_eq!(out.logit.to_bits(), acts[0].to_bits());
                assert_eq!(
                    out.carbs_g.to_bits(),
                    (acts[1] * net.carb_scale_g).to_bits()
                );
                let ours = inference.forward(&x);
                worst = worst.max((ours.logit - acts[0]).abs() / acts[0].abs().max(1.0));
            }
        }
        assert!(worst < 1e-14, "{worst}");
        assert!(
            worst > 0.0,
            "the two tanh agree everywhere: is the test still testing?"
        );
    }

    #[test]
    fn malformed_files_name_the_field() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.json");
        let net = Network::new(&[N_FEATURES, 3, 2], 50.0, |_, _| 0.1);
        let mut bad = net.clone();
        bad.layers[1].w[0].pop();
        std::fs::write(&p, bad.to_json()).unwrap();
        assert_eq!(Network::load(&p).unwrap_err().field, "layers[1]");
        std::fs::write(&p, "{").unwrap();
        assert_eq!(Network::load(&p).unwrap_err().field, "(json)");
        assert_eq!(
            Network::load(&dir.path().join("absent.json"))
                .unwrap_err()
                .field,
            "(file)"
        );
    }
}
