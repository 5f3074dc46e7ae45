//! The condensed QP's tracking part, H = 2 Gamma'Gamma and g = 2 Gamma'(free - r), summed
//! in nalgebra's order so that every bit equals the dense products' (zero_skipping.rs), five
//! decisions at a time.

use super::kernels::lanes::Lanes;
use nalgebra::{DMatrix, DVector};

/// The condensed QP's tracking part from Gamma (column-major, one column per decision) and
/// the free response's error from the reference: H = 2 Gamma'Gamma and g = 2 Gamma'(free -
/// r), each entry a sum over the horizon in order, as nalgebra's dense products form it, so
/// with the same bits (zero_skipping.rs); H's lower triangle is its upper one, the products
/// being the same numbers. H is column-major.
pub(super) fn condense(
    gamma: &[f64],
    free: &[f64],
    r: &[f64],
    pairs: &mut Vec<(usize, usize)>,
    err: &mut Vec<f64>,
    h: &mut DMatrix<f64>,
    g: &mut DVector<f64>,
) {
    let np = free.len();
    let nv = gamma.len() / np;
    err.clear();
    err.extend(free.iter().zip(r).map(|(f, r)| f - r));
    let err = &err[..];
    // Column j of Gamma, or the error for j = nv.
    let column = |j: usize| {
        if j == nv {
            err
        } else {
            &gamma[j * np..(j + 1) * np]
        }
    };
    // Every entry of both is written below; they are the last step's when of its size.
    if h.shape() != (nv, nv) {
        *h = DMatrix::zeros(nv, nv);
    }
    if g.len() != nv {
        *g = DVector::zeros(nv);
    }
    // The sum for (i, j): H's (i, j), or g's i for j = nv.
    let mut put = |v: f64, (i, j): (usize, usize)| {
        if j == nv {
            g[i] = v * 2.0;
        } else {
            h[(i, j)] = v * 2.0;
            h[(j, i)] = v * 2.0;
        }
    };
    if nv == 5 {
        // The usual case (one channel, five moves): all 20 sums in two passes of ten over
        // the columns.
        let values = sums_of_five(std::array::from_fn(column));
        values
            .iter()
            .zip(FIVE_PAIRS)
            .for_each(|(&v, ij)| put(v, ij));
        return;
    }
    // Every sum H and g need, as (i, j), in the same order as `FIVE_PAIRS`: a list that
    // depends on nv alone (its length nv (nv + 3) / 2 tells nv), kept from the last step.
    if pairs.len() != nv * (nv + 3) / 2 {
        pairs.clear();
        for i in 0..nv {
            pairs.extend((i..=nv).map(|j| (i, j)));
        }
    }
    for group in pairs.chunks(4) {
        // A short last group repeats its first sum.
        let pick = |c: usize| group[c.min(group.len() - 1) * usize::from(c < group.len())];
        let values = dots4(
            std::array::from_fn(|c| column(pick(c).0)),
            std::array::from_fn(|c| column(pick(c).1)),
        );
        values.iter().zip(group).for_each(|(&v, &ij)| put(v, ij));
    }
}

/// The 20 sums H and g need for five decisions, as (i, j) pairs of columns: (0, 0), (0, 1),
/// ..., (0, 5), (1, 1), ..., (4, 5), column 5 being the error.
const FIVE_PAIRS: [(usize, usize); 20] = {
    let mut pairs = [(0, 0); 20];
    let (mut i, mut n) = (0, 0);
    while i < 5 {
        let mut j = i;
        while j <= 5 {
            pairs[n] = (i, j);
            n += 1;
            j += 1;
        }
        i += 1;
    }
    pairs
};

/// The sums of `FIVE_PAIRS`, in that order, each summed from its first term in order, as
/// `dots4` sums them, two to an instruction ([`Lanes`]): per period, column i's entry
/// (spread over both lanes) times the pairs of columns (0, 1), (2, 3) and (4, 5) that hold
/// its sums, 11 products for the 20 sums (two lanes, of (1, 0) and (3, 2), are not used).
fn sums_of_five(columns: [&[f64]; 6]) -> [f64; 20] {
    let n = columns[0].len();
    let [c0, c1, c2, c3, c4, c5] = columns;
    let (c1, c2, c3, c4, c5) = (&c1[..n], &c2[..n], &c3[..n], &c4[..n], &c5[..n]);
    // a_ij: the sums of column i with columns j and j + 1. (Named, not in an array, so
    // that they stay in registers.)
    let z = Lanes::splat(0.0);
    let (mut a00, mut a02, mut a04, mut a10, mut a12, mut a14) = (z, z, z, z, z, z);
    let (mut a22, mut a24, mut a32, mut a34, mut a44) = (z, z, z, z, z);
    for k in 0..n {
        let (p0, p2, p4) = (
            Lanes::new(c0[k], c1[k]),
            Lanes::new(c2[k], c3[k]),
            Lanes::new(c4[k], c5[k]),
        );
        let [e0, e1, e2, e3, e4] = [c0[k], c1[k], c2[k], c3[k], c4[k]].map(Lanes::splat);
        a00 = a00 + e0 * p0;
        a02 = a02 + e0 * p2;
        a04 = a04 + e0 * p4;
        a10 = a10 + e1 * p0;
        a12 = a12 + e1 * p2;
        a14 = a14 + e1 * p4;
        a22 = a22 + e2 * p2;
        a24 = a24 + e2 * p4;
        a32 = a32 + e3 * p2;
        a34 = a34 + e3 * p4;
        a44 = a44 + e4 * p4;
    }
    [
        a00.lo(),
        a00.hi(),
        a02.lo(),
        a02.hi(),
        a04.lo(),
        a04.hi(),
        a10.hi(),
        a12.lo(),
        a12.hi(),
        a14.lo(),
        a14.hi(),
        a22.lo(),
        a22.hi(),
        a24.lo(),
        a24.hi(),
        a32.hi(),
        a34.lo(),
        a34.hi(),
        a44.lo(),
        a44.hi(),
    ]
}

/// Four dot products side by side, each summed from its first term in order (so none waits
/// on another).
fn dots4(xs: [&[f64]; 4], ys: [&[f64]; 4]) -> [f64; 4] {
    let n = xs[0].len();
    assert!(xs.iter().chain(&ys).all(|v| v.len() == n));
    let mut acc = [0.0; 4];
    for k in 0..n {
        for c in 0..4 {
            acc[c] += xs[c][k] * ys[c][k];
        }
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The five-decision sums against four at a time, bit for bit, on columns whose
    /// entries span twelve decades (so that another order of any sum would show).
    #[test]
    fn the_five_decision_sums_equal_four_at_a_time() {
        let mut rng = crate::rng::Rng::from_seed(5);
        for _ in 0..100 {
            let cols: Vec<Vec<f64>> = (0..6)
                .map(|_| {
                    (0..60)
                        .map(|_| rng.normal() * 10f64.powf(12.0 * rng.uniform() - 6.0))
                        .collect()
                })
                .collect();
            let all = sums_of_five(std::array::from_fn(|c| &cols[c][..]));
            let mut n = 0;
            for i in 0..5 {
                for j in i..=5 {
                    assert_eq!(FIVE_PAIRS[n], (i, j));
                    let four = dots4([&cols[i][..]; 4], [&cols[j][..]; 4]);
                    assert_eq!(all[n].to_bits(), four[0].to_bits(), "({i}, {j})");
                    n += 1;
                }
            }
            assert_eq!(n, 20);
        }
    }
}
