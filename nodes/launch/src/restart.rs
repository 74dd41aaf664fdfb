//! Supervision of a distributed run: an attempt that loses a node (its
//! failure's kind says so: [`FailureKind::restartable`]) is resumed from
//! the latest checkpoint of its log, up to the plan's number of restarts;
//! each lost attempt's log is kept beside the final one, which continues
//! them. A model's error would recur and an interrupt was asked for: they
//! end the run.

use crate::children::Heard;
use crate::distributed::attempt;
use crate::{failed, LaunchError, Nodes, Plan, Report};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// One restart of a supervised run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Restart {
    /// What failed, as the run reported it.
    pub cause: String,
    /// The last step the lost attempt's log holds.
    pub reached_step: u64,
    /// The checkpoint the run restarted from.
    pub resumed_from_step: u64,
    /// Wall time lost (s): the lost attempt's share after that checkpoint,
    /// plus the restart until the master was back at it.
    pub time_lost_s: f64,
    /// The lost attempt's log, kept.
    pub lost_log: String,
}

impl std::fmt::Display for Restart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} — resumed from step {} (the lost run reached {}), {:.2} s lost; its log: {}",
            self.cause, self.resumed_from_step, self.reached_step, self.time_lost_s, self.lost_log
        )
    }
}

pub(crate) fn supervise(plan: &Plan, n: &Nodes) -> Result<Report, LaunchError> {
    let mut restarts: Vec<Restart> = Vec::new();
    let mut current = plan.clone();
    let mut from_step = 0u64;
    loop {
        let t0 = Instant::now();
        let heard = Arc::new(Mutex::new(Heard::default()));
        let result = attempt(&current, n, heard.clone());
        // The restart's share of the time lost: until the master was back.
        let resumed_at = heard.lock().ok().and_then(|h| h.resumed_at);
        if let (Some(r), Some(at)) = (restarts.last_mut(), resumed_at) {
            r.time_lost_s += at.duration_since(t0).as_secs_f64();
        }
        let f = match result {
            Ok((summary, interrupted)) => {
                return Ok(Report {
                    summary,
                    restarts,
                    interrupted,
                })
            }
            Err(LaunchError::Run(f)) if f.kind.restartable() && restarts.len() < n.restarts => f,
            Err(e) => return Err(e),
        };
        // Checked by the plan: restarts need the log.
        let Some(out) = plan.log.clone() else {
            return Err(LaunchError::Run(f));
        };
        let cause = format!("{}: {}", f.node, f.message);
        let wall = t0.elapsed().as_secs_f64();
        // Keep the lost attempt's log; the next one writes the run's.
        let lost = PathBuf::from(format!(
            "{}.lost-{}.mcap",
            out.display(),
            restarts.len() + 1
        ));
        std::fs::rename(&out, &lost).map_err(|e| {
            failed(format!(
                "keeping the lost run's log {} as {}",
                out.display(),
                lost.display()
            ))(e.to_string())
        })?;
        let c = railcosim_log::read_run(&lost).map_err(|e| LaunchError::Failed(e.to_string()))?;
        let point =
            railcosim_log::resume_point(&c).map_err(|e| LaunchError::Failed(e.to_string()))?;
        let (reached, checkpoint) = (point.last_step, point.step());
        let redo = if reached > from_step {
            wall * (reached - checkpoint.max(from_step)) as f64 / (reached - from_step) as f64
        } else {
            wall
        };
        eprintln!(
            "railcosim: restart {} of {}: {cause}; resuming from the checkpoint at step {checkpoint} (the lost run reached step {reached})",
            restarts.len() + 1,
            n.restarts
        );
        restarts.push(Restart {
            cause,
            reached_step: reached,
            resumed_from_step: checkpoint,
            time_lost_s: redo,
            lost_log: lost.display().to_string(),
        });
        from_step = checkpoint;
        // The same scenario (the log's is this one), continued from the lost log.
        current.resume = Some(lost);
    }
}
