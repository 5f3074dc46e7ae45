//! The only place randomness comes from.
//!
//! One generator type, [`Rng`] (xoshiro256**, seeded through SplitMix64), and a fixed seed
//! tree: trial seed -> patient seed (mixed from the patient's id, never its row) -> one stream
//! per component ([`Stream`]). The algorithms are written here rather than taken from a crate so
//! that a dependency upgrade can never change a committed cohort or a published run.
//!
//! Stream numbers are part of the reproducibility promise: they are assigned once and never
//! renumbered. The arm is never mixed in, so every arm sees the same meals and sensor noise
//! (common random numbers).

/// Independent random streams of one patient. The discriminants are fixed forever.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stream {
    /// Meal schedule generation (days, times, sizes).
    Meals = 1,
    /// CGM sensor noise.
    Sensor = 2,
    /// Which meals are announced to the controller.
    Announcements = 3,
    /// Cohort generation (one stream for the whole population, keyed by the generator seed).
    CohortGenerator = 4,
    /// The phase of a patient's circadian sensitivity cycle (rule `random`).
    Circadian = 5,
    /// Hazards: random occurrences, noise bursts, day-to-day sensitivity.
    Hazards = 6,
    /// Free-living variability (`[variability]`): one sub-stream per part.
    Variability = 7,
}

/// SplitMix64 step: the standard 64-bit finaliser, used to expand and mix seeds.
pub(crate) fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a, 64 bit: a fixed, documented hash of a patient id (never `DefaultHasher`, whose
/// output may change between Rust releases).
pub(crate) fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// Mixes two 64-bit values into one seed.
pub(crate) fn mix(a: u64, b: u64) -> u64 {
    let mut s = a ^ b.rotate_left(32) ^ 0x6A09_E667_F3BC_C909;
    splitmix64(&mut s);
    let x = splitmix64(&mut s);
    let mut t = x ^ b;
    splitmix64(&mut t)
}

/// Seed of one patient: the trial seed mixed with the hash of the patient id.
pub fn patient_seed(trial_seed: u64, patient_id: &str) -> u64 {
    mix(trial_seed, fnv1a64(patient_id.as_bytes()))
}

/// xoshiro256** (Blackman and Vigna 2018): fast, 256-bit state, passes BigCrush.
#[derive(Clone, Debug)]
pub struct Rng {
    s: [u64; 4],
    /// Second normal deviate of the last Box-Muller pair, if unused.
    spare_normal: Option<f64>,
}

impl Rng {
    /// A generator whose state is expanded from `seed` by SplitMix64.
    pub fn from_seed(seed: u64) -> Self {
        let mut sm = seed;
        let s = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        Rng {
            s,
            spare_normal: None,
        }
    }

    /// The stream `stream` of the patient (or population) seeded with `seed`.
    pub fn stream(seed: u64, stream: Stream) -> Self {
        Rng::from_seed(mix(seed, stream as u64))
    }

    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform on [0, 1), 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform on [lo, hi).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer on [lo, hi] (inclusive), by rejection (no modulo bias).
    pub fn integer_in(&mut self, lo: u32, hi: u32) -> u32 {
        assert!(lo <= hi, "integer_in: empty range");
        let span = u64::from(hi - lo) + 1;
        let zone = u64::MAX - (u64::MAX % span);
        loop {
            let x = self.next_u64();
            if x < zone {
                return lo + (x % span) as u32;
            }
        }
    }

    /// Bernoulli trial with success probability `p`.
    pub fn bernoulli(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// Standard normal deviate (Box-Muller, both deviates of a pair used).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        // 1 - uniform() lies in (0, 1], so the logarithm is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let theta = std::f64::consts::TAU * u2;
        self.spare_normal = Some(r * theta.sin());
        r * theta.cos()
    }

    /// Normal deviate with the given mean and standard deviation.
    pub fn normal_with(&mut self, mean: f64, sd: f64) -> f64 {
        mean + sd * self.normal()
    }

    /// Poisson deviate (Knuth's product method; fine for the small means used here).
    pub fn poisson(&mut self, mean: f64) -> u32 {
        let limit = (-mean).exp();
        let mut k = 0;
        let mut p = self.uniform();
        while p > limit {
            k += 1;
            p *= self.uniform();
        }
        k
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = Rng::stream(7, Stream::Meals);
        let mut b = Rng::stream(7, Stream::Meals);
        let mut c = Rng::stream(7, Stream::Sensor);
        let xa: Vec<u64> = (0..4).map(|_| a.next_u64()).collect();
        let xb: Vec<u64> = (0..4).map(|_| b.next_u64()).collect();
        let xc: Vec<u64> = (0..4).map(|_| c.next_u64()).collect();
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
    }

    #[test]
    fn patient_seed_depends_on_id_not_order() {
        assert_eq!(patient_seed(1, "p001"), patient_seed(1, "p001"));
        assert_ne!(patient_seed(1, "p001"), patient_seed(1, "p002"));
        assert_ne!(patient_seed(1, "p001"), patient_seed(2, "p001"));
    }

    #[test]
    fn fnv_matches_reference_vectors() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a64(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn normal_moments() {
        let mut r = Rng::from_seed(42);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        // Standard errors: 1/sqrt(n) = 0.0022 for the mean, sqrt(2/n) = 0.0032 for the variance.
        assert!(mean.abs() < 0.011, "mean {mean}");
        assert!((var - 1.0).abs() < 0.016, "var {var}");
    }

    #[test]
    fn integer_in_covers_range_uniformly() {
        let mut r = Rng::from_seed(3);
        let mut counts = [0u32; 10];
        for _ in 0..100_000 {
            counts[r.integer_in(3, 12) as usize - 3] += 1;
        }
        for c in counts {
            // Expected 10_000, SD about 95.
            assert!((9_500..10_500).contains(&c), "{counts:?}");
        }
    }

    #[test]
    fn poisson_mean() {
        let mut r = Rng::from_seed(9);
        let n = 100_000;
        let s: u64 = (0..n).map(|_| u64::from(r.poisson(1.5))).sum();
        let m = s as f64 / n as f64;
        assert!((m - 1.5).abs() < 0.02, "{m}");
    }
}
