//! A controller in another process, in any language (`controller = "external"`): one child
//! per (arm, patient), started in the scenario file's directory, and one JSON line per
//! control period each way on its standard input and output, the messages of
//! [`protocol`] (docs/external_controllers.md). A child that cannot start, exits,
//! answers late or answers garbage fails its patient (a failed row with the reason), never
//! the run.
//!
//! Nothing a child does can hang or exhaust the run (docs/external_controllers.md, "Limits"):
//! - each child leads its own process group, and the group is killed on every end of its
//!   patient (done, failed, timed out); a guardian process in the group kills it when trial
//!   itself dies, however it dies ([`child_group`]);
//! - messages are written by a thread of their own, so a child that never reads costs the
//!   step `timeout_s`, not the run;
//! - replies are read a bounded line at a time into a bounded queue ([`MAX_REPLY_LINE_BYTES`],
//!   [`REPLY_QUEUE_LINES`]);
//! - the reader of its standard error is never waited on for more than [`STDERR_WAIT`].

#[allow(unsafe_code)] // async-signal-safe calls between fork and exec: the module says why
mod child_group;

use super::{Command, Controller, Observation, PramlintidePlan, protocol};
use crate::cohort::VirtualPatient;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, SyncSender, channel, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The end of the child's standard error kept for a failure's message, bytes.
const STDERR_TAIL: usize = 2000;

/// The longest reply line read, bytes; a longer line fails the patient.
pub(crate) const MAX_REPLY_LINE_BYTES: usize = 64 * 1024;

/// Reply lines read ahead of the loop; a child that writes more waits (its pipe fills).
pub(crate) const REPLY_QUEUE_LINES: usize = 16;

/// How long a failure's message waits for the rest of the child's standard error once its
/// process group is killed.
pub(crate) const STDERR_WAIT: Duration = Duration::from_millis(300);

/// How an external arm's controller is started.
#[derive(Clone, Debug, PartialEq)]
pub struct ExternalSettings {
    /// The program and its arguments.
    pub command: Vec<String>,
    /// Where it runs: the scenario file's directory.
    pub dir: PathBuf,
    /// The longest wait for one period's exchange (writing the message, reading the reply),
    /// seconds.
    pub timeout_s: f64,
}

/// The default of `timeout_s`, seconds: far above a controller's step, short enough that a
/// hung child fails its patient soon.
pub(crate) const DEFAULT_TIMEOUT_S: f64 = 10.0;

/// The running child, or why it failed.
pub(crate) struct External {
    child: Option<Child>,
    /// Messages to the writer thread; dropping it closes the child's standard input.
    outbox: Option<Sender<String>>,
    /// One acknowledgement per message written (or why it could not be).
    written: Option<Receiver<Result<(), String>>>,
    /// Messages sent whose acknowledgement has not been received.
    unacknowledged: usize,
    replies: Option<Receiver<Result<String, String>>>,
    stderr: Arc<Mutex<String>>,
    /// Closed (disconnected) when the reader of the child's standard error has finished.
    stderr_done: Option<Receiver<()>>,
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
            outbox: None,
            written: None,
            unacknowledged: 0,
            replies: None,
            stderr: Arc::new(Mutex::new(String::new())),
            stderr_done: None,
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
        let mut command = std::process::Command::new(program);
        command
            .args(args)
            .current_dir(&settings.dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        child_group::in_own_group(&mut command);
        let mut child = command
            .spawn()
            .map_err(|e| format!("cannot start `{}`: {e}", settings.command.join(" ")))?;
        self.replies = Some(read_replies(child.stdout.take().expect("piped")));
        let (outbox, written) = write_messages(child.stdin.take().expect("piped"));
        self.outbox = Some(outbox);
        self.written = Some(written);
        let mut stderr = child.stderr.take().expect("piped");
        let tail = Arc::clone(&self.stderr);
        let (finished, stderr_done) = channel::<()>();
        self.stderr_done = Some(stderr_done);
        std::thread::spawn(move || {
            let _finished = finished;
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
        });
        self.child = Some(child);
        self.send(protocol::reset_message(patient, plan))
    }

    /// Queues a message for the writer thread (written in the background; [`Self::exchange`]
    /// waits for it under the period's deadline).
    fn send(&mut self, message: String) -> Result<(), String> {
        let outbox = self
            .outbox
            .as_ref()
            .ok_or("the controller is not running")?;
        if outbox.send(message).is_err() {
            let why = "cannot write to the controller: its input is closed".to_string();
            return Err(self.with_stderr(why, true));
        }
        self.unacknowledged += 1;
        Ok(())
    }

