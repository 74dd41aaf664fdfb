//! `railcosim fmu export`: our vehicle models as FMI 2.0 co-simulation FMUs
//! (docs/fmi.md), for other masters and for the tests.

use crate::CliError;
use clap::{Args, Subcommand};
use railcosim_args::ScenarioArgs;
use std::path::PathBuf;

#[derive(Args)]
pub struct FmuArgs {
    #[command(subcommand)]
    pub command: FmuCommand,
}

#[derive(Subcommand)]
pub enum FmuCommand {
    /// Write an FMU of the scenario's vehicle (--vehicle sks300|sprung-mass,
    /// --cars N, --suspension T and the rest of the scenario flags): the
    /// FMI C API over the model, its modelDescription.xml, the scenario.
    Export {
        #[command(flatten)]
        scenario: ScenarioArgs,
        /// The .fmu file to write.
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn fmu(a: FmuArgs) -> Result<(), CliError> {
    match a.command {
        FmuCommand::Export { scenario, out } => {
            let s = scenario.load()?;
            export(&s, &out)?;
            outln!(
                "railcosim fmu export: {} ({} car(s) of {:?}, suspension {}, {} wheelsets)",
                out.display(),
                s.train.cars,
                s.train.model,
                s.train.suspension.number(),
                4 * s.train.cars
            );
            Ok(())
        }
    }
}

/// Write the FMU of `s`'s vehicle to `out`.
pub fn export(s: &railcosim_scenario::Scenario, out: &std::path::Path) -> Result<(), CliError> {
    let exe = std::env::current_exe().map_err(|e| CliError::Failed(e.into()))?;
    // Beside the executable, or where cargo leaves it when it builds the
    // FMU crate as this binary's dependency (deps/).
    let dir = exe.parent().unwrap_or(std::path::Path::new("."));
    let binary = [dir.to_path_buf(), dir.join("deps")]
        .into_iter()
        .map(|d| d.join(railcosim_fmu_export::CDYLIB_FILE))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            CliError::Failed(anyhow::anyhow!(
                "the FMU's binary {} is not beside {} (build the workspace: cargo build --release --workspace)",
                railcosim_fmu_export::CDYLIB_FILE,
                exe.display()
            ))
        })?;
    railcosim_fmu_export::write_fmu(s, &binary, out).map_err(|e| match e {
        railcosim_fmu_export::ExportError::Vehicle(m) => {
            CliError::BadInput(anyhow::anyhow!("--vehicle: {m}"))
        }
        e => CliError::Failed(e.into()),
    })
}
