//! A sweep on a cluster: a Slurm job array whose task I runs
//! `railcosim sweep … --shard I/N` into its own CSV, and a job that depends
//! on the whole array and merges the shards into the sweep's CSV. Everything
//! lives in `OUT.slurm/` beside the CSV: the two scripts, `plan.json` (what
//! was submitted), one log, one CSV and one exit-code file per task. A task
//! that is submitted again resumes its shard (the sweep's own resume), so a
//! failed or cancelled array is finished by submitting the same sweep again.

use crate::grid::{self, Table};
use crate::sweep::{self, SweepSpec};
use crate::{io, StudyError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;

/// How the array is made.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// Array tasks (shards); each gets one core.
    pub tasks: usize,
    /// The railcosim binary the tasks run: on a cluster, a path every node
    /// sees (a shared filesystem).
    pub binary: PathBuf,
    /// More `sbatch` options for both jobs (e.g. `--partition=short`).
    pub sbatch_args: Vec<String>,
    /// Write the scripts, do not submit.
    pub dry_run: bool,
}

/// What was submitted (`OUT.slurm/plan.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SlurmPlan {
    pub out: String,
    pub tasks: usize,
    pub binary: String,
    pub scenario_file: Option<String>,
    pub overrides: Vec<String>,
    pub vary: Vec<String>,
    /// Job ids (none for a dry run).
    pub array_job: Option<String>,
    pub merge_job: Option<String>,
}

/// The directory of a sweep's array: `OUT.slurm`.
pub fn dir_of(out: &str) -> PathBuf {
    PathBuf::from(format!("{out}.slurm"))
}

fn shard_csv(dir: &Path, i: usize) -> PathBuf {
    dir.join(format!("shard-{i}.csv"))
}

/// One word for `sh`, quoted.
fn sh(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn absolute(p: &str) -> Result<String, StudyError> {
    std::path::absolute(p)
        .map(|p| p.to_string_lossy().into_owned())
        .map_err(|e| io(p, e))
}

/// Write the scripts of sweep `a` into `OUT.slurm/` and, unless a dry run,
/// submit them; returns the plan (with the job ids).
pub fn submit(a: &SweepSpec, out: &str, o: &SlurmOptions) -> Result<SlurmPlan, StudyError> {
    if o.tasks == 0 {
        return Err(StudyError::Input(
            "--slurm 0: give at least one task".into(),
        ));
    }
    // The grid is planned here, so that a bad axis fails now, not on the cluster.
    let points = sweep::plan(a)?.points.len();
    if o.tasks > points {
        return Err(StudyError::Input(format!(
            "--slurm {}: the sweep has {points} runs; use at most that many tasks",
            o.tasks
        )));
    }
    let out = absolute(out)?;
    let dir = dir_of(&out);
    std::fs::create_dir_all(&dir).map_err(|e| io(dir.display(), e))?;
    let mut plan = SlurmPlan {
        out: out.clone(),
        tasks: o.tasks,
        binary: o.binary.to_string_lossy().into_owned(),
        scenario_file: a.scenario_file.as_deref().map(absolute).transpose()?,
        overrides: a.overrides.clone(),
        vary: a.vary.clone(),
        array_job: None,
        merge_job: None,
    };
    // Task I: its shard, one core, its own CSV, log and exit code.
    let mut args = vec![sh(&plan.binary), "sweep".into()];
    if let Some(f) = &plan.scenario_file {
        args.extend(["--scenario".into(), sh(f)]);
    }
    for s in &plan.overrides {
        args.extend(["--set".into(), sh(s)]);
    }
    for v in &plan.vary {
        args.extend(["--vary".into(), sh(v)]);
    }
    let d = dir.to_string_lossy().into_owned();
    let n = o.tasks;
    let task = format!(
        "#!/bin/sh\n\
         # railcosim sweep, task I of {n}: shard I/{n} of the sweep into {d}/shard-I.csv.\n\
         #SBATCH --job-name=railcosim-sweep\n\
         #SBATCH --array=1-{n}\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --output={d}/task-%a.log\n\
         i=$SLURM_ARRAY_TASK_ID\n\
         rm -f {dq}/task-$i.exit\n\
         {cmd} --shard $i/{n} --jobs 1 --quiet --out {dq}/shard-$i.csv\n\
         code=$?\n\
         echo $code > {dq}/task-$i.exit\n\
         exit $code\n",
        dq = sh(&d),
        cmd = args.join(" "),
    );
    let shards: Vec<String> = (1..=n)
        .map(|i| sh(&shard_csv(&dir, i).to_string_lossy()))
        .collect();
    let merge = format!(
        "#!/bin/sh\n\
         # railcosim sweep: merge the {n} shards into {out} (after every task succeeded).\n\
         #SBATCH --job-name=railcosim-merge\n\
         #SBATCH --ntasks=1\n\
         #SBATCH --cpus-per-task=1\n\
         #SBATCH --output={d}/merge.log\n\
         {bin} sweep merge {shards} --out {o}\n\
         code=$?\n\
         echo $code > {dq}/merge.exit\n\
         exit $code\n",
        bin = sh(&plan.binary),
        shards = shards.join(" "),
        o = sh(&out),
        dq = sh(&d),
    );
    let write = |name: &str, text: &str| -> Result<PathBuf, StudyError> {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| io(p.display(), e))?;
        Ok(p)
    };
    let task_sh = write("sweep.sh", &task)?;
    let merge_sh = write("merge.sh", &merge)?;
    // An earlier submission of this sweep, if any.
    let earlier = read_plan(&dir).ok();
    // Exit codes of an earlier submission are not this one's.
    let _ = std::fs::remove_file(dir.join("merge.exit"));
    let old_tasks = earlier.as_ref().map(|p| p.tasks).unwrap_or(0);
    for i in 1..=o.tasks.max(old_tasks) {
        let _ = std::fs::remove_file(dir.join(format!("task-{i}.exit")));
    }
    if !o.dry_run {
        // A merge of an earlier submission still waiting on its array (whose
        // failed tasks this one runs again) would never run: cancel it.
        if let Some(old) = earlier.and_then(|p| p.merge_job) {
            if !queued(&[old.as_str()]).is_empty() {
                let _ = Command::new("scancel").arg(&old).status();
            }
        }
        let array = sbatch(&o.sbatch_args, &[], &task_sh)?;
        let dep = format!("--dependency=afterok:{array}");
        let merge = sbatch(&o.sbatch_args, &[dep], &merge_sh)?;
        plan.array_job = Some(array);
        plan.merge_job = Some(merge);
    }
    let json = serde_json::to_string_pretty(&plan).map_err(|e| io("plan.json", e))?;
    write("plan.json", &(json + "\n"))?;
    Ok(plan)
}

