//! Sweeps on a cluster, end to end: a private single-node Slurm
//! (launch-scripts/slurm-local.sh: Debian's slurmctld, slurmd and munge,
//! every file and port its own) runs `railcosim sweep --slurm N` as a job
//! array and a dependent merge job. The merged CSV equals the same sweep run
//! here, row for row; a failed array is reported task by task with its log,
//! and submitting the same sweep again resumes the shards and finishes it.

mod common;
use common::{repo, text, tmp};

use std::path::{Path, PathBuf};
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_railcosim");

/// A running private cluster; stopped (and waited for) on drop.
struct Cluster {
    dir: PathBuf,
    conf: String,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        let script = repo().join("launch-scripts/slurm-local.sh");
        let o = std::process::Command::new(&script)
            .arg("start")
            .arg(dir)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "starting a local Slurm failed (needs root and `apt-get install slurmctld slurmd slurm-client munge`; .ci/run installs them): {}{}",
            text(&o.stdout),
            text(&o.stderr)
        );
        let out = text(&o.stdout);
        let conf = out
            .lines()
            .find_map(|l| l.strip_prefix("export SLURM_CONF="))
            .expect("the script prints SLURM_CONF")
            .to_string();
        Cluster {
            dir: dir.to_path_buf(),
            conf,
        }
    }

    fn railcosim(&self, args: &[&str]) -> std::process::Output {
        common::cmd(BIN)
            .args(args)
            .env("SLURM_CONF", &self.conf)
            .output()
            .unwrap()
    }

    /// The sweep's `status --json`.
    fn status(&self, out: &str) -> serde_json::Value {
        let o = self.railcosim(&["sweep", "status", out, "--json"]);
        serde_json::from_slice(&o.stdout)
            .unwrap_or_else(|e| panic!("sweep status: {e}: {}", text(&o.stderr)))
    }

    /// Block until Slurm reports job `job` (every task of an array) ended,
    /// however it ended: a job of our own that depends on it (afterany),
    /// submitted with `sbatch --wait`, returns when the scheduler runs it.
    fn wait_for_job(&self, job: &str, what: &str, timeout: Duration) {
        let o = std::process::Command::new("timeout")
            .arg(timeout.as_secs().to_string())
            .args([
                "sbatch",
                "--wait",
                "--quiet",
                "--output=/dev/null",
                "--wrap=true",
            ])
            .arg(format!("--dependency=afterany:{job}"))
            .env("SLURM_CONF", &self.conf)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{what} (job {job}) did not end within {timeout:?}: {}",
            text(&o.stderr)
        );
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = std::process::Command::new(repo().join("launch-scripts/slurm-local.sh"))
            .arg("stop")
            .arg(&self.dir)
            .status();
    }
}

/// The sweep: one car on a short crossing, 2 speeds × 2 classes.
fn sweep_args() -> Vec<&'static str> {
    let mut a = vec!["sweep"];
    a.extend(common::ONE_CAR);
    a.extend([
        "--vary",
        "speed_kmh=200,300",
        "--vary",
        "track_class=5,6",
        "--quiet",
    ]);
    a
}

/// A CSV's header and rows without the wall-time column (the only one a
/// machine's load may change).
fn rows(path: &str) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let wall = header.iter().position(|h| h == "wall_time_s").unwrap();
    let keep = |v: Vec<String>| -> Vec<String> {
        v.into_iter()
            .enumerate()
            .filter(|(i, _)| *i != wall)
            .map(|(_, x)| x)
            .collect()
    };
    let mut out = vec![keep(header)];
    for rec in r.records() {
        out.push(keep(rec.unwrap().iter().map(String::from).collect()));
    }
    out
}

