//! Helpers shared by the process-level tests.
#![allow(dead_code)]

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
