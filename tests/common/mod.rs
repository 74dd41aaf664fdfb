//! Helpers shared by the process-level tests.
#![allow(dead_code)]

pub mod fmi;
pub mod netns;

use std::path::PathBuf;

/// One car on a short crossing: the front axle 5 m before the bridge, the
/// last 5 m past it (~1800 steps at 300 km/h).
pub const ONE_CAR: [&str; 6] = [
    "--cars",
    "1",
    "--set",
    "run.approach_m=5",
    "--set",
    "run.settling_m=5",
];

/// Short ends on class-6 track: the front axle 5 m before the bridge, the
/// last 5 m past it; the ride is felt.
pub const SHORT_ENDS: [&str; 6] = [
    "--set",
    "run.approach_m=5",
    "--set",
    "run.settling_m=5",
    "--track-class",
    "6",
];

/// The same on class-6 track: quick, and the ride is felt.
pub fn one_car_class6() -> Vec<&'static str> {
    ONE_CAR.into_iter().chain(["--track-class", "6"]).collect()
}

/// A fresh scratch directory for one test (this test process's pid keeps
/// parallel test binaries apart).
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("railcosim-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The repository's root (examples/, tests/python/).
pub fn repo() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The Python with the PyPI clients (RAILCOSIM_PYTHON, default python3).
pub fn python() -> String {
    std::env::var("RAILCOSIM_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// A process's output as text.
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A command for one of our binaries, run from a scratch directory: runs
/// write their logs to ./logs, which must not land in the source tree.
pub fn cmd(bin: impl AsRef<std::ffi::OsStr>) -> std::process::Command {
    let d = std::env::temp_dir().join("railcosim-test-cwd");
    std::fs::create_dir_all(&d).unwrap();
    let mut c = std::process::Command::new(bin);
    c.current_dir(d);
    c
}

/// Processes whose command line contains `needle` (from /proc), not this one.
pub fn pids_with(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        if let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() {
            if let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) {
                let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
                if cmd.contains(needle) && pid != std::process::id() {
                    out.push(pid);
                }
            }
        }
    }
    out
}

/// Wait until every process in `pids` has exited (not only our children:
/// a pidfd becomes readable when its process ends); false if one is still
/// there at `timeout`.
pub fn wait_exited(pids: &[u32], timeout: std::time::Duration) -> bool {
    let t0 = std::time::Instant::now();
    for &pid in pids {
        // SAFETY: pidfd_open(2) takes a pid and flags and returns a new fd.
        let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid as libc::pid_t, 0) };
        if fd < 0 {
            continue; // already gone (ESRCH)
        }
        let mut p = libc::pollfd {
            fd: fd as libc::c_int,
            events: libc::POLLIN,
            revents: 0,
        };
        let left = timeout.saturating_sub(t0.elapsed()).as_millis() as libc::c_int;
        // SAFETY: one pollfd we own; the fd is closed right after.
        let ready = unsafe { libc::poll(&mut p, 1, left) };
        unsafe { libc::close(fd as libc::c_int) };
        if ready <= 0 {
            return false;
        }
    }
    true
}

/// A child process whose stderr is read line by line as it comes, so a test
/// can wait for an event it reports (the port it listens on, a step
/// reached) instead of for time. Killed when dropped.
pub struct Proc {
    pub child: std::process::Child,
    lines: std::sync::mpsc::Receiver<String>,
    err: std::sync::Arc<std::sync::Mutex<String>>,
    out: std::sync::Arc<std::sync::Mutex<String>>,
    out_reader: Option<std::thread::JoinHandle<()>>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl Proc {
    pub fn spawn(mut cmd: std::process::Command) -> Proc {
        use std::io::BufRead;
        let mut child = cmd
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        // Stdout is drained as it comes (a full pipe would block the child).
        let stdout = child.stdout.take().unwrap();
        let out = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        let o2 = out.clone();
        let out_reader = std::thread::spawn(move || {
            use std::io::Read;
            let mut s = String::new();
            let _ = std::io::BufReader::new(stdout).read_to_string(&mut s);
            o2.lock().unwrap().push_str(&s);
        });
        let (tx, lines) = std::sync::mpsc::channel();
        let err = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        let e2 = err.clone();
        let reader = std::thread::spawn(move || {
            for line in std::io::BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                e2.lock().unwrap().push_str(&format!("{line}\n"));
                let _ = tx.send(line);
            }
        });
        Proc {
            child,
            lines,
            err,
            out,
            out_reader: Some(out_reader),
            reader: Some(reader),
        }
    }

    /// Wait until a stderr line satisfies `pred` and return it; fail the
    /// test naming `what` if the process ends or `timeout` passes first.
    pub fn wait_line(
        &self,
        what: &str,
        timeout: std::time::Duration,
        pred: impl Fn(&str) -> bool,
    ) -> String {
        let t0 = std::time::Instant::now();
        loop {
            let left = timeout.saturating_sub(t0.elapsed());
            match self.lines.recv_timeout(left) {
                Ok(l) if pred(&l) => return l,
                Ok(_) => {}
                Err(_) => panic!(
                    "no {what} within {timeout:?}; stderr so far:\n{}",
                    self.err.lock().unwrap()
                ),
            }
        }
    }

    /// The endpoint a node started with `--listen tcp/127.0.0.1:0` got.
    pub fn endpoint(&self) -> String {
        let l = self.wait_line(
            "listening endpoint",
            std::time::Duration::from_secs(30),
            |l| l.contains(": listening on "),
        );
        l.rsplit(' ').next().unwrap().to_string()
    }

    /// Wait for the process to end: its status and all it wrote on stderr.
    pub fn finish(self) -> (std::process::ExitStatus, String) {
        let (st, err, _) = self.finish_with_stdout();
        (st, err)
    }

    /// As [`Proc::finish`], with all it wrote on stdout.
    pub fn finish_with_stdout(mut self) -> (std::process::ExitStatus, String, String) {
        let st = self.child.wait().unwrap();
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        if let Some(r) = self.out_reader.take() {
            let _ = r.join();
        }
        let out = self.out.lock().unwrap().clone();
        let e = self.err.lock().unwrap().clone();
        (st, e, out)
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
