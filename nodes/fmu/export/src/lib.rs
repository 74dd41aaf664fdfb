//! railcosim's vehicle models as an FMI 2.0 co-simulation FMU (docs/fmi.md).
//!
//! Built as a cdylib, this crate is the FMU's binary
//! (`binaries/linux64/railcosim_vehicle.so`): the FMI C API over one of our
//! vehicle models, which it builds from the scenario in the FMU's
//! `resources/scenario.toml`. As an rlib it gives `railcosim fmu export` the
//! modelDescription.xml of that scenario's vehicle ([`description`]).

pub mod description;
mod ffi;
pub mod instance;

pub use description::{model_description, Layout, Role, MODEL_IDENTIFIER, SCENARIO_RESOURCE};
pub use instance::{exportable, Instance, InstanceError};

#[cfg(test)]
mod tests;

/// The cdylib that is the FMU's binary, as cargo names it.
pub const CDYLIB_FILE: &str = "librailcosim_fmu_export.so";

/// Why an FMU could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The scenario's vehicle has no FMU (exit 2).
    #[error("{0}")]
    Vehicle(String),
    /// Writing it failed (exit 1).
    #[error("{0}")]
    Io(String),
}

/// Write the FMU of scenario `s`'s vehicle to `out`: its
/// modelDescription.xml, the scenario as resources/scenario.toml and
/// `binary` (this crate built as a cdylib) as binaries/linux64/.
pub fn write_fmu(
    s: &railcosim_scenario::Scenario,
    binary: &std::path::Path,
    out: &std::path::Path,
) -> Result<(), ExportError> {
    exportable(s.train.model).map_err(ExportError::Vehicle)?;
    let io = |what: String| move |e: std::io::Error| ExportError::Io(format!("{what}: {e}"));
    let dir = tempfile::tempdir().map_err(io("a scratch directory".into()))?;
    let bin_dir = dir.path().join("binaries").join("linux64");
    let res_dir = dir.path().join("resources");
    std::fs::create_dir_all(&bin_dir).map_err(io(bin_dir.display().to_string()))?;
    std::fs::create_dir_all(&res_dir).map_err(io(res_dir.display().to_string()))?;
    std::fs::write(
        dir.path().join("modelDescription.xml"),
        model_description(s),
    )
    .map_err(io("modelDescription.xml".into()))?;
    std::fs::write(res_dir.join(SCENARIO_RESOURCE), s.to_toml_string())
        .map_err(io(SCENARIO_RESOURCE.into()))?;
    std::fs::copy(binary, bin_dir.join(format!("{MODEL_IDENTIFIER}.so")))
        .map_err(io(format!("the FMU's binary {}", binary.display())))?;
    fmi_rs::zip::create_zip_archive(dir.path(), out)
        .map_err(|e| ExportError::Io(format!("writing {}: {e}", out.display())))?;
    Ok(())
}
