//! Parameter sweeps and the paper's studies: `--vary` axes become a grid
//! ([`grid`]), a grid runs in process on all cores with one progress bar and
//! a CSV row per run as it ends ([`sweep`]), and the studies of Kargarnovin
//! et al. (2005) draw their figures from sweeps and check the paper's
//! conclusions against them ([`study`], [`conclusions`], [`plot`], [`rubber`]).

pub mod assess;
pub mod conclusions;
pub mod grid;
pub mod plot;
pub mod rubber;
pub mod run_figures;
pub mod seeds;
pub mod slurm;
pub mod study;
pub mod sweep;

pub use grid::{Axis, AxisValue, Point, SweepError, Table, ALIASES};

/// Why a sweep or a study stopped: bad input (exit 2 at the CLI) or a
/// failure on the way (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("{0}")]
    Input(String),
    #[error("{0}")]
    Failed(String),
}

impl From<SweepError> for StudyError {
    fn from(e: SweepError) -> Self {
        StudyError::Input(e.to_string())
    }
}

pub(crate) fn io(what: impl std::fmt::Display, e: impl std::fmt::Display) -> StudyError {
    StudyError::Failed(format!("{what}: {e}"))
}

/// A progress bar on stderr (hidden with `quiet`) of `len` units, its
/// `template` an indicatif one.
pub fn progress_bar(len: u64, quiet: bool, template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(len),
        if quiet {
            indicatif::ProgressDrawTarget::hidden()
        } else {
            indicatif::ProgressDrawTarget::stderr()
        },
    );
    if let Ok(style) = indicatif::ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar
}

/// A figure's or a table's CSV through the csv crate: fields quoted where
/// they need it (a legend with a comma), flushed, errors named.
pub fn write_csv(
    path: &std::path::Path,
    header: &[&str],
    rows: impl IntoIterator<Item = Vec<String>>,
) -> Result<(), StudyError> {
    let name = path.display().to_string();
    let mut w = csv::Writer::from_path(path).map_err(|e| io(&name, e))?;
    w.write_record(header).map_err(|e| io(&name, e))?;
    for r in rows {
        w.write_record(&r).map_err(|e| io(&name, e))?;
    }
    w.flush().map_err(|e| io(&name, e))
}
