//! The prediction over the horizon: the free response from the state estimate and the unit
//! step responses of each input, from which the condensed QP's Gamma is assembled
//! ([`super::condense`]).

use super::kernels::zero_skipping;

use super::kernels::lanes::Lanes;
use super::kernels::structure;
use super::model::N;
use nalgebra::{SMatrix, SVector};

/// What the prediction over the horizon starts from, as plain arrays.
pub(super) struct Horizon {
    pub(super) x0: [f64; N],
    pub(super) cd: [f64; N],
    /// The known input's effect per period (basal pramlintide), where there is one.
    pub(super) known: Option<[f64; N]>,
    /// This period's meal bolus, already decided, in the first step.
    pub(super) bolus: [f64; N],
    pub(super) b_ins: [f64; N],
    /// The pramlintide channel, where the MPC chooses pramlintide.
    pub(super) b_pram: Option<[f64; N]>,
    pub(super) c_row: f64,
}

impl Horizon {
    /// The free response and unit step responses ([`Horizon::run`]) by the kernel `ad`
    /// allows: by the model's structure where Ad fits it (straight-line products,
    /// structure/), the free response and the insulin step side by side, else by Ad's
    /// nonzeros (zero_skipping.rs). Either way each glucose is the sum of the same nonzero
    /// terms in the same order (ORDER): a zero term that one way adds and the other does not
    /// changes no nonzero sum. A unit step of pramlintide moves only glucose, the gut and
    /// the pramlintide chain.
    pub(super) fn respond(
        &self,
        ad: &SMatrix<f64, N, N>,
        b_ins: &SVector<f64, N>,
        np: usize,
        out: (&mut Vec<f64>, &mut [f64], &mut [f64]),
    ) {
        // The unaware pattern lies inside the aware one, so either fit allows the aware kernel.
        let unaware = structure::fits(ad, &structure::UNAWARE_OFF);
        let aware = unaware || structure::fits(ad, &structure::AWARE_OFF);
        if aware {
            let a = structure::entries(ad);
            let spread = structure::Spread::of(ad);
            let pram_states = self
                .b_pram
                .is_some_and(|v| structure::moves_within(&v, &structure::PRAMLINTIDE));
            match (unaware, pram_states) {
                // (A pram-unaware model has no pramlintide step.)
                (true, _) => self.run(
                    np,
                    |xv| structure::unaware_paired(&spread, xv),
                    |v| structure::aware(a, v),
                    out,
                ),
                (false, true) => self.run(
                    np,
                    |xv| structure::aware_paired(&spread, xv),
                    |v| structure::pramlintide(a, v),
                    out,
                ),
                (false, false) => self.run(
                    np,
                    |xv| structure::aware_paired(&spread, xv),
                    |v| structure::aware(a, v),
                    out,
                ),
            }
        } else {
            let sparse = zero_skipping::SparseRows::of(ad);
            let sparse_i = zero_skipping::SparseRows::reaching(ad, b_ins);
            self.run(
                np,
                |xv| {
                    let x = sparse.mat_vec(&std::array::from_fn(|i| xv[i].lo()).into());
                    let v = sparse_i.mat_vec(&std::array::from_fn(|i| xv[i].hi()).into());
                    std::array::from_fn(|i| Lanes::new(x[i], v[i]))
                },
                |v| sparse.mat_vec(&(*v).into()).into(),
                out,
            )
        }
    }

    /// Into `free`, the free response's glucose at steps 1..=np; into `step_i` and `step_p`,
    /// each unit step's glucose summed from step 0 (index k + 1 after k steps). `ad` is the
    /// product with Ad of the free response and the insulin step side by side (lanes lo
    /// and hi of each state), `ad_p` that of the pramlintide step.
    /// Each state's update of the free response is that product's entry plus cd (plus the
    /// known input, plus the bolus at the first step), added in that order; the insulin
    /// step's lane adds zeros there, which change no nonzero value.
    #[inline(always)]
    pub(super) fn run(
        &self,
        np: usize,
        ad: impl Fn(&[Lanes; N]) -> [Lanes; N],
        ad_p: impl Fn(&[f64; N]) -> [f64; N],
        (free, step_i, step_p): (&mut Vec<f64>, &mut [f64], &mut [f64]),
    ) {
        let on_free =
            |v: &[f64; N]| -> [Lanes; N] { std::array::from_fn(|i| Lanes::new(v[i], 0.0)) };
        let (cd, known, bolus) = (
            on_free(&self.cd),
            self.known.as_ref().map(on_free),
            on_free(&self.bolus),
        );
        let c = Lanes::splat(self.c_row);
        let mut xv: [Lanes; N] = std::array::from_fn(|i| Lanes::new(self.x0[i], self.b_ins[i]));
        let mut vp = self.b_pram;
        // (Every entry is written below.)
        free.resize(np, 0.0);
        for (k, free_k) in free.iter_mut().enumerate() {
            step_i[k + 1] = step_i[k] + (xv[0] * c).hi();
            xv = ad(&xv);
            for (xi, c) in xv.iter_mut().zip(&cd) {
                *xi = *xi + *c;
            }
            // Adding a known input of zero would change no bit but a zero's sign.
            if let Some(known) = &known {
                for (xi, c) in xv.iter_mut().zip(known) {
                    *xi = *xi + *c;
                }
            }
            if k == 0 {
                for (xi, c) in xv.iter_mut().zip(&bolus) {
                    *xi = *xi + *c;
                }
            }
            *free_k = (xv[0] * c).lo();
            if let Some(v) = &mut vp {
                step_p[k + 1] = step_p[k] + v[0] * self.c_row;
                *v = ad_p(v);
            }
        }
    }
}

/// Into `column`, Gamma's column of a move held over periods start..end: the glucose at
/// step k (row k - 1) is `step[k - start] - step[k - min(k, end)]`, `step` being the unit
/// step response summed from step 0 (`step[0]` is 0), and 0 before the move starts.
pub(super) fn move_column(column: &mut [f64], step: &[f64], start: usize, end: usize) {
    let np = column.len();
    let start = start.min(np);
    column[..start].fill(0.0);
    let held = end.clamp(start, np);
    for (g, s) in column[start..held].iter_mut().zip(&step[1..]) {
        *g = s - step[0];
    }
    for ((g, s), before) in column[held..]
        .iter_mut()
        .zip(&step[held - start + 1..])
        .zip(&step[1..])
    {
        *g = s - before;
    }
}
