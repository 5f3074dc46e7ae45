//! Rescue carbohydrate, the OHSU rule (`GetRescueCarb`; docs/model.md, "Devices"): when the CGM
//! reads below the threshold, a fixed amount is eaten after a delay (absorbed by the plant's
//! fast rescue gut), and glucose is checked again some minutes after the rescue is eaten; the
//! OHSU numbers (70 mg/dL, 20 g, 20 and 40 min) are the defaults below. "40 min after a
//! rescue" is read as after the eating, so that the first rescue can act before a second one
//! is decided. The OHSU code's intended insulin cut never reached its plant and is not modelled.

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RescueSettings {
    pub enabled: bool,
    pub threshold_mg_dl: f64,
    pub carbs_g: f64,
    pub delay_min: u32,
    pub recheck_min: u32,
}

/// The rule's defaults, stated here once (the `[rescue]` keys of the settings registry read
/// them back).
impl Default for RescueSettings {
    fn default() -> Self {
        RescueSettings {
            enabled: true,
            threshold_mg_dl: 70.0,
            carbs_g: 20.0,
            delay_min: 20,
            recheck_min: 40,
        }
    }
}

#[derive(Clone, Debug)]
pub(crate) struct Rescuer {
    settings: RescueSettings,
    /// When the decided rescue will be eaten.
    pending_min: Option<u32>,
    /// No new decision before this time.
    next_check_min: u32,
}

impl Rescuer {
    pub fn new(settings: RescueSettings) -> Self {
        Rescuer {
            settings,
            pending_min: None,
            next_check_min: 0,
        }
    }

    /// Called once per control period at `now_min` with the CGM reading; returns the grams to
    /// eat during this period (`period_min` long), if any.
    pub fn step(&mut self, now_min: u32, period_min: u32, cgm_mg_dl: f64) -> Option<f64> {
        if !self.settings.enabled {
            return None;
        }
        if self.pending_min.is_none()
            && now_min >= self.next_check_min
            && cgm_mg_dl < self.settings.threshold_mg_dl
        {
            self.pending_min = Some(now_min + self.settings.delay_min);
        }
        match self.pending_min {
            Some(eat) if eat < now_min + period_min => {
                self.pending_min = None;
                self.next_check_min = eat + self.settings.recheck_min;
                Some(self.settings.carbs_g)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rescue_is_eaten_after_the_delay_and_rechecked_later() {
        let mut r = Rescuer::new(RescueSettings::default());
        let mut eaten = Vec::new();
        for k in 0..40 {
            let t = k * 5;
            if let Some(g) = r.step(t, 5, 60.0) {
                eaten.push((t, g));
            }
        }
        // Low from t = 0: eaten at 20, next decision at 60, eaten at 80, then 140, 200 (> 195).
        assert_eq!(eaten, vec![(20, 20.0), (80, 20.0), (140, 20.0)]);
    }

    #[test]
    fn no_rescue_when_disabled_or_not_low() {
        let mut off = Rescuer::new(RescueSettings {
            enabled: false,
            ..Default::default()
        });
        let mut fine = Rescuer::new(RescueSettings::default());
        for k in 0..100 {
            assert!(off.step(k * 5, 5, 40.0).is_none());
            assert!(fine.step(k * 5, 5, 70.0).is_none());
        }
    }
}
