//! The detector's activation, tanh, in plain f64 arithmetic (docs/performance.md, "Rounding
//! allowed to change"). libm's tanh is the detector's largest single cost (about 60% of a
//! forward pass), and which code it runs is chosen at run time by the processor (glibc takes
//! an FMA build of its expm1 where the CPU has FMA), so its bits may depend on the machine.
//! This one is about thirty additions and multiplications and one division, with no branch
//! on the value, so the same bits on every machine and whatever the libm, within a few units
//! in the last place of the exact value (the test below measures it against libm's).
//!
//! tanh(x) = m / (m + 2) with m = exp(2|x|) - 1, the sign of x put back. exp(y) - 1 is
//! 2^n (1 + p) - 1 with n the integer nearest y / ln 2 and p = exp(r) - 1 for the remainder
//! r = y - n ln 2 (|r| <= ln 2 / 2), from its Taylor series to r^13 (truncation below
//! 1e-17 of p). ln 2 is split in a part with trailing zero bits, so that n times it is
//! exact, and the rest (Cody and Waite's reduction). For n = 0 (|x| < 0.17) m is p itself,
//! so small arguments keep their relative accuracy. Beyond |x| = 19.1, tanh is 1 to within
//! half a unit in the last place.

/// ln 2's leading 32 bits (0.693147180369123816490: its last 21 bits are zero, so n LN2_HI
/// is exact for n < 2^21) and the rest (1.90821492927058770002e-10), by their bits.
const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
const INV_LN2: f64 = std::f64::consts::LOG2_E;
/// Adding and subtracting 1.5 x 2^52 rounds a number below 2^51 to the nearest integer.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// |x| beyond which tanh(x) rounds to 1.
const SATURATED: f64 = 19.1;

/// tanh(x), within a few units in the last place; NaN for NaN.
#[inline(always)]
pub fn tanh(x: f64) -> f64 {
    let mut v = [x];
    tanh_each(&mut v);
    v[0]
}

/// 1/13, 1/12, ..., 1/3, 1/2: the Taylor series' factors, innermost first.
const INV: [f64; 12] = [
    1.0 / 13.0,
    1.0 / 12.0,
    1.0 / 11.0,
    1.0 / 10.0,
    1.0 / 9.0,
    1.0 / 8.0,
    1.0 / 7.0,
    1.0 / 6.0,
    1.0 / 5.0,
    1.0 / 4.0,
    1.0 / 3.0,
    0.5,
];

/// [`tanh`] of each entry of `v`, in place. Each operation is written once across all the
/// entries, so that the entries' chains of dependent arithmetic (the series is twelve in a
/// row) run side by side instead of one after another; each entry sees the same operations
/// in the same order, so its bits do not depend on K or on its neighbours.
#[inline(always)]
pub(crate) fn tanh_each<const K: usize>(v: &mut [f64; K]) {
    let (mut t, mut r, mut p) = ([0.0; K], [0.0; K], [0.0; K]);
    for i in 0..K {
        let a = v[i].abs();
        // (A comparison, not `min`: NaN stays NaN.)
        let a = if a > SATURATED { SATURATED } else { a };
        let y = 2.0 * a;
        // t = 1.5 2^52 + n exactly, so t's low bits are n's.
        t[i] = y * INV_LN2 + ROUND;
        let n = t[i] - ROUND;
        r[i] = (y - n * LN2_HI) - n * LN2_LO;
    }
    // exp(r) - 1 = r (1 + r/2 (1 + r/3 (1 + ... (1 + r/13)))).
    for i in 0..K {
        p[i] = 1.0 + r[i] * INV[0];
    }
    for f in &INV[1..] {
        for i in 0..K {
            p[i] = 1.0 + r[i] * f * p[i];
        }
    }
    for i in 0..K {
        let p = p[i] * r[i];
        // 2^n, n in 0..=55, from n's bits in t: (t's bits + 1023) << 52 keeps the low 12
        // bits, 1023 + n, as the exponent (no conversion to an integer, so that the
        // compiler can do two at once). A NaN carries through p.
        let two_n = f64::from_bits(t[i].to_bits().wrapping_add(1023) << 52);
        let m = two_n * p + (two_n - 1.0);
        v[i] = (m / (m + 2.0)).copysign(v[i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance in units in the last place between two finite numbers of one sign.
    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    /// Against libm's tanh on a million points from 1e-300 to 30 (and their negatives): at
    /// most 4 units in the last place apart (3 at worst when written; libm's own error is below one), and never
    /// beyond 1 from below.
    #[test]
    fn within_four_units_in_the_last_place_of_libms() {
        let (mut worst, mut at) = (0, 0.0);
        let mut rng = crate::rng::Rng::from_seed(11);
        let dense = (0..400_000).map(|i| i as f64 * 5e-5); // 0 .. 20, every 5e-5
        let spread = (0..600_000).map(|_| 10f64.powf(rng.uniform() * 301.5 - 300.0));
        for x in dense.chain(spread) {
            for x in [x, -x] {
                let (ours, libm) = (tanh(x), x.tanh());
                assert!(ours.abs() <= 1.0, "{x}: {ours}");
                let d = ulps(ours, libm);
                if d > worst {
                    (worst, at) = (d, x);
                }
            }
        }
        assert!(worst <= 4, "{worst} ulps at {at}");
    }

    /// Side by side, each entry has the bits it has alone, whatever its neighbours.
    #[test]
    fn many_at_once_give_each_ones_bits() {
        let mut rng = crate::rng::Rng::from_seed(12);
        for _ in 0..2000 {
            let xs: [f64; 16] = std::array::from_fn(|_| 4.0 * rng.normal());
            let mut each = xs;
            tanh_each(&mut each);
            for (x, t) in xs.iter().zip(each) {
                assert_eq!(tanh(*x).to_bits(), t.to_bits(), "{x}");
            }
        }
        let mut odd = [f64::NAN, -0.0, 40.0, 1e-310, f64::NEG_INFINITY];
        tanh_each(&mut odd);
        assert!(odd[0].is_nan());
        assert_eq!(odd[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!(odd[2..], [1.0, 1e-310, -1.0]);
    }

    #[test]
    fn the_split_of_ln2_is_exact_where_it_must_be() {
        assert_eq!(LN2_HI.to_bits() & ((1 << 21) - 1), 0);
        assert_eq!(LN2_HI + LN2_LO, std::f64::consts::LN_2);
        assert!(LN2_LO.abs() < 1e-9);
    }

    #[test]
    fn odd_exact_at_the_edges_and_nan_for_nan() {
        assert_eq!(tanh(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
        assert_eq!(tanh(40.0), 1.0);
        assert_eq!(tanh(1e-310), 1e-310); // subnormal: tanh(x) = x
        assert!(tanh(f64::NAN).is_nan());
        for x in [1e-9, 0.1, 0.5, 1.0, 3.0, 12.0] {
            assert_eq!(tanh(-x).to_bits(), (-tanh(x)).to_bits());
        }
    }
}
