//! An FMI 2.0 co-simulation FMU as a vehicle participant (docs/fmi.md): the
//! coupling master drives it through advance/commit like our own models and
//! never knows which model answers.
//!
//! [`FmuFile::open`] unpacks and checks an FMU (co-simulation, FMI 2.0, a
//! binary for this platform, the variables of docs/fmi.md with the right
//! type and causality, state get/set); [`FmuFile::vehicle`] instantiates it
//! for a scenario and measures its affine response.

mod interface;
pub mod mapping;
mod python;
mod vehicle;

pub use interface::Interface;
pub use mapping::Mapping;
pub use vehicle::FmuVehicle;

use std::path::{Path, PathBuf};

/// What is wrong with an FMU, or what it did wrong.
#[derive(Debug, thiserror::Error)]
pub enum FmuError {
    /// The file itself: not a zip, no or malformed modelDescription.xml,
    /// not co-simulation, another FMI version, no binary here, a variable
    /// missing or of the wrong type or causality, no state get/set.
    #[error("{fmu}: {message}")]
    File { fmu: String, message: String },
    /// The FMU disagrees with the scenario it is run in.
    #[error("{fmu}: {message}")]
    Scenario { fmu: String, message: String },
    /// A call answered fmi2Warning-or-worse, or the FMU misbehaved during
    /// the run.
    #[error("{fmu}: {call} returned {status}{detail}")]
    Call {
        fmu: String,
        call: String,
        status: String,
        detail: String,
    },
}

impl FmuError {
    /// Exit 2 (the file or its fit to the scenario) or not (a failure
    /// during the run).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, FmuError::File { .. } | FmuError::Scenario { .. })
    }
}

/// An unpacked, checked FMU. Its directory lives as long as this value:
/// keep it while an instance of it lives.
pub struct FmuFile {
    pub(crate) path: PathBuf,
    pub(crate) dir: tempfile::TempDir,
    pub(crate) description: fmi_rs::model_description::fmi2::ModelDescription,
    pub(crate) interface: Interface,
}

/// The most bytes an FMU file may have before it is unpacked.
pub const MAX_FMU_BYTES: u64 = 2 << 30;

impl FmuFile {
    /// Unpack `path` into a private directory and check it against
    /// docs/fmi.md.
    pub fn open(path: &Path) -> Result<FmuFile, FmuError> {
        Self::open_with(path, &Mapping::default())
    }

    /// As [`FmuFile::open`], its variables read through `mapping`.
    pub fn open_with(path: &Path, mapping: &Mapping) -> Result<FmuFile, FmuError> {
        let fmu = path.display().to_string();
        let bad = |message: String| FmuError::File {
            fmu: fmu.clone(),
            message,
        };
        let meta = std::fs::metadata(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
        if !meta.is_file() {
            return Err(bad("not a file".into()));
        }
        if meta.len() > MAX_FMU_BYTES {
            return Err(bad(format!(
                "{} bytes: more than the {MAX_FMU_BYTES} an FMU may have here",
                meta.len()
            )));
        }
        let dir = tempfile::Builder::new()
            .prefix("railcosim-fmu-")
            .tempdir()
            .map_err(|e| bad(format!("a directory to unpack it into: {e}")))?;
        fmi_rs::zip::extract_zip_archive(path, dir.path())
            .map_err(|e| bad(format!("not an FMU (an FMU is a zip archive): {e}")))?;
        let md_path = dir.path().join("modelDescription.xml");
        if !md_path.is_file() {
            return Err(bad(
                "no modelDescription.xml at the top of the archive".into()
            ));
        }
        let text = std::fs::read_to_string(&md_path)
            .map_err(|e| bad(format!("modelDescription.xml: {e}")))?;
        let version = fmi_version(&text).map_err(bad)?;
        match version.as_deref() {
            Some("2.0") => {}
            Some(v) if v.starts_with("3.") => {
                return Err(bad(format!(
                    "FMI {v}: this version of railcosim reads FMI 2.0 co-simulation FMUs (export the model as FMI 2.0)"
                )))
            }
            Some(v) => return Err(bad(format!("FMI {v}: railcosim reads FMI 2.0"))),
            None => {
                return Err(bad(
                    "modelDescription.xml: no fmiVersion on fmiModelDescription".into(),
                ))
            }
        }
        let description = fmi_rs::model_description::fmi2::ModelDescription::from_string(&text)
            .map_err(|e| bad(format!("modelDescription.xml: {e}")))?;
        let Some(cs) = &description.coSimulation else {
            return Err(bad(
                "model exchange only: railcosim runs co-simulation FMUs (the FMU must carry its own solver)"
                    .into(),
            ));
        };
        let binary = dir
            .path()
            .join("binaries")
            .join(fmi_rs::fmi2::PLATFORM)
            .join(format!("{}.so", cs.modelIdentifier));
        if !binary.is_file() {
            return Err(bad(format!(
                "no binary for this platform: binaries/{}/{}.so is not in the archive",
                fmi_rs::fmi2::PLATFORM,
                cs.modelIdentifier
            )));
        }
        let interface = Interface::with_mapping(&description, mapping).map_err(bad)?;
        Ok(FmuFile {
            path: path.to_path_buf(),
            dir,
            description,
            interface,
        })
    }

    pub fn interface(&self) -> &Interface {
        &self.interface
    }

    pub fn model_name(&self) -> &str {
        &self.description.modelName
    }

    pub(crate) fn name(&self) -> String {
        self.path.display().to_string()
    }
}

/// The fmiVersion attribute of the root element (None: not there).
fn fmi_version(text: &str) -> Result<Option<String>, String> {
    let doc = roxmltree::Document::parse(text)
        .map_err(|e| format!("modelDescription.xml is not well-formed XML: {e}"))?;
    let root = doc.root_element();
    if root.tag_name().name() != "fmiModelDescription" {
        return Err(format!(
            "modelDescription.xml: the root element is <{}>, not <fmiModelDescription>",
            root.tag_name().name()
        ));
    }
    Ok(root.attribute("fmiVersion").map(str::to_string))
}

#[cfg(test)]
mod tests;

/// An FMU as the run was asked for it: the file, its mapping file and the
/// values of `--set fmu.NAME=VALUE`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FmuSpec {
    pub path: PathBuf,
    pub map_file: Option<PathBuf>,
    pub set: Vec<(String, f64)>,
    /// Couple it explicitly (`--fmu-explicit`): for an FMU without state
    /// get/set.
    pub explicit: bool,
}

