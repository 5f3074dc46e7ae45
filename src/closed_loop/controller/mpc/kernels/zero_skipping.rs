//! Products of the MPC's small matrices that leave out terms with an exact zero factor.
//!
//! The process model's matrices are mostly zeros (docs/performance.md, "The MPC step"): its
//! insulin, pramlintide and disturbance states feed glucose but nothing feeds them back, so
//! the discrete transition matrix is block triangular, a unit step of insulin moves 5 of the
//! 11 states, and the estimator's covariance lives on 4 to 6 of them. These products add the
//! same nonzero terms in the same order as nalgebra's dense product, which for each output
//! entry sums over the inner index ascending, starting from its first term. Leaving out a
//! term that is an exact zero leaves every sum bit for bit the same, except that a sum that
//! is itself zero may come out as +0 where the dense product gives -0 (a difference no
//! comparison, product or sum sees). The factors must be finite (0 x infinity is left out,
//! not NaN); the model's states and matrices always are.
//!
//! Matrices are nalgebra's, column-major: `a.as_slice()[k * N + i]` is a(i, k).

use super::structure::ORDER;
use crate::closed_loop::controller::mpc::model::N;
use nalgebra::{SMatrix, SVector};

/// y = a x, each y(i) the sum over k ascending of a(i, k) x(k), without the k where x(k)
/// is 0.
pub(crate) fn mat_vec(a: &SMatrix<f64, N, N>, x: &SVector<f64, N>) -> SVector<f64, N> {
    let a = a.as_slice();
    let mut y = [0.0; N];
    for (k, &xk) in x.iter().enumerate() {
        if xk == 0.0 {
            continue;
        }
        let column = &a[k * N..(k + 1) * N];
        for (yi, aik) in y.iter_mut().zip(column) {
            *yi += aik * xk;
        }
    }
    SVector::from(y)
}

/// A matrix's nonzero entries row by row (compressed sparse rows), for the many products of
/// one matrix with vectors: the MPC's prediction multiplies the discrete transition matrix,
/// about 44 of whose 121 entries are nonzero, by three vectors at each of 60 steps. (It does
/// so by the model's pattern, `structure/`, and by these rows only when Ad is off it; so
/// each row lists its entries in the pattern's order, `structure::ORDER`, not ascending.)
#[derive(Clone, Debug)]
pub(crate) struct SparseRows {
    values: [f64; N * N],
    columns: [u8; N * N],
    /// Row i's entries are `row_start[i]..row_start[i + 1]`.
    row_start: [u8; N + 1],
}

impl SparseRows {
    pub fn of(a: &SMatrix<f64, N, N>) -> Self {
        Self::on(a, [true; N])
    }

    /// `a`'s entries among the states that `a`'s powers times `x` can move: the nonzeros of
    /// x and every state reachable from them through a's nonzeros. For the vectors a^k x
    /// this gives the same bits as `of(a)`: every entry left out multiplies an exact zero.
    pub fn reaching(a: &SMatrix<f64, N, N>, x: &SVector<f64, N>) -> Self {
        // Each state enters the stack once, when first found moved: N places suffice, and
        // the step's hot path allocates nothing here.
        let mut moved = [false; N];
        let (mut stack, mut top) = ([0usize; N], 0);
        for k in (0..N).filter(|&k| x[k] != 0.0) {
            moved[k] = true;
            stack[top] = k;
            top += 1;
        }
        while top > 0 {
            top -= 1;
            let k = stack[top];
            for i in 0..N {
                if !moved[i] && a[(i, k)] != 0.0 {
                    moved[i] = true;
                    stack[top] = i;
                    top += 1;
                }
            }
        }
        Self::on(a, moved)
    }

    /// `a`'s nonzero entries with both row and column among `states`.
    fn on(a: &SMatrix<f64, N, N>, states: [bool; N]) -> Self {
        let mut m = SparseRows {
            values: [0.0; N * N],
            columns: [0; N * N],
            row_start: [0; N + 1],
        };
        let mut n = 0;
        for i in 0..N {
            for k in ORDER {
                if states[i] && states[k] && a[(i, k)] != 0.0 {
                    m.values[n] = a[(i, k)];
                    m.columns[n] = k as u8;
                    n += 1;
                }
            }
            m.row_start[i + 1] = n as u8;
        }
        m
    }

    /// y = a x, each y(i) the sum over the nonzero a(i, k), k in `structure::ORDER`.
    #[inline]
    pub fn mat_vec(&self, x: &SVector<f64, N>) -> SVector<f64, N> {
        // The columns are below N, so a 16-wide copy of x indexed by `k & 15` reads the
        // same entries without a bounds check on every term.
        let mut xs = [0.0; 16];
        xs[..N].copy_from_slice(x.as_slice());
        let mut y = [0.0; N];
        for (i, yi) in y.iter_mut().enumerate() {
            let row = self.row_start[i] as usize..self.row_start[i + 1] as usize;
            let mut sum = -0.0;
            for (v, &k) in self.values[row.clone()].iter().zip(&self.columns[row]) {
                sum += v * xs[usize::from(k) & 15];
            }
            *yi = sum;
        }
        SVector::from(y)
    }
}

