//! A controller in another process, in any language (`controller = "external"`): one child
//! per (arm, patient), started in the scenario file's directory, and one JSON line per
//! control period each way on its standard input and output, the messages of
//! [`protocol`] (docs/external_controllers.md). A child that cannot start, exits,
//! answers late or answers garbage fails its patient (a failed row with the reason), never
//! the run.

use super::{Command, Controller, Observation, PramlintidePlan, protocol};
use crate::cohort::VirtualPatient;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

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
        self.send(&protocol::reset_message(patient, plan))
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
            // A child that closed its pipes but lingers would block the wait: it has failed
            // either way, so it is stopped first.
            if let Some(child) = self.child.as_mut() {
                let _ = child.kill();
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
        self.send(&protocol::step_message(obs))?;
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
        protocol::checked_command(reply.insulin_u, reply.pramlintide_mcg, obs.time_min)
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
