//! The child processes of a distributed run: each started in its own
//! process group and killed with us, watched through its status lines
//! (docs/protocol.md "Status lines"), blamed by what it said or how it
//! ended, and stopped whole.

use crate::LaunchError;
use railcosim_args::{Failure, FailureKind, Status};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Instant;

/// What the launcher heard from one node's status lines
/// (docs/protocol.md "Status lines").
#[derive(Default)]
pub struct Heard {
    /// The failure it reported, if it ended with one.
    pub failure: Option<Failure>,
    /// When the master said it resumed (the end of a restart's lost time).
    pub resumed_at: Option<Instant>,
}

/// Read the master's status lines: hand over the endpoint it reports
/// listening on (it listens on port 0: the kernel picks a free port, so no
/// one probes for one and races to bind it), drive our progress bar from
/// its progress, and keep what else it says. Its stderr is the user's.
pub fn watch_master(
    stdout: ChildStdout,
    mut bar: railcosim_args::Progress,
    on_progress: Option<crate::OnProgress>,
    heard: Arc<Mutex<Heard>>,
) -> mpsc::Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut tx = Some(tx);
        railcosim_args::read_status_lines("track-bridge-node", stdout, |st| match st {
            Status::Listening { endpoint, .. } => {
                if let Some(tx) = tx.take() {
                    let _ = tx.send(endpoint);
                }
            }
            Status::Progress { step, steps } => {
                if let Some(p) = &on_progress {
                    (p.0)(step, steps);
                }
                bar.update_to(step)
            }
            Status::Resumed { .. } => {
                if let Ok(mut h) = heard.lock() {
                    h.resumed_at = Some(Instant::now());
                }
            }
            Status::Failed { failure } => {
                if let Ok(mut h) = heard.lock() {
                    h.failure = Some(failure);
                }
            }
            Status::AwaitingRejoin { .. } | Status::Rejoined { .. } => {}
        });
        bar.finish();
    });
    rx
}

/// Keep the failure a node other than the master reports.
pub fn watch_node(name: String, stdout: ChildStdout, heard: Arc<Mutex<Heard>>) {
    std::thread::spawn(move || {
        railcosim_args::read_status_lines(&name, stdout, |st| {
            if let Status::Failed { failure } = st {
                if let Ok(mut h) = heard.lock() {
                    h.failure = Some(failure);
                }
            }
        });
    });
}

/// Node binary `name` in `dir`, or beside this executable.
pub fn node_binary(dir: Option<&Path>, name: &str) -> Result<PathBuf, LaunchError> {
    let dir = match dir {
        Some(d) => d.to_path_buf(),
        None => {
            let exe = std::env::current_exe()
                .map_err(|e| LaunchError::Failed(format!("locating railcosim: {e}")))?;
            exe.parent()
                .map(Path::to_path_buf)
                .ok_or_else(|| LaunchError::Failed(format!("no directory for {}", exe.display())))?
        }
    };
    let p = dir.join(name);
    if !p.exists() {
        return Err(LaunchError::Failed(format!(
            "{} not found beside railcosim (build the workspace: cargo build --release)",
            p.display()
        )));
    }
    Ok(p)
}

pub struct Node {
    pub name: String,
    pub child: Child,
    pub status: Option<std::process::ExitStatus>,
    /// What its status lines said (a `--vehicle-cmd` says nothing).
    pub heard: Arc<Mutex<Heard>>,
}

impl Node {
    /// The failure it reported itself (a status line), if it ended with one.
    pub fn reported(&self) -> Option<Failure> {
        self.status.filter(|s| !s.success())?;
        self.heard.lock().ok()?.failure.clone()
    }

