//! Two f64 side by side, for the MPC's paired sums (the prediction's kernels and the
//! discretisation's products in `structure/`, the condensing's `sums_of_five`): one
//! instruction for both where the processor has one (SSE2, which every x86_64 has), two elsewhere. Each lane
//! is computed by the same IEEE multiplication or addition either way, so the bits are the
//! same on every machine and equal those of the scalar code.

#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
mod imp {
    // SAFETY (every `unsafe` below): these intrinsics need SSE2, which this module is
    // compiled only with (the cfg above; it is part of x86_64 itself), and they touch no
    // memory but their arguments.
    use std::arch::x86_64::{
        __m128d, _mm_add_pd, _mm_cvtsd_f64, _mm_mul_pd, _mm_set_pd, _mm_set1_pd, _mm_unpackhi_pd,
    };

    #[derive(Clone, Copy, Debug)]
    #[repr(transparent)]
    pub struct Lanes(__m128d);

    impl Lanes {
        #[inline(always)]
        pub fn new(lo: f64, hi: f64) -> Self {
            Lanes(unsafe { _mm_set_pd(hi, lo) })
        }
        #[inline(always)]
        pub fn splat(v: f64) -> Self {
            Lanes(unsafe { _mm_set1_pd(v) })
        }
        #[inline(always)]
        pub fn lo(self) -> f64 {
            unsafe { _mm_cvtsd_f64(self.0) }
        }
        #[inline(always)]
        pub fn hi(self) -> f64 {
            unsafe { _mm_cvtsd_f64(_mm_unpackhi_pd(self.0, self.0)) }
        }
    }

    impl std::ops::Add for Lanes {
        type Output = Lanes;
        #[inline(always)]
        fn add(self, other: Self) -> Self {
            Lanes(unsafe { _mm_add_pd(self.0, other.0) })
        }
    }

    impl std::ops::Mul for Lanes {
        type Output = Lanes;
        #[inline(always)]
        fn mul(self, other: Self) -> Self {
            Lanes(unsafe { _mm_mul_pd(self.0, other.0) })
        }
    }
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
mod imp {
    #[derive(Clone, Copy, Debug)]
    pub struct Lanes([f64; 2]);

    impl Lanes {
        #[inline(always)]
        pub fn new(lo: f64, hi: f64) -> Self {
            Lanes([lo, hi])
        }
        #[inline(always)]
        pub fn splat(v: f64) -> Self {
            Lanes([v, v])
        }
        #[inline(always)]
        pub fn lo(self) -> f64 {
            self.0[0]
        }
        #[inline(always)]
        pub fn hi(self) -> f64 {
            self.0[1]
        }
    }

    impl std::ops::Add for Lanes {
        type Output = Lanes;
        #[inline(always)]
        fn add(self, other: Self) -> Self {
            Lanes([self.0[0] + other.0[0], self.0[1] + other.0[1]])
        }
    }

    impl std::ops::Mul for Lanes {
        type Output = Lanes;
        #[inline(always)]
        fn mul(self, other: Self) -> Self {
            Lanes([self.0[0] * other.0[0], self.0[1] * other.0[1]])
        }
    }
}

pub use imp::Lanes;

#[cfg(test)]
mod tests {
    use super::*;

    /// Each lane is the scalar operation, bit for bit, on values over many decades.
    #[test]
    fn each_lane_is_the_scalar_operation() {
        let mut rng = crate::rng::Rng::from_seed(21);
        for _ in 0..10_000 {
            let v: [f64; 4] =
                std::array::from_fn(|_| rng.normal() * 10f64.powf(20.0 * rng.uniform() - 10.0));
            let (a, b) = (Lanes::new(v[0], v[1]), Lanes::new(v[2], v[3]));
            assert_eq!(
                (a.lo().to_bits(), a.hi().to_bits()),
                (v[0].to_bits(), v[1].to_bits())
            );
            let (s, p) = (a + b, a * b);
            assert_eq!(s.lo().to_bits(), (v[0] + v[2]).to_bits());
            assert_eq!(s.hi().to_bits(), (v[1] + v[3]).to_bits());
            assert_eq!(p.lo().to_bits(), (v[0] * v[2]).to_bits());
            assert_eq!(p.hi().to_bits(), (v[1] * v[3]).to_bits());
            let c = Lanes::splat(v[0]);
            assert_eq!(
                (c.lo().to_bits(), c.hi().to_bits()),
                (v[0].to_bits(), v[0].to_bits())
            );
        }
    }
}