/// c = a b, column j of c being `mat_vec(a, b's column j)`.
pub(crate) fn mat_mat(a: &SMatrix<f64, N, N>, b: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
    let (a, b) = (a.as_slice(), b.as_slice());
    let mut c = [0.0; N * N];
    for j in 0..N {
        let out = &mut c[j * N..(j + 1) * N];
        for k in 0..N {
            let bkj = b[j * N + k];
            if bkj == 0.0 {
                continue;
            }
            for (ci, aik) in out.iter_mut().zip(&a[k * N..(k + 1) * N]) {
                *ci += aik * bkj;
            }
        }
    }
    SMatrix::from_column_slice(&c)
}

/// c = a b', as nalgebra's `a * b.transpose()` (b' formed, then the product).
pub(crate) fn mat_mat_transposed(
    a: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, N>,
) -> SMatrix<f64, N, N> {
    mat_mat(a, &b.transpose())
}

#[cfg(test)]
mod tests {
    use super::super::structure::tests::in_order;
    use super::*;
    use crate::rng::Rng;

    /// A random matrix with about half its entries exactly zero, some of them -0.
    fn sparse_random(rng: &mut Rng) -> SMatrix<f64, N, N> {
        SMatrix::from_fn(|_, _| match rng.uniform() {
            u if u < 0.4 => 0.0,
            u if u < 0.5 => -0.0,
            _ => rng.normal() * 10f64.powf(4.0 * rng.uniform() - 2.0),
        })
    }

    /// Equal bit for bit, or both zero (of either sign).
    fn same(p: f64, q: f64) -> bool {
        p.to_bits() == q.to_bits() || (p == 0.0 && q == 0.0)
    }

    #[test]
    fn products_equal_nalgebras_bit_for_bit() {
        let mut rng = Rng::from_seed(11);
        let mut compared = 0;
        for _ in 0..200 {
            let (a, b) = (sparse_random(&mut rng), sparse_random(&mut rng));
            let x = b.column(3).into_owned();
            let (dense_c, fast_c) = (a * b, mat_mat(&a, &b));
            let (dense_t, fast_t) = (a * b.transpose(), mat_mat_transposed(&a, &b));
            let (dense_y, fast_y) = (a * x, mat_vec(&a, &x));
            // The sparse rows sum in the prediction's order, as its kernels do.
            let ordered_y = in_order(&a, &x.into());
            let sparse_y = SparseRows::of(&a).mat_vec(&x);
            // a^3 x through the reachable states alone, against products over every state.
            let reach = SparseRows::reaching(&a, &x);
            let (mut dense_p, mut reach_p) = (x, x);
            for _ in 0..3 {
                dense_p = in_order(&a, &dense_p.into()).into();
                reach_p = reach.mat_vec(&reach_p);
            }
            for i in 0..N {
                assert!(same(dense_p[i], reach_p[i]), "a^3 x {i}");
                assert!(same(dense_y[i], fast_y[i]), "y {i}");
                assert!(same(ordered_y[i], sparse_y[i]), "sparse y {i}");
                for j in 0..N {
                    assert!(same(dense_c[(i, j)], fast_c[(i, j)]), "ab {i},{j}");
                    assert!(same(dense_t[(i, j)], fast_t[(i, j)]), "ab' {i},{j}");
                    compared += usize::from(dense_c[(i, j)] != 0.0);
                }
            }
        }
        // The comparison is not vacuous: most entries of the products are nonzero sums.
        assert!(compared > 200 * N * N / 2, "{compared}");
    }

    /// On the model's own transition matrix (pram-aware, after a meal with pramlintide on
    /// board), 60 steps of an insulin unit step through the reachable states alone equal
    /// products over every state bit for bit, and they are fewer than all the states.
    #[test]
    fn the_insulin_step_response_needs_only_the_states_insulin_reaches() {
        use crate::closed_loop::controller::mpc::linearize::{
            Linearization, continuous, discretize,
        };
        use crate::closed_loop::controller::mpc::model::{ProcessModel, ix, u_per_h_to_model};
        let m = ProcessModel::new(75.0, 1.1, true, 10000.0);
        let mut x = m.steady_state(180.0, u_per_h_to_model(1.1, 75.0));
        x[ix::M1] = 40.0;
        x[ix::M2] = 20.0;
        x[ix::QP2] = 3e3;
        x[ix::QP3] = 1e4;
        let (a, c) = continuous(&m, &x, Linearization::Foh);
        let d = discretize(&m, &a, &c, 5.0);
        let b = d.bd.column(0).into_owned();
        let reach = SparseRows::reaching(&d.ad, &b);
        assert_eq!(
            reach.row_start[N], 16,
            "the insulin chain and the glucose pair"
        );
        let (mut dense, mut fast) = (b, b);
        for _ in 0..60 {
            dense = in_order(&d.ad, &dense.into()).into();
            fast = reach.mat_vec(&fast);
            for i in 0..N {
                assert!(same(dense[i], fast[i]), "state {i}");
            }
        }
        assert!(dense[ix::Q1] != 0.0);
    }

    #[test]
    fn a_different_order_would_be_caught() {
        // Summing the same terms in another order changes the last bit here, so the test
        // above would see a product that reordered its sums.
        let a = SMatrix::<f64, N, N>::from_fn(|i, k| {
            if i == 0 {
                [1e16, 1.0, -1e16][k % 3]
            } else {
                0.0
            }
        });
        let x = SVector::<f64, N>::from_fn(|k, _| if k < 3 { 1.0 } else { 0.0 });
        let reordered = (a[(0, 0)] + a[(0, 2)]) + a[(0, 1)];
        assert_eq!(mat_vec(&a, &x)[0], (a * x)[0]);
        assert_ne!(mat_vec(&a, &x)[0], reordered);
    }
}
