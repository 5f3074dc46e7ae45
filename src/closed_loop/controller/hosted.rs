//! Controllers that a host program supplies at run time (`controller = "python"`: the Python
//! package passes its objects in). The scenario names the arm; before the run, the host puts
//! a [`ControllerFactory`] into the arm's [`Hosted`] slot, and the engine asks it for one
//! controller per patient. The messages are those of [`super::protocol`].

use super::{Command, Controller, Observation, PramlintidePlan};
use crate::cohort::VirtualPatient;
use std::sync::Arc;

/// Makes one controller per patient (each with its own state: patients run in parallel).
pub trait ControllerFactory: Send + Sync {
    fn build(&self, patient: &VirtualPatient, plan: PramlintidePlan) -> Box<dyn Controller>;
}

/// An arm's hosted controller: empty as the scenario file leaves it, filled by the host.
#[derive(Clone, Default)]
pub struct Hosted {
    pub factory: Option<Arc<dyn ControllerFactory>>,
}

impl std::fmt::Debug for Hosted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let state = if self.factory.is_some() {
            "supplied"
        } else {
            "not supplied"
        };
        write!(f, "Hosted({state})")
    }
}

impl PartialEq for Hosted {
    fn eq(&self, other: &Self) -> bool {
        match (&self.factory, &other.factory) {
            (Some(a), Some(b)) => Arc::ptr_eq(a, b),
            (None, None) => true,
            _ => false,
        }
    }
}

/// Why a hosted arm cannot run when nothing supplied its controller.
pub(crate) const NOT_SUPPLIED: &str = "controller = \"python\" arms take their controller from the \
    Python package: trial.run(scenario, controllers={\"<arm>\": obj})";

impl Hosted {
    pub fn build(&self, patient: &VirtualPatient, plan: PramlintidePlan) -> Box<dyn Controller> {
        match &self.factory {
            Some(f) => f.build(patient, plan),
            None => Box::new(Failed(NOT_SUPPLIED.into())),
        }
    }
}

/// A controller that could not be made: it fails at the first period with the reason.
pub struct Failed(pub String);

impl Controller for Failed {
    fn step(&mut self, _: &Observation<'_>) -> Command {
        Command::default()
    }
    fn failure(&self) -> Option<String> {
        Some(self.0.clone())
    }
}
