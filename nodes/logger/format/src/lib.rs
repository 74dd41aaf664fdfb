//! railcosim's MCAP logs above the format (`railcosim-mcap`, re-exported
//! here whole): writing a run's log from its messages ([`RunLog`]), replay
//! of a node from its recorded inputs, diff, the plot feed and CSV tables —
//! the parts that need the physics.

pub use railcosim_mcap::*;

pub mod diff;
mod plot;
pub mod replay;
pub mod run_log;
pub mod tables;
pub use plot::{plot_messages, PlotFeed};
pub use run_log::{RunLog, FLUSH_EVERY_STEPS};

/// Steps between the running comfort indicators on `plot/comfort`.
pub const COMFORT_EVERY_STEPS: u64 = 1000;

/// Where the run of log `c` can restart (`railcosim resume`): its latest
/// complete checkpoint, read from the sound part of the file. The log's
/// scenario and hellos are checked as live input first.
pub fn resume_point(c: &LogContents) -> Result<railcosim_run::resume::ResumePoint, LogError> {
    replay::vehicles_of(c, &scenario_of(c)?)?;
    railcosim_run::resume::resume_point(
        c.messages
            .iter()
            .filter(|m| !m.topic.starts_with("plot/"))
            .map(|m| (m.topic.as_str(), m.data.as_slice())),
    )
    .map_err(|e| LogError::Content(format!("resuming: {e}")))
}

/// The scenario a log was written for (its metadata's resolved TOML).
pub fn scenario_of(c: &LogContents) -> Result<railcosim_scenario::Scenario, LogError> {
    let toml = c
        .metadata
        .get(META_SCENARIO)
        .and_then(|m| m.get("resolved_toml"))
        .ok_or_else(|| LogError::Content("no scenario in the log's metadata".into()))?;
    railcosim_scenario::Scenario::from_toml_str(toml, &[])
        .map_err(|e| LogError::Content(format!("the logged scenario: {e}")))
}

#[cfg(test)]
mod tests;