#[test]
fn a_sweep_on_slurm_equals_the_sweep_run_here_and_a_failed_array_resumes() {
    let dir = tmp("slurm");
    let cluster = Cluster::start(&dir.join("cluster"));
    let out = dir.join("sweep.csv").to_string_lossy().into_owned();

    // First with a binary the nodes do not have: every task fails, and the
    // status names each and shows its log.
    let mut args = sweep_args();
    args.extend([
        "--out",
        &out,
        "--slurm",
        "2",
        "--slurm-binary",
        "/nonexistent/railcosim",
    ]);
    let o = cluster.railcosim(&args);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("submitted job array"),
        "{}",
        text(&o.stdout)
    );
    let array = cluster.status(&out)["array_job"]
        .as_str()
        .unwrap()
        .to_string();
    cluster.wait_for_job(&array, "the failing array", Duration::from_secs(300));
    let st = cluster.status(&out);
    assert_eq!(st["state"], "failed", "{st}");
    for t in st["tasks"].as_array().unwrap() {
        assert_eq!(t["state"], "failed", "{st}");
        assert!(
            t["log_tail"]
                .as_str()
                .unwrap_or("")
                .contains("/nonexistent/railcosim"),
            "{st}"
        );
    }
    let o = cluster.railcosim(&["sweep", "status", &out]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stdout));
    assert!(
        text(&o.stdout).contains("task 2: failed"),
        "{}",
        text(&o.stdout)
    );

    // The same sweep again, with this binary: the array runs, the merge
    // follows it, every run is in the CSV.
    let mut args = sweep_args();
    args.extend(["--out", &out, "--slurm", "2"]);
    let o = cluster.railcosim(&args);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let merge = cluster.status(&out)["merge_job"]
        .as_str()
        .unwrap()
        .to_string();
    cluster.wait_for_job(
        &merge,
        "the merge after the array",
        Duration::from_secs(600),
    );
    let st = cluster.status(&out);
    assert_eq!(st["state"], "merged", "{st}");
    assert_eq!(st["complete"], true, "{st}");
    assert_eq!(st["done"], 4, "{st}");
    let o = cluster.railcosim(&["sweep", "status", &out]);
    assert!(o.status.success(), "{}", text(&o.stdout));

    // The same sweep here, on this machine's cores: the same rows.
    let local = dir.join("local.csv").to_string_lossy().into_owned();
    let mut args = sweep_args();
    args.extend(["--out", &local]);
    let o = common::cmd(BIN).args(&args).output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let (a, b) = (rows(&out), rows(&local));
    assert_eq!(a.len(), 5, "a header and 4 runs: {a:?}");
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(
            x, y,
            "row {k} of the Slurm sweep differs from the local one"
        );
    }
    assert_eq!(a.len(), b.len());

    // A study over three seeds as arrays (each shard a mix of points and
    // seeds), then the job that draws: its figure CSV, medians and bands,
    // equals the study run here.
    let st_dir = dir.join("study").to_string_lossy().into_owned();
    let o = cluster.railcosim(&[
        "study", "fig17", "--quick", "--seeds", "3", "--out", &st_dir, "--slurm", "2",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let said = text(&o.stdout);
    let job = said
        .split("; job ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .unwrap_or_else(|| panic!("no draw job in: {said}"))
        .to_string();
    cluster.wait_for_job(&job, "the study's draw job", Duration::from_secs(600));
    let log = std::fs::read_to_string(dir.join("study/study.log")).unwrap_or_default();
    assert!(
        log.contains("conclusions.json"),
        "the draw job's log: {log}"
    );
    let here = dir.join("study-here").to_string_lossy().into_owned();
    let o = common::cmd(BIN)
        .args([
            "study", "fig17", "--quick", "--seeds", "3", "--quiet", "--out", &here,
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let slurm_csv = std::fs::read_to_string(dir.join("study/fig17.csv")).unwrap();
    assert_eq!(
        slurm_csv,
        std::fs::read_to_string(dir.join("study-here/fig17.csv")).unwrap(),
        "fig17.csv from Slurm differs from the one made here"
    );
    assert!(
        slurm_csv.lines().skip(1).all(|l| l.ends_with(",3")),
        "every point over three seeds: {slurm_csv}"
    );
}

#[test]
fn a_dry_run_writes_the_scripts_and_submits_nothing() {
    let dir = tmp("slurm-dry");
    let out = dir.join("s.csv").to_string_lossy().into_owned();
    let mut args = sweep_args();
    args.extend([
        "--out",
        &out,
        "--slurm",
        "3",
        "--slurm-dry-run",
        "--slurm-sbatch=--partition=short",
    ]);
    let o = common::cmd(BIN).args(&args).output().unwrap();
    assert!(o.status.success(), "{}", text(&o.stderr));
    let d = dir.join("s.csv.slurm");
    let task = std::fs::read_to_string(d.join("sweep.sh")).unwrap();
    assert!(task.contains("#SBATCH --array=1-3"), "{task}");
    assert!(task.contains("#SBATCH --cpus-per-task=1"), "{task}");
    assert!(task.contains("--shard $i/3 --jobs 1"), "{task}");
    let merge = std::fs::read_to_string(d.join("merge.sh")).unwrap();
    assert!(merge.contains("sweep merge"), "{merge}");
    let st = common::cmd(BIN)
        .args(["sweep", "status", &out, "--json"])
        .output()
        .unwrap();
    let st: serde_json::Value = serde_json::from_slice(&st.stdout).unwrap();
    assert_eq!(st["state"], "not submitted", "{st}");
    // More tasks than runs is refused before anything is written.
    let mut args = sweep_args();
    let other = dir.join("t.csv").to_string_lossy().into_owned();
    args.extend(["--out", &other, "--slurm", "5", "--slurm-dry-run"]);
    let o = common::cmd(BIN).args(&args).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("the sweep has 4 runs"),
        "{}",
        text(&o.stderr)
    );
}
