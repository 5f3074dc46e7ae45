//! Meal schedules: what each virtual patient eats and when. Generated T1DEXI-like
//! ([`generator`]) or read from a CSV log ([`import`]), which [`t1dexi`] makes from T1DEXI's
//! transport files ([`xpt`]). A schedule belongs to the patient, not
//! the arm: every arm replays the same meals (common random numbers).

pub mod generator;
pub mod import;
pub mod t1dexi;
pub mod xpt;

/// The kind of an eating event, as logged in T1DEXI (MEAL or SNACK).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum MealKind {
    Meal,
    Snack,
}

impl MealKind {
    pub fn as_str(self) -> &'static str {
        match self {
            MealKind::Meal => "meal",
            MealKind::Snack => "snack",
        }
    }
}

/// One eating event.
#[derive(Clone, Debug, PartialEq)]
pub struct MealEvent {
    /// Minutes from the start of the simulation.
    pub minutes: u32,
    pub carbs_g: f64,
    pub kind: MealKind,
}

/// A patient's meal schedule and how long to simulate it.
#[derive(Clone, Debug, PartialEq)]
pub struct MealSchedule {
    pub days: u32,
    /// Sorted by time.
    pub events: Vec<MealEvent>,
}

impl MealSchedule {
    pub fn duration_min(&self) -> u32 {
        self.days * crate::units::MIN_PER_DAY
    }
}
