//! An external controller's process group, and its end however trial ends (Linux and other
//! Unix systems; docs/external_controllers.md, "Limits").
//!
//! Each child is started as the leader of a new process group, so that it and everything it
//! starts (grandchildren that do not leave the group) can be killed at once. When trial
//! ends normally, each patient's end kills its group ([`kill`]). When trial is killed
//! (`kill -9`, the out-of-memory killer), nothing in trial runs any more; for that case
//! every group holds a *guardian*: a process forked from the child just before it executes
//! the program, which holds only the read end of one pipe whose write end only trial holds
//! (the "lifeline"). The kernel closes that write end when trial dies; the guardian's read
//! then returns and it kills its group. A parent-death signal would reach the child only,
//! not what the child started; the pipe reaches every guardian at once. The guardian itself
//! takes a parent-death signal from the child, so that a program that fails to start (or
//! ends) takes its guardian with it.
//!
//! The guardian runs between `fork` and `exec` of a multithreaded program, so it calls only
//! async-signal-safe functions (dup2, close, read, kill, _exit): the reason this module is
//! one of the two places in the crate with `unsafe` code (the other: the SIMD lanes).

use std::os::fd::{AsRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command};
use std::sync::OnceLock;

/// The lifeline: (read end, write end), both close-on-exec; created once, never closed.
fn lifeline() -> Option<&'static (OwnedFd, OwnedFd)> {
    static LIFELINE: OnceLock<Option<(OwnedFd, OwnedFd)>> = OnceLock::new();
    LIFELINE
        .get_or_init(|| {
            let mut fds = [0 as libc::c_int; 2];
            // SAFETY: pipe2 writes two descriptors into the array it is given.
            let made = unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) };
            if made != 0 {
                return None;
            }
            use std::os::fd::FromRawFd;
            // SAFETY: both descriptors were just created and are owned by nobody else.
            Some(unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) })
        })
        .as_ref()
}

/// Makes `command` start its child as the leader of a new process group, with a guardian
/// that kills the group when trial dies. Without a lifeline (no pipe could be made) the
/// group is still made and killed at each patient's end.
pub(crate) fn in_own_group(command: &mut Command) {
    command.process_group(0);
    let Some((read, _write)) = lifeline() else {
        return;
    };
    let read_fd = read.as_raw_fd();
    // SAFETY: the closure runs in the child between fork and exec and calls only
    // async-signal-safe functions; it allocates nothing and takes no lock.
    unsafe {
        command.pre_exec(move || {
            let child = libc::getpid();
            let pid = libc::fork();
            if pid < 0 {
                return Err(std::io::Error::last_os_error());
            }
            if pid == 0 {
                guard(read_fd, child);
            }
            Ok(())
        });
    }
}

/// The guardian: keeps only the lifeline's read end (as descriptor 0), waits for its end
/// (trial has died, or its pipe is gone), then kills its process group. It dies with the
/// child it was forked from (a parent-death signal): a program that could not be started
/// leaves no guardian behind, and once the child has ended trial kills the group itself.
fn guard(read_fd: libc::c_int, child: libc::pid_t) -> ! {
    // SAFETY: plain system calls on descriptors of this process; none can fail in a way
    // that leaves memory unsafe, and the process ends with _exit.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
        // The child may have ended (its exec failed) before the signal was asked for.
        if libc::getppid() != child {
            libc::_exit(0);
        }
        if libc::dup2(read_fd, 0) < 0 {
            libc::_exit(1);
        }
        // Every other descriptor (the controller's pipes above all) is closed, so that the
        // guardian never keeps trial waiting on the child's output.
        let max = libc::sysconf(libc::_SC_OPEN_MAX);
        let max = if max <= 0 { 4096 } else { max.min(65536) } as libc::c_int;
        if libc::syscall(libc::SYS_close_range, 1u32, u32::MAX, 0u32) != 0 {
            for fd in 1..max {
                libc::close(fd);
            }
        }
        let mut byte = 0u8;
        loop {
            let n = libc::read(0, (&raw mut byte).cast(), 1);
            if n > 0 {
                continue;
            }
            if n < 0 && *libc::__errno_location() == libc::EINTR {
                continue;
            }
            break;
        }
        libc::kill(-libc::getpgrp(), libc::SIGKILL);
        libc::_exit(0)
    }
}

/// Kills the process group `child` leads (the child itself included).
pub fn kill(child: &Child) {
    let Ok(pgid) = libc::pid_t::try_from(child.id()) else {
        return;
    };
    // SAFETY: a signal to a process group this program created; the group cannot have been
    // reused while its guardian (or the unreaped child) is in it.
    unsafe {
        libc::kill(-pgid, libc::SIGKILL);
    }
}
