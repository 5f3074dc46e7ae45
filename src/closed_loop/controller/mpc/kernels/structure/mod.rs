//! The process model's sparsity, written out: products of the discrete transition matrix
//! with a vector as straight-line code over the entries the model's equations can make
//! nonzero, for the prediction's 60 steps (docs/performance.md, "The MPC step").
//!
//! From the equations (model.rs), Ad = exp(A Ts) can be nonzero only where a state is
//! reachable through A's couplings: glucose (Q1, Q2) from every state, the insulin chain
//! (xI -> I -> X) and the pramlintide chain (QP1 -> QP2 -> QP3) each from its own upstream
//! states, the gut (M1, M2) from itself and the pramlintide that slows it, D from itself. A
//! pram-unaware model leaves the pramlintide states out of the discretisation, so its Ad
//! has the identity there and no pramlintide couplings.
//!
//! Each kernel sums row i over its listed columns in the prediction's order, [`ORDER`]:
//! every other state's term first, glucose's two last, so that each step's glucose waits on
//! the step before's only through two additions (not eight to eleven, as in nalgebra's
//! ascending order; this rounds differently from it, within issue 21's allowance:
//! docs/performance.md, "Rounding allowed to change"). A listed entry that happens to be 0
//! adds a zero, which changes no nonzero sum. The kernels apply only when Ad has no nonzero
//! outside the list ([`fits`]); the caller falls back to the general sparse product
//! otherwise (`zero_skipping::SparseRows`, which sums in the same order), so the shortcut
//! can never change a result.
//!
//! The prediction runs the free response and the insulin unit step side by side, as the
//! two lanes of one instruction ([`Lanes`], the `_paired` kernels, on Ad's entries spread
//! over both lanes once per step: [`Spread`]). The step's lane sums over the free
//! response's columns; the terms that adds are exact zeros there (insulin moves only
//! glucose and the insulin chain), so its values are those of a kernel of its own.
//!
//! The same pattern serves the discretisation (`linearize.rs`): it is closed under products
//! (a state reachable from one reachable from j is reachable from j), so every matrix that
//! the Taylor series and the squarings form from A Ts lies on it, and [`products`] multiplies
//! two such matrices over only the terms the pattern allows, in the same ascending order.
//!
//! States are numbered as in `model::ix`: Q1 0, Q2 1, xI 2, I 3, X 4, M1 5, M2 6, QP1-QP3
//! 7-9, D 10. Matrices are nalgebra's, column-major: a(i, k) is `a[k * N + i]`; the
//! discretisation's are row-major arrays, `a[i][k]`.

use super::lanes::Lanes;
use crate::closed_loop::controller::mpc::model::N;
use nalgebra::SMatrix;

/// The order in which the prediction sums the terms of each row of Ad x: the states
/// upstream of glucose, then Q1 and Q2 (`model::ix`).
pub(crate) const ORDER: [usize; N] = [2, 3, 4, 5, 6, 7, 8, 9, 10, 0, 1];

