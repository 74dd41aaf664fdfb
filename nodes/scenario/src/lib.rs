//! Scenario: every input of a railcosim run, loaded from TOML and validated.
//!
//! A scenario is plain data (serde). Loading goes TOML text → table → `--set`
//! overrides → typed [`Scenario`] (unknown fields refused) → [`Scenario::validate`].
//! Every refusal names the field, the value and what is allowed. SI units
//! inside; `speed_kmh` is the one edge value and is converted by
//! [`RunSettings::speed_ms`].

mod budget;
pub mod digest;
mod geometry;
mod overrides;
mod schema;
mod validate;
pub use geometry::CarRange;
pub use schema::*;
pub use validate::ValidationIssue;

pub use budget::{Estimate, Limits};
use overrides::apply_override;

/// The paper's case (10 SKS300 cars, type-1 suspension, linear track, class 5,
/// simply supported bridge, 300 km/h), embedded so that a fresh checkout runs
/// without any file.
pub const DEFAULT_SCENARIO_TOML: &str = include_str!("../../../scenarios/default.toml");

/// Standard gravity (m/s²).
pub const GRAVITY_MS2: f64 = 9.81;

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    // The OS error is in the message, not a `source`: printed with its
    // chain, it would say the same thing twice.
    #[error("cannot read scenario file {path}: {err}")]
    Io { path: String, err: std::io::Error },
    #[error("scenario is not valid TOML: {0}")]
    Toml(String),
    #[error("scenario field error: {0}")]
    Schema(String),
    #[error("bad override `{0}`: expected FIELD=VALUE, e.g. run.speed_kmh=200")]
    OverrideSyntax(String),
    #[error("override `{field}`: {reason}")]
    OverridePath { field: String, reason: String },
    #[error("invalid scenario:\n{}", .0.iter().map(|i| format!("  - {i}")).collect::<Vec<_>>().join("\n"))]
    Invalid(Vec<ValidationIssue>),
    /// Any of the above in a scenario file: the file is named first.
    #[error("{path}: {err}")]
    InFile {
        path: String,
        err: Box<ScenarioError>,
    },
}

/// A type error names the field it is in: deserialized from a table, serde
/// says only "invalid value: integer `-1`, expected usize"; read again from
/// the table's text, the error has a position, and the position a field.
fn schema_error(table: &toml::Table, e: toml::de::Error) -> ScenarioError {
    let text = toml::to_string(table).unwrap_or_default();
    let located = toml::from_str::<Scenario>(&text)
        .err()
        .and_then(|e2| e2.span().map(|sp| field_at(&text, sp.start)));
    match located {
        Some(Some((field, value))) => {
            ScenarioError::Schema(format!("{field} = {value}: {}", e.message()))
        }
        _ => ScenarioError::Schema(e.message().to_string()),
    }
}

/// The dotted field and its value text at byte `at` of a TOML text written
/// by `toml::to_string` (one `key = value` per line under `[section]`s).
fn field_at(text: &str, at: usize) -> Option<(String, String)> {
    let line_start = text[..at.min(text.len())].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next()?;
    let (key, value) = line.split_once('=')?;
    let section = text[..line_start].lines().rev().find_map(|l| {
        l.trim()
            .strip_prefix('[')?
            .strip_suffix(']')
            .map(str::to_string)
    });
    let key = key.trim();
    Some((
        match section {
            Some(s) => format!("{s}.{key}"),
            None => key.to_string(),
        },
        value.trim().to_string(),
    ))
}

impl Scenario {
    /// The embedded default scenario.
    pub fn default_scenario() -> Scenario {
        Self::from_toml_str(DEFAULT_SCENARIO_TOML, &[]).expect("embedded default scenario is valid")
    }

    /// Parse, apply `FIELD=VALUE` overrides, deserialize and validate
    /// (within the default limits of work).
    pub fn from_toml_str(text: &str, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        Self::from_toml_str_within(text, overrides, &Limits::default())
    }

    /// As [`Scenario::from_toml_str`], within `limits`.
    pub fn from_toml_str_within(
        text: &str,
        overrides: &[String],
        limits: &Limits,
    ) -> Result<Scenario, ScenarioError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| ScenarioError::Toml(e.to_string()))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        let scenario: Scenario = toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| schema_error(&table, e))?;
        scenario.validate_within(limits)?;
        Ok(scenario)
    }

    /// Read a file (or the embedded default when `path` is None).
    pub fn load(path: Option<&str>, overrides: &[String]) -> Result<Scenario, ScenarioError> {
        Self::load_within(path, overrides, &Limits::default())
    }

    /// As [`Scenario::load`], within `limits`.
    pub fn load_within(
        path: Option<&str>,
        overrides: &[String],
        limits: &Limits,
    ) -> Result<Scenario, ScenarioError> {
        match path {
            None => Self::from_toml_str_within(DEFAULT_SCENARIO_TOML, overrides, limits),
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|err| ScenarioError::Io {
                    path: p.to_string(),
                    err,
                })?;
                // The file is named, not an override's own mistake.
                Self::from_toml_str_within(&text, overrides, limits).map_err(|err| match err {
                    e @ (ScenarioError::OverrideSyntax(_) | ScenarioError::OverridePath { .. }) => {
                        e
                    }
                    err => ScenarioError::InFile {
                        path: p.to_string(),
                        err: Box::new(err),
                    },
                })
            }
        }
    }

    /// Canonical TOML of the resolved scenario (what a digest is taken over).
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("scenario serializes")
    }

    /// FNV-1a 64-bit digest of the canonical TOML: the same scenario gives the
    /// same digest on every machine (no hash-map order, no randomness).
    pub fn digest(&self) -> String {
        let h = digest::fnv1a(self.to_toml_string().as_bytes(), digest::FNV_OFFSET);
        format!("{h:016x}")
    }

    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validate_within(&Limits::default())
    }

    /// Range checks, then (when they pass) the work against `limits`.
    pub fn validate_within(&self, limits: &Limits) -> Result<(), ScenarioError> {
        let mut issues = validate::check(self);
        if issues.is_empty() {
            issues = self.over_budget(limits);
        }
        if issues.is_empty() {
            Ok(())
        } else {
            Err(ScenarioError::Invalid(issues))
        }
    }
}

#[cfg(test)]
mod tests;