    /// Why it failed: the failure it reported, else what its exit status
    /// tells (killed by a signal: it died; a code: it failed unexplained).
    pub fn failure(&self) -> Option<Failure> {
        let st = self.status.filter(|s| !s.success())?;
        self.reported().or_else(|| {
            use std::os::unix::process::ExitStatusExt;
            let kind = if st.signal().is_some() {
                FailureKind::Killed
            } else {
                FailureKind::Exited
            };
            Some(Failure::new(
                kind,
                &self.name,
                format_args!("exited with {}", describe(st)),
            ))
        })
    }
}

/// Kill every node's process group (a `--vehicle-cmd` shell's children
/// too) and reap the nodes.
pub fn stop_all(nodes: &mut [Node]) {
    for n in nodes.iter_mut() {
        // SAFETY: kill(2) on the group this child leads; no memory is touched.
        unsafe {
            libc::killpg(n.child.id() as libc::pid_t, libc::SIGKILL);
        }
        if n.status.is_none() {
            n.status = n.child.wait().ok();
        }
    }
}

/// A child in its own process group (a signal to ours does not reach it:
/// this process decides how the run stops), killed when this process dies.
pub fn own_group(c: &mut Command) -> &mut Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: getpid(2) has no preconditions.
    let parent = unsafe { libc::getpid() };
    c.process_group(0);
    // SAFETY: between fork and exec only async-signal-safe calls (prctl,
    // getppid); a parent that died before prctl is caught by getppid.
    unsafe {
        c.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            if libc::getppid() != parent {
                return Err(std::io::Error::other("railcosim exited"));
            }
            Ok(())
        });
    }
    c
}

pub fn describe(s: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("code {c}"),
        (None, Some(sig)) => format!("signal {sig}"),
        _ => "an unknown status".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A node that has ended as `script` ends.
    fn ended(script: &str) -> Node {
        let mut child = Command::new("sh").arg("-c").arg(script).spawn().unwrap();
        let status = Some(child.wait().unwrap());
        Node {
            name: "vehicle-node (cars 1-10)".into(),
            child,
            status,
            heard: Default::default(),
        }
    }

    /// What a node said decides; else its exit status: a signal is a death
    /// (restartable), a code an unexplained failure (not).
    #[test]
    fn a_node_is_blamed_by_what_it_said_else_by_how_it_ended() {
        assert!(ended("exit 0").failure().is_none());
        let f = ended("exit 3").failure().unwrap();
        assert_eq!(f.kind, FailureKind::Exited);
        assert!(!f.kind.restartable());
        assert_eq!(
            (f.node.as_str(), f.message.as_str()),
            ("vehicle-node (cars 1-10)", "exited with code 3")
        );
        let f = ended("kill -9 $$").failure().unwrap();
        assert_eq!(f.kind, FailureKind::Killed);
        assert!(f.kind.restartable());
        let n = ended("exit 1");
        n.heard.lock().unwrap().failure = Some(Failure {
            kind: FailureKind::Model,
            node: "vehicle-node".into(),
            participant: None,
            step: Some(9),
            message: "diverged".into(),
        });
        let f = n.failure().unwrap();
        assert_eq!((f.kind, f.step), (FailureKind::Model, Some(9)));
        assert!(n.reported().is_some());
    }

    /// A status line stream as a launcher reads it: each line in order, a
    /// bad one skipped, an over-long one ends the reading.
    #[test]
    fn status_lines_are_read_in_order_and_bad_ones_skipped() {
        let progress = |step| Status::Progress { step, steps: 9 }.to_line();
        let long = "x".repeat(railcosim_msgs::node_to_launcher::MAX_STATUS_LINE_BYTES + 10);
        let text = format!(
            "{}\nnot json\n{}\n{long}\n{}\n",
            progress(1),
            progress(2),
            progress(3)
        );
        let mut seen = Vec::new();
        railcosim_args::read_status_lines("test", text.as_bytes(), |s| seen.push(s));
        assert_eq!(
            seen,
            vec![
                Status::Progress { step: 1, steps: 9 },
                Status::Progress { step: 2, steps: 9 }
            ]
        );
    }
}
