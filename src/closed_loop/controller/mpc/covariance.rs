//! The estimator's covariance products on the six states it can live on, with the bits of
//! the full 11 x 11 products (docs/performance.md, "The MPC step").
//!
//! Process noise enters Q1, Q2, X and D, and a detected meal's size enters M1
//! (estimator.rs). Through the model's couplings these reach only M2 besides (the gut's
//! second compartment), so the covariance is nonzero on [`STATES`] alone, a 6 x 6 block of
//! the 11 x 11 matrix, as long as the transition matrix takes no state of the block to a
//! state outside it ([`keeps_the_block`], checked at every step). The insulin and
//! pramlintide chains feed the block but nothing in it feeds them, and their states follow
//! the known doses exactly.
//!
//! Each entry of a product here is summed over the block's states in ascending order, the
//! order of the full product (`zero_skipping.rs`), whose other terms all multiply an exact
//! zero of the covariance: every nonzero sum has the same bits, and a zero at most another
//! sign. The estimator's tests compare both ways bit for bit.

use super::model::{N, ix};
use nalgebra::{SMatrix, SVector};

/// The states the covariance can be nonzero on, ascending.
pub(crate) const STATES: [usize; M] = [ix::Q1, ix::Q2, ix::X, ix::M1, ix::M2, ix::D];
const M: usize = 6;

type Block = [[f64; M]; M];

/// Is state `i` one of the block's?
fn inside(i: usize) -> bool {
    STATES.contains(&i)
}

/// Does `ad` take no state of the block to one outside it (so a covariance on the block
/// stays there)?
pub(crate) fn keeps_the_block(ad: &SMatrix<f64, N, N>) -> bool {
    (0..N)
        .filter(|&i| !inside(i))
        .all(|i| STATES.iter().all(|&k| ad[(i, k)] == 0.0))
}

/// Is `p` zero outside the block?
pub(crate) fn on_the_block(p: &SMatrix<f64, N, N>) -> bool {
    (0..N).all(|i| (0..N).all(|j| (inside(i) && inside(j)) || p[(i, j)] == 0.0))
}

/// The block of `a`.
fn block(a: &SMatrix<f64, N, N>) -> Block {
    std::array::from_fn(|r| std::array::from_fn(|q| a[(STATES[r], STATES[q])]))
}

/// c = a b, each c(r, q) summed over the block's states ascending, leaving out the terms
/// whose a(r, k) is an exact zero (about half of them in a transition matrix's block, five
/// of six in I - k h'): the same bits (module documentation).
#[inline(always)]
fn mul(a: &Block, b: &Block) -> Block {
    let mut c = [[0.0; M]; M];
    for (cr, ar) in c.iter_mut().zip(a) {
        for (ark, bk) in ar.iter().zip(b) {
            if *ark == 0.0 {
                continue;
            }
            for (c, bkq) in cr.iter_mut().zip(bk) {
                *c += ark * bkq;
            }
        }
    }
    c
}

/// c = a b', each c(r, q) summed over the block's states ascending.
#[inline(always)]
fn mul_transposed(a: &Block, b: &Block) -> Block {
    std::array::from_fn(|r| {
        std::array::from_fn(|q| {
            let mut sum = 0.0;
            for (ark, bqk) in a[r].iter().zip(&b[q]) {
                sum += ark * bqk;
            }
            sum
        })
    })
}

/// Writes the block back into `p` (whose entries outside it are zero and stay so).
fn store(p: &mut SMatrix<f64, N, N>, c: &Block) {
    for (r, &i) in STATES.iter().enumerate() {
        for (q, &j) in STATES.iter().enumerate() {
            p[(i, j)] = c[r][q];
        }
    }
}

/// p = ad p ad' + q, with p and q on the block and `keeps_the_block(ad)`.
pub(crate) fn propagate(
    p: &mut SMatrix<f64, N, N>,
    ad: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) {
    let a = block(ad);
    let mut c = mul_transposed(&mul(&a, &block(p)), &a);
    for (cr, &i) in c.iter_mut().zip(&STATES) {
        for (c, &j) in cr.iter_mut().zip(&STATES) {
            *c += q[(i, j)];
        }
    }
    store(p, &c);
}

/// The Joseph-form update p = (I - k h') p (I - k h')' + k k' r for a reading of Q1 alone
/// (h = `h_q1` at Q1, zero elsewhere), with p, and so k, on the block.
pub(crate) fn correct(p: &mut SMatrix<f64, N, N>, k: &SVector<f64, N>, h_q1: f64, r: f64) {
    // I - k h': its column Q1 (the block's first) is 1 - k h at Q1 and -k h below; the other
    // columns are the identity's less k times an exact zero, as the full matrix forms them.
    let ikh: Block = std::array::from_fn(|row| {
        std::array::from_fn(|col| {
            let h = if STATES[col] == ix::Q1 { h_q1 } else { 0.0 };
            f64::from(u8::from(row == col)) - k[STATES[row]] * h
        })
    });
    let mut c = mul_transposed(&mul(&ikh, &block(p)), &ikh);
    for (cr, &i) in c.iter_mut().zip(&STATES) {
        for (c, &j) in cr.iter_mut().zip(&STATES) {
            *c += k[i] * k[j] * r;
        }
    }
    store(p, &c);
}
