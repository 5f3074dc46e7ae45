//! A controller in another process, in any language (`controller = "external"`): one child
//! per (arm, patient), started in the scenario file's directory, and one JSON line per
//! control period each way on its standard input and output. docs/external_controllers.md
//! gives the protocol (version [`PROTOCOL_VERSION`]). A child that cannot start, exits,
//! answers late or answers garbage fails its patient (a failed row with the reason), never
//! the run.

use super::{Command, Controller, Observation, PramlintidePlan};
use crate::cohort::VirtualPatient;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// The protocol's version, sent in the first message.
pub const PROTOCOL_VERSION: u32 = 1;

/// The end of the child's standard error kept for a failure's message, bytes.
const STDERR_TAIL: usize = 2000;

/// How an external arm's controller is started.
#[derive(Clone, Debug, PartialEq)]
pub struct ExternalSettings {
    /// The program and its arguments.
    pub command: Vec<String>,
    /// Where it runs: the scenario file's directory.
    pub dir: PathBuf,
    /// The longest wait for one reply, seconds.
    pub timeout_s: f64,
}

/// The default of `timeout_s`, seconds: far above a controller's step, short enough that a
/// hung child fails its patient soon.
pub const DEFAULT_TIMEOUT_S: f64 = 10.0;

/// The running child, or why it failed.
pub struct External {
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    replies: Option<Receiver<std::io::Result<String>>>,
    stderr: Arc<Mutex<String>>,
    /// The thread that keeps the end of the child's standard error.
    stderr_reader: Option<std::thread::JoinHandle<()>>,
    timeout: Duration,
    failure: Option<String>,
}

/// The first message: who the patient is and how pramlintide reaches them.
#[derive(serde::Serialize)]
struct Reset<'a> {
    protocol: u32,
    r#type: &'static str,
    patient: PatientInfo<'a>,
    pramlintide: PlanInfo,
}

#[derive(serde::Serialize)]
struct PatientInfo<'a> {
    id: &'a str,
    weight_kg: f64,
    basal_u_per_h: f64,
    icr_g_per_u: f64,
    cf_mg_dl_per_u: f64,
    tdi_u_per_day: f64,
}

#[derive(serde::Serialize)]
struct PlanInfo {
    /// `none`, `fixed_ratio`, `basal` or `independent` (only then is the reply's
    /// pramlintide delivered).
    delivery: &'static str,
    mcg_per_u: Option<f64>,
    mcg_per_h: Option<f64>,
}

/// One period's message.
#[derive(serde::Serialize)]
struct Step {
    r#type: &'static str,
    time_min: u32,
    minute_of_day: u32,
    cgm_mg_dl: f64,
    announced: Vec<Meal>,
    /// What the pumps delivered in the previous period (0 in the first).
    last_insulin_u: f64,
    last_pramlintide_mcg: f64,
}

#[derive(serde::Serialize)]
struct Meal {
    meal_time_min: u32,
    carbs_g: f64,
}

/// The child's answer.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Reply {
    insulin_u: f64,
    #[serde(default)]
    pramlintide_mcg: f64,
}

impl External {
    /// Starts the child and sends it the patient; a failure to start is kept and reported
    /// at the first period.
    pub fn start(
        settings: &ExternalSettings,
        patient: &VirtualPatient,
        plan: PramlintidePlan,
    ) -> Self {
        let mut me = External {
            child: None,
            stdin: None,
            replies: None,
            stderr: Arc::new(Mutex::new(String::new())),
            stderr_reader: None,
            timeout: Duration::from_secs_f64(settings.timeout_s),
            failure: None,
        };
        if let Err(why) = me.spawn(settings, patient, plan) {
            me.failure = Some(why);
        }
        me
    }

