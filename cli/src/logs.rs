//! The log commands: inspect, diff, replay, recover, export. The work is
//! `railcosim_log`'s; this prints it.

use crate::CliError;
use anyhow::{anyhow, Context};
use clap::Args;
use railcosim_log::diff::StepDifference;
use railcosim_log::replay::Node;
use railcosim_log::{LogContents, LogError};
use std::path::Path;

fn load(path: &str) -> Result<LogContents, CliError> {
    railcosim_log::read(Path::new(path))
        .map(|c| warn_damaged(path, c))
        .map_err(|e| CliError::BadInput(e.into()))
}

/// The whole run of a log (with the logs a resumed run continues).
fn load_run(path: &str) -> Result<LogContents, CliError> {
    railcosim_log::read_run(Path::new(path))
        .map(|c| warn_damaged(path, c))
        .map_err(|e| CliError::BadInput(e.into()))
}

/// A damaged log is read as far as it is sound; say where it is not.
fn warn_damaged(path: &str, c: LogContents) -> LogContents {
    if c.damaged {
        eprintln!(
            "warning: {path}: {}",
            c.truncated.as_deref().unwrap_or("damaged")
        );
    }
    c
}

/// A library error about the log at `path`, with its exit code: what the
/// log holds is input (2), a model that fails on it is a failed check (1).
fn log_error(path: &str, e: LogError) -> CliError {
    match e {
        LogError::Replay(_) | LogError::Csv { .. } | LogError::Io { .. } => {
            CliError::Failed(anyhow!("{path}: {e}"))
        }
        _ => CliError::BadInput(anyhow!("{path}: {e}")),
    }
}

#[derive(Args)]
pub struct InspectArgs {
    /// The MCAP log.
    pub log: String,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn inspect(a: InspectArgs) -> Result<(), CliError> {
    // Not `load`: a damaged log is shown, then refused below.
    let c = railcosim_log::read(Path::new(&a.log)).map_err(|e| CliError::BadInput(e.into()))?;
    let i = railcosim_log::inspect::inspect(&c);
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&i).context("JSON")?);
        return Ok(());
    }
    outln!("{}: {}", a.log, i.status);
    for k in [
        "run_id",
        "railcosim_version",
        "git_revision",
        "protocol",
        "seed",
        "dt_s",
    ] {
        if let Some(v) = i.run.get(k) {
            outln!("  {k}: {v}");
        }
    }
    if let Some(r) = &i.resumed_from {
        let get = |k: &str| r.get(k).cloned().unwrap_or_default();
        outln!(
            "  resumed: continues {} (run {}) from its checkpoint at step {}: this file holds the steps after it; diff, replay, export and resume read both",
            get("log"),
            get("run_id"),
            get("step")
        );
    }
    let plural = |n: u64, one: &str| format!("{n} {one}{}", if n == 1 { "" } else { "s" });
    let (n, last, bytes) = i.checkpoints;
    if n > 0 {
        outln!(
            "  checkpoints: {}, the latest at step {last} ({bytes} bytes in all): railcosim resume restarts there",
            n
        );
    }
    outln!(
        "  time span {:.4} s – {:.4} s, {}, {}",
        i.time_span_s[0],
        i.time_span_s[1],
        plural(i.last_step, "step"),
        plural(i.messages as u64, "message")
    );
    outln!("  channels:");
    for ch in &i.channels {
        let word = if ch.messages == 1 {
            "message"
        } else {
            "messages"
        };
        outln!(
            "    {:<44} {:>8} {word:<8} {:>12} bytes",
            ch.topic,
            ch.messages,
            ch.bytes
        );
    }
    outln!(
        "  attachments: {}",
        i.attachments
            .iter()
            .map(|a| format!("{} ({} bytes)", a.name, a.bytes))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if let Some(s) = &i.summary {
        outln!(
            "  summary: W_z {} (car {}), max acc {} m/s², midspan {} m, vehicle {}",
            s["sperling_wz"],
            s["worst_car"],
            s["max_acc_ms2"],
            s["bridge_midspan_max_deflection_m"],
            s["vehicle"]
        );
    }
    if c.damaged {
        // What could be read is shown above; the file itself is not sound.
        return Err(CliError::BadInput(anyhow!(
            "{}: {}",
            a.log,
            c.truncated.as_deref().unwrap_or("damaged")
        )));
    }
    Ok(())
}

#[derive(Args)]
pub struct DiffArgs {
    /// The first log.
    pub a: String,
    /// The second log.
    pub b: String,
}

pub fn diff(a: DiffArgs) -> Result<(), CliError> {
    let (la, lb) = (load_run(&a.a)?, load_run(&a.b)?);
    let c = railcosim_log::diff::compare_logs(&la, &lb)
        .map_err(|e| log_error(&format!("{} / {}", a.a, a.b), e))?;
    if let Some(((field, x, y), da, db)) = &c.scenario {
        outln!("scenarios differ: {field}: {x} vs {y} (digests {da} vs {db})");
    }
    if let Some(d) = &c.first_difference {
        match d {
            StepDifference::Missing { step, in_first } => {
                let (has, lacks) = if *in_first {
                    (&a.a, &a.b)
                } else {
                    (&a.b, &a.a)
                };
                outln!("differ: step {step} is in {has} and not in {lacks}");
            }
            StepDifference::Field {
                step,
                iteration,
                channel,
                field: (field, va, vb),
            } => {
                let it = iteration
                    .map(|i| format!(", iteration {i}"))
                    .unwrap_or_default();
                outln!("differ: step {step}{it}, channel {channel}, field {field}: {va} vs {vb}");
            }
            StepDifference::Channel {
                step,
                index,
                first,
                second,
            } => {
                let t = |m: &Option<String>| m.clone().unwrap_or("(nothing)".into());
                outln!(
                    "differ: step {step}: message {index} of the step is on {} vs {}",
                    t(first),
                    t(second)
                );
            }
        }
        return Err(CliError::Failed(anyhow!(
            "the logs differ from step {}",
            d.step()
        )));
    }
    if c.scenario.is_some() {
        outln!(
            "the messages of all {} steps are identical all the same",
            c.steps
        );
        return Err(CliError::Failed(anyhow!("the logs' scenarios differ")));
    }
    outln!(
        "identical: {} messages over {} steps (per-step digests of the wire messages; plot channels are derived from them)",
        c.messages,
        c.steps
    );
    Ok(())
}

