//! The QP's small symmetric positive definite solves (box_qp.rs) without allocating: a
//! Cholesky factorisation A = L L' and the two triangular solves, with the operations, and
//! so the rounding, of nalgebra's `Cholesky::new` and `solve` on a dynamic matrix, which
//! the QP used before (docs/performance.md, "The MPC step"). A test compares both bit for
//! bit on random systems of every size the MPC forms and beyond.
//!
//! The order being kept, per column j of the factor: subtract L(j, k) times column k for
//! k = 0..j, each an update `x = (-L(j, k)) * y + x` down the column; take the square root
//! of the diagonal (refusing a zero, a negative or a NaN); divide the column below it by
//! that root. Forward solve: `b(i) /= L(i, i)`, then `b(r) = (-b(i)) * L(r, i) + b(r)`
//! below. Backward solve, i descending: `b(i) = (b(i) - dot) / L(i, i)`, the dot over the
//! rows below i summed as nalgebra sums a dynamic-length dot (eight partial sums over each
//! run of eight terms, combined in pairs, then the rest in order).

/// Solves a x = b in place (`b` becomes x) for the m x m column-major `a` (only its lower
/// triangle is read; it is overwritten by L). `None` if a is not positive definite.
pub(crate) fn solve(a: &mut [f64], m: usize, b: &mut [f64]) -> Option<()> {
    assert!(a.len() == m * m && b.len() == m);
    for j in 0..m {
        for k in 0..j {
            let factor = -a[k * m + j];
            let (left, right) = a.split_at_mut(j * m);
            let col_k = &left[k * m + j..k * m + m];
            for (x, y) in right[j..m].iter_mut().zip(col_k) {
                *x += factor * y;
            }
        }
        let diag = a[j * m + j];
        if diag.is_nan() || diag <= 0.0 {
            return None;
        }
        let denom = diag.sqrt();
        a[j * m + j] = denom;
        for x in &mut a[j * m + j + 1..j * m + m] {
            *x /= denom;
        }
    }
    for i in 0..m {
        let coeff = b[i] / a[i * m + i];
        b[i] = coeff;
        let (_, below) = b.split_at_mut(i + 1);
        for (x, l) in below.iter_mut().zip(&a[i * m + i + 1..i * m + m]) {
            *x += -coeff * l;
        }
    }
    for i in (0..m).rev() {
        let dot = dot(&a[i * m + i + 1..i * m + m], &b[i + 1..]);
        b[i] = (b[i] - dot) / a[i * m + i];
    }
    Some(())
}

/// x . y summed as nalgebra sums a dynamic-length dot product.
fn dot(x: &[f64], y: &[f64]) -> f64 {
    let mut res = 0.0;
    let mut i = 0;
    let mut acc = [0.0; 8];
    while x.len() - i >= 8 {
        for (c, a) in acc.iter_mut().enumerate() {
            *a += x[i + c] * y[i + c];
        }
        i += 8;
    }
    res += acc[0] + acc[4];
    res += acc[1] + acc[5];
    res += acc[2] + acc[6];
    res += acc[3] + acc[7];
    for k in i..x.len() {
        res += x[k] * y[k];
    }
    res
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use nalgebra::{DMatrix, DVector};

    /// Against nalgebra's factorisation and solve, bit for bit, on random positive definite
    /// systems of 1 to 20 unknowns (from 8 below the diagonal the backward dot takes its
    /// eight partial sums) whose entries span several decades; and a matrix that is not
    /// positive definite is refused by both.
    #[test]
    fn solves_with_nalgebras_bits() {
        let mut rng = Rng::from_seed(21);
        let mut compared = 0;
        for m in 1..=20 {
            for _ in 0..50 {
                let r = DMatrix::from_fn(m, m, |_, _| {
                    rng.normal() * 10f64.powf(3.0 * rng.uniform() - 1.5)
                });
                let a = &r * r.transpose() + DMatrix::identity(m, m) * 1e-3;
                let b = DVector::from_fn(m, |_, _| rng.normal() * 100.0);
                let want = a.clone().cholesky().expect("positive definite").solve(&b);
                let (mut mine, mut x) = (a.as_slice().to_vec(), b.as_slice().to_vec());
                solve(&mut mine, m, &mut x).expect("positive definite");
                for i in 0..m {
                    assert_eq!(want[i].to_bits(), x[i].to_bits(), "m {m}, x {i}");
                    compared += 1;
                }
            }
        }
        assert_eq!(compared, 50 * 210);
        let not = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(not.clone().cholesky().is_none());
        assert!(solve(&mut not.as_slice().to_vec(), 2, &mut [1.0, 1.0]).is_none());
        assert!(solve(&mut [f64::NAN], 1, &mut [1.0]).is_none());
    }
}
