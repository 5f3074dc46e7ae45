//! Pumps turn a commanded dose into a delivered one: never negative, in whole increments,
//! at most a maximum per control period. The delivered dose is what the plant receives and
//! what every table records.
//!
//! Like a real pump delivering basal in pulses, the fraction of an increment not yet delivered
//! is carried to the next period (so 0.8 U/h is not rounded down to 0.6 U/h); a zero command
//! (suspend) forgets the carry, and a dose cut by the limit carries nothing over.

/// Increment and limit of one pump, in its own unit (U for insulin, mcg for pramlintide).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PumpLimits {
    pub increment: f64,
    pub max_per_period: f64,
}

impl PumpLimits {
    /// No increment and no limit: every commanded dose (>= 0) delivered as it is, as the OHSU
    /// code delivers its doses (`pumps.exact`).
    pub const EXACT: PumpLimits = PumpLimits {
        increment: 0.0,
        max_per_period: f64::INFINITY,
    };

    /// The insulin pump of a scenario that says nothing, U: 0.05-U increments, at most 25 U
    /// (a maximum bolus) in one period.
    pub const DEFAULT_INSULIN: PumpLimits = PumpLimits {
        increment: 0.05,
        max_per_period: 25.0,
    };

    /// The pramlintide pump's, mcg: 0.3 mcg (0.05 U of a 6 mcg/U co-formulation), at most
    /// 150 mcg (25 U x 6 mcg/U) in one period.
    pub const DEFAULT_PRAMLINTIDE: PumpLimits = PumpLimits {
        increment: 0.3,
        max_per_period: 150.0,
    };

    pub fn is_exact(&self) -> bool {
        *self == Self::EXACT
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Pump {
    limits: PumpLimits,
    /// Pulses' worth of dose commanded but not yet delivered, < one increment.
    carry: f64,
    /// The largest whole number of increments allowed in one period.
    max_pulses: f64,
}

impl Pump {
    pub fn new(limits: PumpLimits) -> Self {
        Pump {
            limits,
            carry: 0.0,
            max_pulses: (limits.max_per_period / limits.increment + 1e-9).floor(),
        }
    }

    /// Delivers `commanded` (any value; NaN and negatives deliver nothing).
    pub fn deliver(&mut self, commanded: f64) -> f64 {
        if commanded.is_nan() || commanded <= 0.0 {
            self.carry = 0.0;
            return 0.0;
        }
        if self.limits == PumpLimits::EXACT {
            return commanded;
        }
        let total = commanded + self.carry;
        // The small epsilon keeps 3 x 0.05 from counting as 2.999... pulses.
        let pulses = (total / self.limits.increment + 1e-9).floor();
        if pulses >= self.max_pulses {
            self.carry = 0.0;
            return self.max_pulses * self.limits.increment;
        }
        let delivered = pulses * self.limits.increment;
        self.carry = (total - delivered).max(0.0);
        delivered
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const INSULIN: PumpLimits = PumpLimits {
        increment: 0.05,
        max_per_period: 25.0,
    };

    #[test]
    fn basal_pulses_deliver_the_programmed_rate() {
        let mut p = Pump::new(INSULIN);
        let per_period = 0.8 / 12.0; // 0.8 U/h in 5-min periods
        let total: f64 = (0..12 * 24).map(|_| p.deliver(per_period)).sum();
        assert!((total - 0.8 * 24.0).abs() < 0.05 + 1e-9, "{total}");
    }

    #[test]
    fn an_exact_pump_delivers_what_it_is_told() {
        let mut p = Pump::new(PumpLimits::EXACT);
        assert_eq!(p.deliver(0.0123456), 0.0123456);
        assert_eq!(p.deliver(31.7), 31.7);
        assert_eq!(p.deliver(-1.0), 0.0);
    }

    #[test]
    fn rounding_and_limits() {
        let mut p = Pump::new(INSULIN);
        assert!((p.deliver(0.149) - 0.10).abs() < 1e-12);
        assert_eq!(p.deliver(-1.0), 0.0);
        assert_eq!(p.deliver(f64::NAN), 0.0);
        assert!((p.deliver(100.0) - 25.0).abs() < 1e-9);
        assert!((p.deliver(0.15) - 0.15).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn delivered_is_never_negative_nor_above_limit(cmds in proptest::collection::vec(-5.0f64..40.0, 1..200)) {
            let mut p = Pump::new(INSULIN);
            for c in cmds {
                let d = p.deliver(c);
                prop_assert!(d >= 0.0);
                prop_assert!(d <= INSULIN.max_per_period + 1e-9);
                let pulses = d / INSULIN.increment;
                prop_assert!((pulses - pulses.round()).abs() < 1e-6);
            }
        }
    }
}