#[derive(Args)]
pub struct RecoverArgs {
    /// The truncated MCAP log.
    pub log: String,
    /// Where the recovered log goes (default: LOG with .recovered.mcap).
    #[arg(long)]
    pub out: Option<String>,
}

pub fn recover(a: RecoverArgs) -> Result<(), CliError> {
    let c = load(&a.log)?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| format!("{}.recovered.mcap", a.log.trim_end_matches(".mcap")));
    match railcosim_log::recover(&c, Path::new(&out)).map_err(|e| log_error(&a.log, e))? {
        None => outln!(
            "{}: already a finished MCAP file; nothing to recover",
            a.log
        ),
        Some(last) => outln!(
            "{out}: {} messages up to step {last} recovered from {} ({})",
            c.messages.len(),
            a.log,
            c.truncated.unwrap_or_default()
        ),
    }
    Ok(())
}

#[derive(Args)]
pub struct ExportArgs {
    /// The MCAP log.
    pub log: String,
    /// Directory for the CSV files: those of `run --csv` (bridge, cars,
    /// contacts, irregularity) and comfort.csv.
    #[arg(long, required_unless_present = "plots")]
    pub csv: Option<String>,
    /// Directory for the run's figures (PNG and SVG): midspan deflection,
    /// deck acceleration (raw and EN 1990), the worst car's accelerations,
    /// contact forces, the Sperling-weighted spectrum.
    #[arg(long)]
    pub plots: Option<String>,
}

/// The figures of the run in log `path`, into `dir`.
pub fn plots(path: &str, dir: &str) -> Result<(), CliError> {
    let c = load_run(path)?;
    let s = railcosim_log::scenario_of(&c).map_err(|e| log_error(path, e))?;
    let mut r = railcosim_studies::run_figures::RunSeries::default();
    for m in c.topic("to_monitor/step") {
        let st: railcosim_msgs::to_monitor::Step = railcosim_msgs::decode(&m.data)
            .map_err(|e| CliError::BadInput(anyhow!("{path}: step {}: {e}", m.step)))?;
        r.t_s.push(st.t_s);
        r.midspan_deflection_m.push(st.midspan_deflection_m);
        r.midspan_acc_ms2.push(st.midspan_acc_ms2);
        r.cars.push(st.cars.iter().map(|c| c.triple()).collect());
        r.contact_forces_n.push(st.contact_forces_n);
    }
    let written = railcosim_studies::run_figures::write_run_figures(&r, &s, Path::new(dir))
        .map_err(|e| match e {
            railcosim_studies::StudyError::Input(m) => CliError::BadInput(anyhow!("{path}: {m}")),
            other => CliError::Failed(anyhow!("{other}")),
        })?;
    for w in written {
        outln!("wrote {}.png and .svg", w.display());
    }
    Ok(())
}

pub fn export(a: ExportArgs) -> Result<(), CliError> {
    if let Some(dir) = &a.plots {
        plots(&a.log, dir)?;
    }
    let Some(csv) = &a.csv else {
        return Ok(());
    };
    let c = load_run(&a.log)?;
    let written =
        railcosim_log::tables::export(&c, Path::new(csv)).map_err(|e| log_error(&a.log, e))?;
    let list: Vec<String> = written
        .iter()
        .map(|(name, rows)| format!("{name} ({rows} rows)"))
        .collect();
    outln!("{}: {}", csv, list.join(", "));
    Ok(())
}

#[derive(Args)]
pub struct ReplayArgs {
    /// The MCAP log.
    pub log: String,
    /// The node to re-run against the recorded inputs: vehicle or track-bridge.
    #[arg(long, value_parser = ["vehicle", "track-bridge"])]
    pub node: String,
}

pub fn replay(a: ReplayArgs) -> Result<(), CliError> {
    let c = load_run(&a.log)?;
    let s = railcosim_log::scenario_of(&c).map_err(|e| log_error(&a.log, e))?;
    let node = match a.node.as_str() {
        "vehicle" => Node::Vehicle,
        _ => Node::TrackBridge,
    };
    let result = railcosim_log::replay::replay(&c, &s, node).map_err(|e| log_error(&a.log, e))?;
    let note = if c.complete() {
        String::new()
    } else {
        format!(
            " (the log is incomplete: it ends at step {})",
            c.last_step()
        )
    };
    match result {
        (compared, None) => {
            outln!(
                "identical: the {} node replayed {compared} messages bit for bit{note}",
                a.node
            );
            Ok(())
        }
        (compared, Some(m)) => {
            outln!("differ after {compared} identical messages: {m}");
            Err(CliError::Failed(anyhow!(
                "the replay of the {} node differs at {m}",
                a.node
            )))
        }
    }
}