    /// Kills the child's process group (the child, and whatever it started that stayed in
    /// its group) and reaps the child.
    fn stop(&mut self) {
        self.outbox = None;
        if let Some(mut child) = self.child.take() {
            child_group::kill(&child);
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// `why`, with the end of the child's standard error (on one line) when it wrote any;
    /// `ended`: the child is gone, so it is stopped and its standard error read to its end
    /// first, for at most [`STDERR_WAIT`] (a process outside its group may hold it open).
    fn with_stderr(&mut self, why: String, ended: bool) -> String {
        if ended {
            self.stop();
            if let Some(done) = self.stderr_done.take() {
                let _ = done.recv_timeout(STDERR_WAIT);
            }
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
        let tail: Vec<String> = tail[start..]
            .lines()
            .map(|l| crate::error::printable(l.trim_end()))
            .collect();
        format!("{why}; its standard error ended with: {}", tail.join(" | "))
    }

    fn exchange(&mut self, obs: &Observation<'_>) -> Result<Command, String> {
        let deadline = Instant::now() + self.timeout;
        self.send(protocol::step_message(obs))?;
        let late = |what: &str, timeout: Duration| {
            format!(
                "{what} within {} s at minute {}",
                timeout.as_secs_f64(),
                obs.time_min
            )
        };
        while self.unacknowledged > 0 {
            let written = self
                .written
                .as_ref()
                .ok_or("the controller is not running")?;
            let left = deadline.saturating_duration_since(Instant::now());
            match written.recv_timeout(left) {
                Ok(Ok(())) => self.unacknowledged -= 1,
                Ok(Err(e)) => {
                    let why = format!(
                        "cannot write to the controller at minute {}: {e}",
                        obs.time_min
                    );
                    return Err(self.with_stderr(why, true));
                }
                Err(RecvTimeoutError::Timeout) => {
                    let why = late("it did not read its input", self.timeout);
                    return Err(self.with_stderr(why, true));
                }
                Err(RecvTimeoutError::Disconnected) => {
                    let why = format!("cannot write to the controller at minute {}", obs.time_min);
                    return Err(self.with_stderr(why, true));
                }
            }
        }
        let replies = self
            .replies
            .as_ref()
            .ok_or("the controller is not running")?;
        let received = replies.recv_timeout(deadline.saturating_duration_since(Instant::now()));
        let line = match received {
            Ok(Ok(line)) => line,
            Ok(Err(e)) => {
                let why = format!("at minute {}: {e}", obs.time_min);
                return Err(self.with_stderr(why, true));
            }
            Err(RecvTimeoutError::Timeout) => {
                let why = late("no reply", self.timeout);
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
                crate::error::quoted(&line)
            )
        })?;
        protocol::checked_command(reply.insulin_u, reply.pramlintide_mcg, obs.time_min)
    }
}

/// The thread that writes the messages to the child's standard input, acknowledging each.
fn write_messages(mut stdin: ChildStdin) -> (Sender<String>, Receiver<Result<(), String>>) {
    let (outbox, messages) = channel::<String>();
    let (ack, written) = channel();
    std::thread::spawn(move || {
        for message in messages {
            let result = writeln!(stdin, "{message}")
                .and_then(|()| stdin.flush())
                .map_err(|e| e.to_string());
            let failed = result.is_err();
            if ack.send(result).is_err() || failed {
                break;
            }
        }
    });
    (outbox, written)
}

/// The thread that reads the child's reply lines, each at most [`MAX_REPLY_LINE_BYTES`],
/// into a queue of [`REPLY_QUEUE_LINES`]; it ends at the child's end of output, at a read
/// error, at an over-long line, or when nobody listens any more.
fn read_replies(stdout: ChildStdout) -> Receiver<Result<String, String>> {
    let (send, receive): (SyncSender<Result<String, String>>, _) = sync_channel(REPLY_QUEUE_LINES);
    std::thread::spawn(move || {
        let mut reader = BufReader::new(stdout);
        let mut line = Vec::new();
        loop {
            line.clear();
            let limit = MAX_REPLY_LINE_BYTES as u64 + 1;
            let read = (&mut reader).take(limit).read_until(b'\n', &mut line);
            let item = match read {
                Ok(0) => break,
                Err(e) => Err(format!("cannot read its reply: {e}")),
                Ok(_) if line.last() != Some(&b'\n') && line.len() > MAX_REPLY_LINE_BYTES => Err(
                    format!("its reply line is longer than {MAX_REPLY_LINE_BYTES} bytes"),
                ),
                Ok(_) => {
                    let text = line.strip_suffix(b"\n").unwrap_or(&line);
                    let text = text.strip_suffix(b"\r").unwrap_or(text);
                    Ok(String::from_utf8_lossy(text).into_owned())
                }
            };
            let last = item.is_err();
            if send.send(item).is_err() || last {
                break;
            }
        }
    });
    receive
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
        // The patient is over: the child and its group end here, whether or not they would
        // end at the close of their input.
        self.stop();
    }
}