/// The plan recorded in `dir` (`plan.json`).
fn read_plan(dir: &Path) -> Result<SlurmPlan, StudyError> {
    let pj = dir.join("plan.json");
    let text = std::fs::read_to_string(&pj).map_err(|e| {
        StudyError::Input(format!(
            "{}: {e} (was this sweep submitted with --slurm?)",
            pj.display()
        ))
    })?;
    serde_json::from_str(&text).map_err(|e| StudyError::Input(format!("{}: {e}", pj.display())))
}

/// Submit `script` to run after every job of `after` succeeded; its id.
pub fn sbatch_after(
    common: &[String],
    after: &[&str],
    script: &Path,
) -> Result<String, StudyError> {
    let dep = (!after.is_empty()).then(|| format!("--dependency=afterok:{}", after.join(":")));
    sbatch(common, dep.as_slice(), script)
}

/// `sbatch --parsable`: the job id.
fn sbatch(common: &[String], extra: &[String], script: &Path) -> Result<String, StudyError> {
    let o = Command::new("sbatch")
        .arg("--parsable")
        .args(common)
        .args(extra)
        .arg(script)
        .output()
        .map_err(|e| {
            StudyError::Failed(format!(
                "running sbatch ({e}): is Slurm installed here (slurm-client), and SLURM_CONF set?"
            ))
        })?;
    if !o.status.success() {
        return Err(StudyError::Failed(format!(
            "sbatch {} refused: {}",
            script.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        )));
    }
    let text = String::from_utf8_lossy(&o.stdout);
    // `--parsable` prints `ID` or `ID;CLUSTER`.
    let id = text.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(StudyError::Failed(format!(
            "sbatch {}: no job id in its answer `{}`",
            script.display(),
            text.trim()
        )));
    }
    Ok(id)
}

/// Where one task is.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TaskStatus {
    pub task: usize,
    /// pending | running | done | failed
    pub state: String,
    /// Runs of its shard in its CSV (ok), of `runs`.
    pub done: usize,
    pub failed_runs: usize,
    pub runs: usize,
    /// The end of its log, when it failed.
    pub log_tail: Option<String>,
}

