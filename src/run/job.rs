//! One (arm, patient) job, set up the one way every route needs it: the engine's fan-out,
//! `trial bench`'s MPC figures and Python's `trial.Env` all start a patient from a [`Job`],
//! so that none of them can take another world, pramlintide plan, meal schedule or
//! insulin-on-board curve than the arm's (docs/architecture.md, "One idiom per job").

use crate::closed_loop::controller::mpc::IobCurve;
use crate::closed_loop::controller::mpc::PramlintidePlan;
use crate::closed_loop::controller::{Controller, MpcSettings};
use crate::closed_loop::simulation::Simulation;
use crate::closed_loop::{LoopError, LoopResult, LoopSettings, run_patient};
use crate::cohort::VirtualPatient;
use crate::meals::MealSchedule;
use crate::rng::patient_seed;
use crate::scenario::{Arm, ControllerConfig, Scenario};
use std::borrow::Cow;

/// Everything one (arm, patient) simulation starts from.
pub struct Job<'s> {
    pub arm: &'s Arm,
    pub patient: &'s VirtualPatient,
    /// The patient's seed (from the trial seed and the patient id: [`patient_seed`]).
    pub seed: u64,
    pub schedule: MealSchedule,
    /// The scenario's world with the arm's hazards ([`Scenario::settings_of`]).
    pub world: Cow<'s, LoopSettings>,
    /// The arm's pramlintide delivery made personal for the patient.
    pub plan: PramlintidePlan,
}

impl<'s> Job<'s> {
    /// The job of `arm` and `patient` of `scenario` under the scenario's trial seed.
    pub fn new(scenario: &'s Scenario, arm: &'s Arm, patient: &'s VirtualPatient) -> Self {
        Self::with_trial_seed(scenario, arm, patient, scenario.seed)
    }

    /// The same job under another trial seed (`trial run --seed`, `Env.reset(seed=)`): the
    /// patient's random streams and, for drawn meals, the schedule change with it.
    pub fn with_trial_seed(
        scenario: &'s Scenario,
        arm: &'s Arm,
        patient: &'s VirtualPatient,
        trial_seed: u64,
    ) -> Self {
        let seed = patient_seed(trial_seed, &patient.id);
        Job {
            arm,
            patient,
            seed,
            schedule: scenario.meals.schedule(&patient.id, seed),
            world: scenario.settings_of(arm),
            plan: arm.pramlintide.plan(patient),
        }
    }

    /// The arm's controller for this patient (`config` is the arm's own, or the engine's
    /// copy with an injected fault).
    pub fn controller(&self, config: &ControllerConfig) -> Box<dyn Controller> {
        config.build(self.patient, self.plan)
    }

    /// The arm's MPC settings as the MPC of this patient runs them (with the patient's
    /// pramlintide plan), or `None` for another controller.
    pub fn mpc_settings(&self) -> Option<MpcSettings> {
        match &self.arm.controller {
            ControllerConfig::Mpc(m) => Some(MpcSettings {
                pramlintide: self.plan,
                ..m.clone()
            }),
            _ => None,
        }
    }

    /// The insulin-on-board curve the arm counts by: its MPC's, else `linear_4h`.
    pub fn iob_curve(&self) -> IobCurve {
        match &self.arm.controller {
            ControllerConfig::Mpc(m) => m.iob_curve,
            _ => IobCurve::Linear4h,
        }
    }

    /// The simulation at its first step, for a caller that steps it itself (`trial.Env`).
    pub fn simulation(&self) -> Result<Simulation, LoopError> {
        Simulation::new(
            self.patient,
            &self.schedule,
            &self.world,
            self.arm.announce,
            self.plan,
            self.seed,
        )
    }

    /// Runs the whole simulation with `controller`.
    pub fn run(&self, controller: &mut dyn Controller) -> Result<LoopResult, LoopError> {
        run_patient(
            self.patient,
            &self.schedule,
            &self.world,
            self.arm.announce,
            self.plan,
            controller,
            self.seed,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::PramlintideArm;

    fn scenario(name: &str) -> Scenario {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        crate::scenario::load(&root.join("scenarios").join(name)).unwrap()
    }

    /// A hazard arm's world has its hazards (an earlier bench ran hazard arms without them,
    /// in the scenario's world).
    #[test]
    fn a_hazard_arm_runs_in_its_own_world_and_the_others_in_the_scenarios() {
        let s = scenario("safety_smoke.toml");
        let p = &s.patients[0];
        let plain = s.arms.iter().find(|a| a.hazards.is_empty()).unwrap();
        let hazard = s.arms.iter().find(|a| !a.hazards.is_empty()).unwrap();
        assert!(Job::new(&s, plain, p).world.hazards.is_empty());
        assert_eq!(
            Job::new(&s, hazard, p).world.hazards.names(),
            hazard.hazards.names()
        );
    }

    /// Before, `trial.Env` delivered pramlintide as if every arm were independent and
    /// counted insulin on board by `linear_4h` whatever the arm's MPC counted.
    #[test]
    fn the_plan_and_insulin_on_board_curve_are_the_arms() {
        let mut s = scenario("smoke.toml");
        let mut mpc = s.arms[0].clone();
        mpc.controller = ControllerConfig::Mpc(MpcSettings {
            iob_curve: IobCurve::Ohsu2022,
            ..MpcSettings::default()
        });
        mpc.pramlintide = PramlintideArm::FixedRatio { mcg_per_u: 6.0 };
        s.arms.push(mpc);
        let p = &s.patients[0];
        let job = Job::new(&s, s.arms.last().unwrap(), p);
        assert_eq!(job.iob_curve(), IobCurve::Ohsu2022);
        assert_eq!(job.plan, PramlintidePlan::FixedRatio { mcg_per_u: 6.0 });
        assert_eq!(job.mpc_settings().unwrap().pramlintide, job.plan);
        // Standard therapy without pramlintide: no MPC settings, the linear curve, no plan.
        let standard = Job::new(&s, &s.arms[0], p);
        assert!(matches!(
            s.arms[0].controller,
            ControllerConfig::StandardTherapy(_)
        ));
        assert_eq!(standard.iob_curve(), IobCurve::Linear4h);
        assert_eq!(standard.plan, PramlintidePlan::None);
        assert!(standard.mpc_settings().is_none());
    }

    #[test]
    fn another_trial_seed_is_another_patient_seed() {
        let s = scenario("smoke.toml");
        let (a, p) = (&s.arms[0], &s.patients[0]);
        assert_eq!(Job::new(&s, a, p).seed, patient_seed(s.seed, &p.id));
        assert_ne!(
            Job::with_trial_seed(&s, a, p, s.seed + 1).seed,
            Job::new(&s, a, p).seed
        );
    }
}