impl FmuSpec {
    pub fn new(path: impl Into<PathBuf>) -> FmuSpec {
        FmuSpec {
            path: path.into(),
            ..FmuSpec::default()
        }
    }

    /// The mapping: the file's (read within [`mapping::MAX_MAPPING_BYTES`]),
    /// with the `--set fmu.` values over it.
    pub fn mapping(&self) -> Result<Mapping, FmuError> {
        let bad = |message: String| FmuError::File {
            fmu: self.path.display().to_string(),
            message,
        };
        let mut m = match &self.map_file {
            Some(p) => {
                let source = p.display().to_string();
                let len = std::fs::metadata(p)
                    .map_err(|e| bad(format!("mapping file {source}: {e}")))?
                    .len();
                if len > mapping::MAX_MAPPING_BYTES as u64 {
                    return Err(bad(format!(
                        "mapping file {source}: {len} bytes, more than the {} allowed",
                        mapping::MAX_MAPPING_BYTES
                    )));
                }
                let text = std::fs::read_to_string(p)
                    .map_err(|e| bad(format!("mapping file {source}: {e}")))?;
                Mapping::parse(&text, &source).map_err(bad)?
            }
            None => Mapping::default(),
        };
        for (k, v) in &self.set {
            m.set_value(k, *v, "--set fmu.").map_err(bad)?;
        }
        Ok(m)
    }

    /// The vehicle node's flags for it (paths made absolute).
    pub fn node_args(&self) -> Vec<String> {
        let abs = |p: &Path| {
            std::fs::canonicalize(p)
                .unwrap_or_else(|_| p.to_path_buf())
                .display()
                .to_string()
        };
        let mut a = vec!["--fmu".to_string(), abs(&self.path)];
        if let Some(m) = &self.map_file {
            a.extend(["--fmu-map".to_string(), abs(m)]);
        }
        for (k, v) in &self.set {
            a.extend(["--fmu-set".to_string(), format!("{k}={v:?}")]);
        }
        a
    }

    pub fn open(&self) -> Result<FmuFile, FmuError> {
        FmuFile::open_with(&self.path, &self.mapping()?)
    }
}

/// `NAME=VALUE` of `--set fmu.NAME=VALUE` / `--fmu-set NAME=VALUE`.
pub fn parse_setting(text: &str) -> Result<(String, f64), String> {
    let (k, v) = text
        .split_once('=')
        .ok_or_else(|| format!("{text}: expected NAME=VALUE"))?;
    let x: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("{text}: {v} is not a number (FMU variables set here are Real)"))?;
    if !x.is_finite() {
        return Err(format!("{text}: not a finite number"));
    }
    Ok((k.trim().to_string(), x))
}

/// The cars of each FMU of `paths`, in order: each owns the next
/// contiguous range of the train's cars (as many as it declares); together
/// they must own every car once. Each is opened and checked.
pub fn car_ranges(
    s: &railcosim_scenario::Scenario,
    paths: &[FmuSpec],
) -> Result<Vec<(FmuFile, railcosim_scenario::CarRange)>, FmuError> {
    let files = paths
        .iter()
        .map(FmuSpec::open)
        .collect::<Result<Vec<_>, _>>()?;
    let owned: usize = files.iter().map(|f| f.interface.cars).sum();
    if owned != s.train.cars {
        return Err(FmuError::Scenario {
            fmu: paths
                .iter()
                .map(|p| p.path.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
            message: format!(
                "the FMUs have {owned} car(s) between them; the scenario's train has {} (train.cars)",
                s.train.cars
            ),
        });
    }
    let mut first = 1;
    Ok(files
        .into_iter()
        .map(|f| {
            let cars = railcosim_scenario::CarRange {
                first,
                last: first + f.interface.cars - 1,
            };
            first = cars.last + 1;
            (f, cars)
        })
        .collect())
}

/// The vehicles of `paths` over their cars ([`car_ranges`]), instantiated.
pub fn train_of(
    s: &railcosim_scenario::Scenario,
    paths: &[FmuSpec],
) -> Result<Vec<(railcosim_scenario::CarRange, FmuVehicle)>, FmuError> {
    car_ranges(s, paths)?
        .into_iter()
        .zip(paths)
        .map(|((f, cars), spec)| Ok((cars, f.vehicle_with(s, cars, spec.explicit)?)))
        .collect()
}