    fn spawn(
        &mut self,
        settings: &ExternalSettings,
        patient: &VirtualPatient,
        plan: PramlintidePlan,
    ) -> Result<(), String> {
        let (program, args) = settings
            .command
            .split_first()
            .ok_or("the command is empty")?;
        let mut child = std::process::Command::new(program)
            .args(args)
            .current_dir(&settings.dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start `{}`: {e}", settings.command.join(" ")))?;
        let stdout = child.stdout.take().expect("piped");
        let (send, receive) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                if send.send(line).is_err() {
                    break;
                }
            }
        });
        let mut stderr = child.stderr.take().expect("piped");
        let tail = Arc::clone(&self.stderr);
        self.stderr_reader = Some(std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = stderr.read(&mut buf) {
                if n == 0 {
                    break;
                }
                let mut t = tail.lock().unwrap_or_else(|p| p.into_inner());
                t.push_str(&String::from_utf8_lossy(&buf[..n]));
                if t.len() > 2 * STDERR_TAIL {
                    let cut = t.len() - STDERR_TAIL;
                    let cut = (cut..t.len()).find(|&i| t.is_char_boundary(i)).unwrap_or(0);
                    t.drain(..cut);
                }
            }
        }));
        self.stdin = child.stdin.take();
        self.child = Some(child);
        self.replies = Some(receive);
        let t = &patient.therapy;
        let (delivery, mcg_per_u, mcg_per_h) = match plan {
            PramlintidePlan::None => ("none", None, None),
            PramlintidePlan::FixedRatio { mcg_per_u } => ("fixed_ratio", Some(mcg_per_u), None),
            PramlintidePlan::Basal { mcg_per_h } => ("basal", None, Some(mcg_per_h)),
            PramlintidePlan::Independent => ("independent", None, None),
        };
        let reset = Reset {
            protocol: PROTOCOL_VERSION,
            r#type: "reset",
            patient: PatientInfo {
                id: &patient.id,
                weight_kg: patient.physiology.weight_kg(),
                basal_u_per_h: t.basal_u_per_h,
                icr_g_per_u: t.icr_g_per_u,
                cf_mg_dl_per_u: t.cf_mg_dl_per_u,
                tdi_u_per_day: t.tdir_u_per_day,
            },
            pramlintide: PlanInfo {
                delivery,
                mcg_per_u,
                mcg_per_h,
            },
        };
        self.send(&serde_json::to_string(&reset).expect("serialisable"))
    }

    fn send(&mut self, message: &str) -> Result<(), String> {
        let stdin = self.stdin.as_mut().ok_or("the controller is not running")?;
        writeln!(stdin, "{message}")
            .and_then(|()| stdin.flush())
            .map_err(|e| format!("cannot write to the controller: {e}"))
            .map_err(|why| self.with_stderr(why, true))
    }

    /// `why`, with the end of the child's standard error (on one line) when it wrote any;
    /// `ended`: the child is gone, so its standard error is read to its end first.
    fn with_stderr(&mut self, why: String, ended: bool) -> String {
        if ended && let Some(reader) = self.stderr_reader.take() {
            if let Some(child) = self.child.as_mut() {
                let _ = child.wait();
            }
            let _ = reader.join();
        }
        let tail = self.stderr.lock().unwrap_or_else(|p| p.into_inner());
        let tail = tail.trim();
        if tail.is_empty() {
            return why;
        }
        let start = tail.len().saturating_sub(STDERR_TAIL);
        let start = (start..tail.len())
            .find(|&i| tail.is_char_boundary(i))
            .unwrap_or(0);
        let tail: Vec<&str> = tail[start..].lines().map(str::trim_end).collect();
        format!("{why}; its standard error ended with: {}", tail.join(" | "))
    }

    fn exchange(&mut self, obs: &Observation<'_>) -> Result<Command, String> {
        let h = obs.history;
        let step = Step {
            r#type: "step",
            time_min: obs.time_min,
            minute_of_day: obs.minute_of_day,
            cgm_mg_dl: obs.cgm_mg_dl,
            announced: obs
                .announced
                .iter()
                .map(|a| Meal {
                    meal_time_min: a.meal_time_min,
                    carbs_g: a.carbs_g,
                })
                .collect(),
            last_insulin_u: h.insulin_u.last().copied().unwrap_or(0.0),
            last_pramlintide_mcg: h.pramlintide_mcg.last().copied().unwrap_or(0.0),
        };
        self.send(&serde_json::to_string(&step).expect("serialisable"))?;
        let replies = self
            .replies
            .as_ref()
            .ok_or("the controller is not running")?;
        let received = replies.recv_timeout(self.timeout);
        let line = match received {
            Ok(Ok(line)) => line,
            Ok(Err(e)) => {
                let why = format!("cannot read its reply: {e}");
                return Err(self.with_stderr(why, false));
            }
            Err(RecvTimeoutError::Timeout) => {
                let why = format!(
                    "no reply within {} s at minute {}",
                    self.timeout.as_secs_f64(),
                    obs.time_min
                );
                return Err(self.with_stderr(why, false));
            }
            Err(RecvTimeoutError::Disconnected) => {
                let why = format!("it exited before replying at minute {}", obs.time_min);
                return Err(self.with_stderr(why, true));
            }
        };
        let reply: Reply = serde_json::from_str(&line).map_err(|e| {
            format!(
                "its reply at minute {} is not {{\"insulin_u\": U, \"pramlintide_mcg\": mcg}}: \
                 {e}: `{}`",
                obs.time_min,
                line.chars().take(200).collect::<String>()
            )
        })?;
        for (name, v) in [
            ("insulin_u", reply.insulin_u),
            ("pramlintide_mcg", reply.pramlintide_mcg),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "its reply at minute {} has {name} = {v}: doses are finite and >= 0",
                    obs.time_min
                ));
            }
        }
        Ok(Command {
            insulin_u: reply.insulin_u,
            pramlintide_mcg: reply.pramlintide_mcg,
        })
    }
}

impl Controller for External {
    fn step(&mut self, obs: &Observation<'_>) -> Command {
        if self.failure.is_none() {
            match self.exchange(obs) {
                Ok(command) => return command,
                Err(why) => self.failure = Some(why),
            }
        }
        Command::default()
    }

    fn failure(&self) -> Option<String> {
        self.failure
            .as_ref()
            .map(|why| format!("external controller: {why}"))
    }
}

impl Drop for External {
    fn drop(&mut self) {
        // Closing its input asks a well-behaved child to end; a hung one is killed.
        self.stdin = None;
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}