/// Defines a kernel `y = a x` over the listed entries (row: columns in [`ORDER`], each sum
/// from -0.0, which adds nothing) and the mask of those entries, from one list, so the two
/// cannot disagree.
macro_rules! kernel {
    ($(#[$doc:meta])* $name:ident, $mask:ident: $([$i:expr; $($k:expr),+]),+ $(,)?) => {
        $(#[$doc])*
        #[inline(always)]
        pub fn $name(a: &[f64; N * N], x: &[f64; N]) -> [f64; N] {
            let mut y = [0.0; N];
            $(
                y[$i] = {
                    let mut sum = -0.0;
                    $( sum += a[$k * N + $i] * x[$k]; )+
                    sum
                };
            )+
            y
        }

        mask! {
            /// The entries the kernel of the same name reads.
            $mask: $([$i; $($k),+]),+
        }
    };
}

/// Defines the mask of the listed entries.
macro_rules! mask {
    ($(#[$doc:meta])* $mask:ident: $([$i:expr; $($k:expr),+]),+ $(,)?) => {
        $(#[$doc])*
        pub const $mask: [[bool; N]; N] = {
            let mut m = [[false; N]; N];
            $( $( m[$i][$k] = true; )+ )+
            m
        };
    };
}

/// The rows of Ad x on the pram-aware pattern, handed to a kernel's macro after its head.
macro_rules! aware_rows {
    ($then:ident! { $($head:tt)* }) => {
        $then! {
            $($head)*
            [0; 2, 3, 4, 5, 6, 7, 8, 9, 10, 0, 1],
            [1; 2, 3, 4, 5, 6, 7, 8, 9, 10, 0, 1],
            [2; 2],
            [3; 2, 3],
            [4; 2, 3, 4],
            [5; 5, 7, 8, 9],
            [6; 5, 6, 7, 8, 9],
            [7; 7],
            [8; 7, 8],
            [9; 7, 8, 9],
            [10; 10],
        }
    };
}

/// The rows of Ad x on the pram-unaware pattern that other rows read: all but the
/// pramlintide states' identity rows.
macro_rules! unaware_rows {
    ($then:ident! { $($head:tt)* }) => {
        $then! {
            $($head)*
            [0; 2, 3, 4, 5, 6, 10, 0, 1],
            [1; 2, 3, 4, 5, 6, 10, 0, 1],
            [2; 2],
            [3; 2, 3],
            [4; 2, 3, 4],
            [5; 5],
            [6; 5, 6],
            [10; 10],
        }
    };
}

aware_rows!(kernel! {
    /// Ad x for a pram-aware model: 44 entries.
    aware, AWARE:
});

unaware_rows!(mask! {
    /// The entries of Ad a pram-unaware model can make nonzero: 29 (the pramlintide states'
    /// identity included), read by [`unaware_paired`] but for that identity.
    UNAWARE:
    [7; 7],
    [8; 8],
    [9; 9],
});

kernel! {
    /// Ad x for an x that moves only glucose, the gut and the pramlintide chain (a
    /// pramlintide unit step): 29 entries. It equals `aware` on such an x ([`moves_within`]),
    /// as no other state is reachable from those.
    pramlintide, PRAMLINTIDE:
    [0; 5, 6, 7, 8, 9, 0, 1],
    [1; 5, 6, 7, 8, 9, 0, 1],
    [5; 5, 7, 8, 9],
    [6; 5, 6, 7, 8, 9],
    [7; 7],
    [8; 7, 8],
    [9; 7, 8, 9],
}

/// Defines a kernel of the prediction's two lanes, the free response and the insulin step
/// side by side ([`Lanes`]): each lane's y = a x over the listed rows, each row summed over
/// its listed columns in [`ORDER`] from -0.0, with `a`'s entries spread over both lanes
/// ([`Spread`]). A row left out is left 0.
macro_rules! paired {
    ($(#[$doc:meta])* $name:ident: $([$i:expr; $($k:expr),+]),+ $(,)?) => {
        $(#[$doc])*
        #[inline(always)]
        pub fn $name(a: &Spread, x: &[Lanes; N]) -> [Lanes; N] {
            let a = &a.0;
            let mut y = [Lanes::splat(0.0); N];
            $(
                y[$i] = {
                    let mut sum = Lanes::splat(-0.0);
                    $( sum = sum + a[$k * N + $i] * x[$k]; )+
                    sum
                };
            )+
            y
        }
    };
}

aware_rows!(paired! {
    /// [`aware`] on both lanes.
    aware_paired:
});

unaware_rows!(paired! {
    /// Ad x for a pram-unaware model on both lanes ([`UNAWARE`]), but for the pramlintide
    /// states' identity rows: no other row reads those states, so the prediction's glucose
    /// does not depend on them.
    unaware_paired:
});

/// Defines `c = a b` for M x M row-major matrices on a pattern, from the list of each
/// entry's terms (`[i, j; k...]`, k ascending): every listed entry of c the sum of its
/// terms in that order (from -0.0, which adds nothing to any sum). The entries off the list
/// are left as they are: the caller's buffers hold zeros there (the discretisation's
/// matrices all lie on the pattern), so no product clears or copies a whole matrix.
///
/// Two adjacent entries of a row, `[i, j, j + 1; k...]`, are summed side by side ([`Lanes`]):
/// a(i, k) in both lanes times b(k, j) and b(k, j + 1), over the union of the two entries'
/// terms, ascending. A term one entry does not list multiplies an exact zero of b (off the
/// pattern), which changes no nonzero sum (zero_skipping.rs).
macro_rules! product {
    ($(#[$doc:meta])* $name:ident, $m:literal:
     $([$i:literal, $j:literal $(, $j1:literal)?; $($k:literal),+]),+ $(,)?) => {
        $(#[$doc])*
        #[inline(always)]
        pub fn $name(a: &[[f64; $m]; $m], b: &[[f64; $m]; $m], c: &mut [[f64; $m]; $m]) {
            $( product!(@entry a, b, c, $i, $j $(, $j1)?; $($k),+); )+
        }
    };
    (@entry $a:ident, $b:ident, $c:ident, $i:literal, $j:literal; $($k:literal),+) => {
        $c[$i][$j] = -0.0 $( + $a[$i][$k] * $b[$k][$j] )+
    };
    (@entry $a:ident, $b:ident, $c:ident, $i:literal, $j:literal, $j1:literal; $($k:literal),+) => {{
        use $crate::closed_loop::controller::mpc::kernels::lanes::Lanes;
        let mut sum = Lanes::splat(-0.0);
        $( sum = sum + Lanes::splat($a[$i][$k]) * Lanes::new($b[$k][$j], $b[$k][$j1]); )+
        [$c[$i][$j], $c[$i][$j1]] = [sum.lo(), sum.hi()];
    }};
}

pub mod products;

/// The pram-unaware discretisation's states (linearize.rs): the model without pramlintide.
pub(crate) const UNAWARE_STATES: [usize; 8] = {
    use crate::closed_loop::controller::mpc::model::ix;
    [ix::Q1, ix::Q2, ix::XI, ix::I, ix::X, ix::M1, ix::M2, ix::D]
};

/// The pram-unaware pattern on `UNAWARE_STATES`, as the discretisation's products use it.
pub(crate) const UNAWARE_COMPACT: [[bool; 8]; 8] = {
    let mut m = [[false; 8]; 8];
    let mut r = 0;
    while r < 8 {
        let mut q = 0;
        while q < 8 {
            m[r][q] = UNAWARE[UNAWARE_STATES[r]][UNAWARE_STATES[q]];
            q += 1;
        }
        r += 1;
    }
    m
};

/// Is `x` zero on every state whose row the kernel of `mask` leaves out? Then the kernel
/// equals the full product on x and on every Ad^k x (the rows it writes are closed under
/// Ad's couplings): the check that lets the pramlintide step use `pramlintide`.
#[inline(always)]
pub(crate) fn moves_within(x: &[f64; N], mask: &[[bool; N]; N]) -> bool {
    (0..N).all(|i| mask[i].contains(&true) || x[i] == 0.0)
}

/// Is every nonzero entry of `a` among the mask's? `off` is the mask as [`off_bits`] writes
/// it: every entry is tested, by integer operations without a branch, cheaper on 121
/// entries than stopping at the first misfit.
#[inline(always)]
pub(crate) fn fits(a: &SMatrix<f64, N, N>, off: &[u64; N * N]) -> bool {
    let bits = a
        .as_slice()
        .iter()
        .zip(off)
        .fold(0, |acc, (v, m)| acc | (v.to_bits() & m));
    bits == 0
}

/// A mask as `fits` applies it, in nalgebra's column-major order: for an entry off the mask
/// every bit but the sign (so that ±0 passes, as `v == 0.0` does, and anything else,
/// NaN included, does not), for one on it none.
pub(crate) const fn off_bits(mask: &[[bool; N]; N]) -> [u64; N * N] {
    let mut off = [0; N * N];
    let mut k = 0;
    while k < N {
        let mut i = 0;
        while i < N {
            if !mask[i][k] {
                off[k * N + i] = !(1 << 63);
            }
            i += 1;
        }
        k += 1;
    }
    off
}

/// [`UNAWARE`] and [`AWARE`] as `fits` applies them.
pub(crate) const UNAWARE_OFF: [u64; N * N] = off_bits(&UNAWARE);
pub(crate) const AWARE_OFF: [u64; N * N] = off_bits(&AWARE);

/// A matrix's entries as the paired kernels read them, each in both lanes, in nalgebra's
/// order: spread once per step, read at each of the prediction's steps.
pub(crate) struct Spread([Lanes; N * N]);

impl Spread {
    pub fn of(a: &SMatrix<f64, N, N>) -> Self {
        Spread(std::array::from_fn(|k| Lanes::splat(a.as_slice()[k])))
    }
}

/// `a`'s entries as the kernels read them.
pub fn entries(a: &SMatrix<f64, N, N>) -> &[f64; N * N] {
    a.as_slice().try_into().expect("an N x N matrix")
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::rng::Rng;
    use nalgebra::SVector;

    /// A random matrix on the mask, with some entries on it exactly zero, its values over
    /// 12 decades so that a sum in another order would round differently.
    fn on_mask(rng: &mut Rng, mask: &[[bool; N]; N]) -> SMatrix<f64, N, N> {
        SMatrix::from_fn(|i, k| {
            if !mask[i][k] || rng.uniform() < 0.1 {
                0.0
            } else {
                rng.normal() * 10f64.powf(12.0 * rng.uniform() - 6.0)
            }
        })
    }

    fn same(p: f64, q: f64) -> bool {
        p.to_bits() == q.to_bits() || (p == 0.0 && q == 0.0)
    }

    /// a x with every row summed over all columns in [`ORDER`]: the kernels' oracle.
    pub(in super::super) fn in_order(a: &SMatrix<f64, N, N>, x: &[f64; N]) -> [f64; N] {
        std::array::from_fn(|i| ORDER.iter().fold(-0.0, |sum, &k| sum + a[(i, k)] * x[k]))
    }

    #[test]
    fn order_holds_every_state_once_glucose_last() {
        let mut seen = ORDER;
        seen.sort();
        assert_eq!(seen, std::array::from_fn(|k| k));
        assert_eq!(ORDER[N - 2..], [0, 1]);
    }

    #[test]
    fn kernels_equal_the_product_in_order_bit_for_bit() {
        let mut rng = Rng::from_seed(5);
        type Kernel = fn(&[f64; N * N], &[f64; N]) -> [f64; N];
        // Each kernel on matrices on the aware mask, for an x on the states its own mask
        // writes (the unaware model's kernel: `paired_kernels_give_each_lane_...`).
        let kernels: [(Kernel, _, _); 2] =
            [(aware, AWARE, AWARE), (pramlintide, AWARE, PRAMLINTIDE)];
        for (kernel, mask, own) in kernels {
            let moved: Vec<usize> = (0..N).filter(|&k| own[k].contains(&true)).collect();
            let (mut nonzero, states) = (0, moved.len());
            for _ in 0..300 {
                let a = on_mask(&mut rng, &mask);
                assert!(fits(&a, &off_bits(&mask)));
                let x = SVector::<f64, N>::from_fn(|k, _| {
                    if moved.contains(&k) {
                        rng.normal() * 10f64.powf(6.0 * rng.uniform() - 3.0)
                    } else {
                        0.0
                    }
                });
                let x: [f64; N] = x.into();
                assert!(moves_within(&x, &own));
                let (dense, fast) = (in_order(&a, &x), kernel(entries(&a), &x));
                for i in 0..N {
                    assert!(same(dense[i], fast[i]), "row {i}: {} {}", dense[i], fast[i]);
                    nonzero += usize::from(dense[i] != 0.0);
                }
            }
            assert!(nonzero > 300 * states / 2, "{nonzero}");
        }
    }

    /// The paired kernels give each lane the in-order product's values (a zero's sign
    /// aside): the free response's lane on any x, the insulin step's on an x that moves only
    /// glucose and the insulin chain. The unaware one leaves out only the pramlintide
    /// states' rows, which no row it keeps reads.
    #[test]
    fn paired_kernels_give_each_lane_the_product_in_order() {
        use crate::closed_loop::controller::mpc::model::ix;
        // (Glucose, then the insulin chain: states 0 to 4.)
        assert_eq!([ix::Q1, ix::Q2, ix::XI, ix::I, ix::X], [0, 1, 2, 3, 4]);
        let mut rng = Rng::from_seed(8);
        type Kernel = fn(&Spread, &[Lanes; N]) -> [Lanes; N];
        let kernels: [(Kernel, _, &[usize]); 2] = [
            (aware_paired, AWARE, &[]),
            (unaware_paired, UNAWARE, &[7, 8, 9]),
        ];
        let mut nonzero = 0;
        for (kernel, mask, left_out) in kernels {
            for &i in left_out {
                assert!((0..N).all(|r| left_out.contains(&r) || !mask[r][i]));
            }
            for _ in 0..300 {
                let a = on_mask(&mut rng, &mask);
                let mut value = || rng.normal() * 10f64.powf(6.0 * rng.uniform() - 3.0);
                let x: [f64; N] = std::array::from_fn(|_| value());
                let v: [f64; N] = std::array::from_fn(|k| if k <= ix::X { value() } else { 0.0 });
                let lanes = std::array::from_fn(|i| Lanes::new(x[i], v[i]));
                let y = kernel(&Spread::of(&a), &lanes);
                let (yx, yv) = (in_order(&a, &x), in_order(&a, &v));
                for i in (0..N).filter(|i| !left_out.contains(i)) {
                    assert!(same(yx[i], y[i].lo()), "row {i}: {} {}", yx[i], y[i].lo());
                    assert!(same(yv[i], y[i].hi()), "row {i}: {} {}", yv[i], y[i].hi());
                    nonzero += usize::from(yv[i] != 0.0);
                }
            }
        }
        assert!(nonzero > 2 * 300 * 5 / 2, "{nonzero}");
    }

    /// The terms of every entry of a product on `mask`: (i, j, the k ascending).
    fn terms<const M: usize>(mask: &[[bool; M]; M]) -> Vec<(usize, usize, Vec<usize>)> {
        let mut out = Vec::new();
        for i in 0..M {
            for j in 0..M {
                let ks: Vec<usize> = (0..M).filter(|&k| mask[i][k] && mask[k][j]).collect();
                if !ks.is_empty() {
                    out.push((i, j, ks));
                }
            }
        }
        out
    }

    /// products.rs as the masks give it.
    fn products_source() -> String {
        let mut s = String::from(
            "//! Generated from the masks in structure/mod.rs by its test \
             `products_rs_is_generated_from_the_masks`\n//! (`UPDATE_GENERATED=1 cargo test \
             --release --lib products_rs` rewrites it): do not edit.\n//! Each entry of c = a b \
             lists its terms `[i, j; k...]`, k ascending; `[i, j, j + 1; k...]` two adjacent \
             entries\n//! side by side, over the union of their terms.\n\n",
        );
        let aware = terms(&AWARE);
        let unaware = terms(&UNAWARE_COMPACT);
        for (name, m, doc, list) in [
            ("aware", N, "the pram-aware pattern (`AWARE`)", aware),
            (
                "unaware",
                8,
                "the pram-unaware pattern (`UNAWARE_COMPACT`)",
                unaware,
            ),
        ] {
            let count: usize = list.iter().map(|t| t.2.len()).sum();
            s += &format!(
                "#[rustfmt::skip]\nproduct! {{\n    /// c = a b for a and b on {doc}: {count} terms.\n    {name}, {m}:\n"
            );
            // Adjacent entries of a row in pairs, over the union of their terms.
            let mut at = 0;
            while at < list.len() {
                let (i, j, ks) = &list[at];
                let pair = list
                    .get(at + 1)
                    .filter(|(i1, j1, _)| i1 == i && *j1 == j + 1);
                let (head, mut ks) = match pair {
                    Some((_, j1, ks1)) => (
                        format!("{i}, {j}, {j1}"),
                        [ks.clone(), ks1.clone()].concat(),
                    ),
                    None => (format!("{i}, {j}"), ks.clone()),
                };
                ks.sort();
                ks.dedup();
                let ks: Vec<String> = ks.iter().map(usize::to_string).collect();
                s += &format!("    [{head}; {}],\n", ks.join(", "));
                at += if pair.is_some() { 2 } else { 1 };
            }
            s += "}\n\n";
        }
        s.pop();
        s
    }

    #[test]
    fn products_rs_is_generated_from_the_masks() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("src/closed_loop/controller/mpc/kernels/structure/products.rs");
        let want = products_source();
        if std::env::var_os("UPDATE_GENERATED").is_some() {
            std::fs::write(&path, &want).unwrap();
        }
        let have = std::fs::read_to_string(&path).unwrap();
        assert!(
            have == want,
            "products.rs is stale: UPDATE_GENERATED=1 regenerates it"
        );
    }

    /// The patterns are closed under products and hold the diagonal, so every matrix the
    /// discretisation forms from one on them stays on them.
    #[test]
    fn the_patterns_are_closed_under_products() {
        fn closed<const M: usize>(mask: &[[bool; M]; M]) -> bool {
            (0..M).all(|i| {
                mask[i][i]
                    && (0..M).all(|j| mask[i][j] || !(0..M).any(|k| mask[i][k] && mask[k][j]))
            })
        }
        assert!(closed(&AWARE) && closed(&UNAWARE_COMPACT));
        let open = {
            let mut m = AWARE;
            m[0][5] = false; // Q1 from M1, which reaches it through M2
            m
        };
        assert!(!closed(&open));
    }

    /// The generated products against the general one bit for bit, on random matrices on
    /// the patterns with values over 12 decades.
    #[test]
    fn the_products_equal_the_general_product_bit_for_bit() {
        fn general<const M: usize>(a: &[[f64; M]; M], b: &[[f64; M]; M]) -> [[f64; M]; M] {
            let mut c = [[0.0; M]; M];
            for i in 0..M {
                for j in 0..M {
                    for k in 0..M {
                        c[i][j] += a[i][k] * b[k][j];
                    }
                }
            }
            c
        }
        fn random<const M: usize>(rng: &mut Rng, mask: &[[bool; M]; M]) -> [[f64; M]; M] {
            std::array::from_fn(|i| {
                std::array::from_fn(|k| {
                    if mask[i][k] && rng.uniform() > 0.1 {
                        rng.normal() * 10f64.powf(12.0 * rng.uniform() - 6.0)
                    } else {
                        0.0
                    }
                })
            })
        }
        type Product<const M: usize> = fn(&[[f64; M]; M], &[[f64; M]; M], &mut [[f64; M]; M]);
        fn check<const M: usize>(rng: &mut Rng, mask: &[[bool; M]; M], fast: Product<M>) {
            let mut nonzero = 0;
            // One buffer for all products, as the discretisation uses its own: zero off the
            // pattern from the start, and never written there.
            let mut have = [[0.0; M]; M];
            for _ in 0..300 {
                let (a, b) = (random(rng, mask), random(rng, mask));
                let want = general(&a, &b);
                fast(&a, &b, &mut have);
                for i in 0..M {
                    for j in 0..M {
                        assert!(same(want[i][j], have[i][j]), "({i}, {j})");
                        nonzero += usize::from(want[i][j] != 0.0);
                    }
                }
            }
            assert!(nonzero > 300 * M * 2, "{nonzero}");
        }
        let mut rng = Rng::from_seed(8);
        check(&mut rng, &AWARE, products::aware);
        check(&mut rng, &UNAWARE_COMPACT, products::unaware);
    }

    #[test]
    fn a_matrix_off_the_mask_does_not_fit() {
        let mut a = SMatrix::<f64, N, N>::identity();
        assert!(fits(&a, &UNAWARE_OFF) && fits(&a, &AWARE_OFF));
        // Off both masks, a zero of either sign fits, as `== 0.0` has it; NaN does not.
        a[(2, 0)] = -0.0;
        assert!(fits(&a, &UNAWARE_OFF) && fits(&a, &AWARE_OFF));
        a[(2, 0)] = f64::NAN;
        assert!(!fits(&a, &UNAWARE_OFF) && !fits(&a, &AWARE_OFF));
        a[(2, 0)] = 0.0;
        a[(5, 8)] = 1e-30; // M1 slowed by QP2: aware only
        assert!(fits(&a, &AWARE_OFF) && !fits(&a, &UNAWARE_OFF));
        a[(2, 0)] = 1.0; // glucose feeding xI: neither
        assert!(!fits(&a, &AWARE_OFF));
    }

    /// The model's own matrices fit: pram-aware with a meal and pramlintide on board (FOH
    /// and ZOH), pram-unaware with a meal.
    #[test]
    fn the_models_transition_matrices_fit_their_kernels() {
        use crate::closed_loop::controller::mpc::linearize::{
            Linearization, continuous, discretize,
        };
        use crate::closed_loop::controller::mpc::model::{ProcessModel, ix, u_per_h_to_model};
        for (aware, kind) in [
            (true, Linearization::Foh),
            (true, Linearization::Zoh),
            (false, Linearization::Foh),
        ] {
            let m = ProcessModel::new(75.0, 1.1, aware, 10000.0);
            let mut x = m.steady_state(180.0, u_per_h_to_model(1.1, 75.0));
            x[ix::M1] = 40.0;
            x[ix::M2] = 20.0;
            x[ix::QP1] = 1e5;
            x[ix::QP2] = 3e3;
            x[ix::QP3] = 1e4;
            let (a, c) = continuous(&m, &x, kind);
            let d = discretize(&m, &a, &c, 5.0);
            let mask = if aware { &AWARE } else { &UNAWARE };
            assert!(fits(&d.ad, &off_bits(mask)), "aware {aware} {kind:?}");
            // The mask is not loose: with FOH, every entry on it is nonzero here (ZOH
            // freezes the pramlintide slowing, so its Ad has no pramlintide couplings).
            if kind == Linearization::Zoh {
                continue;
            }
            for (i, row) in mask.iter().enumerate() {
                for (k, &on) in row.iter().enumerate() {
                    assert!(!on || d.ad[(i, k)] != 0.0, "({i}, {k})");
                }
            }
        }
    }
}