/// Where a sweep's array is (`railcosim sweep status OUT`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ArrayStatus {
    pub out: String,
    pub array_job: Option<String>,
    pub merge_job: Option<String>,
    pub tasks: Vec<TaskStatus>,
    pub runs: usize,
    pub done: usize,
    /// pending | running | merged | merge failed | failed
    pub state: String,
    /// The merged CSV is there, with every run.
    pub complete: bool,
}

fn read_exit(p: &Path) -> Option<i32> {
    std::fs::read_to_string(p).ok()?.trim().parse().ok()
}

fn tail(p: &Path, lines: usize) -> Option<String> {
    let t = std::fs::read_to_string(p).ok()?;
    let v: Vec<&str> = t.lines().collect();
    Some(v[v.len().saturating_sub(lines)..].join("\n"))
}

/// Jobs of these ids Slurm still holds (pending or running): id → state.
fn queued(jobs: &[&str]) -> std::collections::BTreeMap<String, String> {
    let mut m = std::collections::BTreeMap::new();
    if jobs.is_empty() {
        return m;
    }
    let Ok(o) = Command::new("squeue")
        .args(["-h", "-r", "-o", "%i %T", "-j", &jobs.join(",")])
        .output()
    else {
        return m;
    };
    for l in String::from_utf8_lossy(&o.stdout).lines() {
        if let Some((id, st)) = l.trim().split_once(' ') {
            m.insert(id.to_string(), st.to_lowercase());
        }
    }
    m
}

/// The status of the array of sweep `out`, from its files and the queue.
pub fn status(out: &str) -> Result<ArrayStatus, StudyError> {
    let out = absolute(out)?;
    let dir = dir_of(&out);
    let plan = read_plan(&dir)?;
    let spec = SweepSpec {
        scenario_file: plan.scenario_file.clone(),
        overrides: plan.overrides.clone(),
        vary: plan.vary.clone(),
        ..Default::default()
    };
    let points: Vec<grid::Point> = sweep::plan(&spec)?
        .points
        .into_iter()
        .map(|p| p.0)
        .collect();
    let ids: Vec<&str> = plan
        .array_job
        .iter()
        .chain(&plan.merge_job)
        .map(|s| s.as_str())
        .collect();
    let q = queued(&ids);
    let mut tasks = Vec::new();
    for i in 1..=plan.tasks {
        let runs = grid::shard(points.clone(), i, plan.tasks).len();
        let csv = shard_csv(&dir, i);
        let (mut done, mut failed_runs) = (0, 0);
        if let Ok(text) = std::fs::read_to_string(&csv) {
            let t = Table::parse(&csv.to_string_lossy(), &text)?;
            let st = t.header.iter().position(|h| h == "status");
            for r in t.rows.values() {
                match st.and_then(|c| r.get(c)).map(|s| s.as_str()) {
                    Some("ok") => done += 1,
                    _ => failed_runs += 1,
                }
            }
        }
        let in_queue = plan
            .array_job
            .as_ref()
            .and_then(|a| q.get(&format!("{a}_{i}")));
        let exit = read_exit(&dir.join(format!("task-{i}.exit")));
        let state = match (&plan.array_job, in_queue.map(|s| s.as_str()), exit) {
            (None, ..) => "not submitted",
            (_, Some("pending"), _) => "pending",
            (_, Some(_), _) => "running",
            (_, None, Some(0)) if done == runs => "done",
            (_, None, Some(_)) => "failed",
            // Out of the queue without an exit code: killed (a time limit,
            // a lost node, scancel).
            (_, None, None) => "failed",
        };
        let log_tail = (state == "failed")
            .then(|| tail(&dir.join(format!("task-{i}.log")), 8))
            .flatten();
        tasks.push(TaskStatus {
            task: i,
            state: state.into(),
            done,
            failed_runs,
            runs,
            log_tail,
        });
    }
    let runs = points.len();
    let done = tasks.iter().map(|t| t.done).sum();
    let merged = read_exit(&dir.join("merge.exit"));
    let complete = merged == Some(0)
        && std::fs::read_to_string(&out)
            .ok()
            .and_then(|t| Table::parse(&out, &t).ok())
            .is_some_and(|t| t.rows.len() == runs);
    let state = if plan.array_job.is_none() {
        "not submitted"
    } else if complete {
        "merged"
    } else if merged.is_some() {
        "merge failed"
    } else if tasks.iter().any(|t| t.state == "failed") {
        "failed"
    } else if tasks.iter().any(|t| t.state == "running") {
        "running"
    } else {
        "pending"
    };
    Ok(ArrayStatus {
        out,
        array_job: plan.array_job,
        merge_job: plan.merge_job,
        tasks,
        runs,
        done,
        state: state.into(),
        complete,
    })
}
