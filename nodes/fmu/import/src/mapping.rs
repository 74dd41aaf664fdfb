//! A mapping file: how an FMU exported from another tool plays the roles of
//! docs/fmi.md without a rebuild — its own variable names for each role,
//! the scale from its values to ours (a sign for an up-positive model, a
//! unit), the scenario fields its parameters take, and values for any
//! other of its variables (`--set fmu.NAME=VALUE`).
//!
//! ```toml
//! [roles]            # "{i}": the 1-based wheelset or car
//! contact_force = "tyre_load[{i}]"
//! wheel_w = "axle_z[{i}]"
//! [scale]            # ours = scale × the FMU's (inputs: the FMU's = ours / scale)
//! wheel_w = -1.0     # the FMU measures up positive
//! wheel_v = -1.0
//! [parameters]       # an FMU parameter = a scenario field
//! "body.mass" = "train.car.body_mass_kg"
//! [set]              # an FMU variable = a value
//! "solver.tolerance" = 1e-10
//! ```

use std::collections::BTreeMap;

/// The placeholder of the index in a role's name template.
pub const INDEX: &str = "{i}";

/// The most bytes of a mapping file.
pub const MAX_MAPPING_BYTES: usize = 1 << 20;

/// The roles by their index in [`ROLES`] (and in [`Mapping::names`],
/// [`Mapping::scales`]).
pub const CONTACT_FORCE: usize = 0;
pub const WHEEL_X: usize = 1;
pub const WHEEL_W: usize = 2;
pub const WHEEL_V: usize = 3;
pub const CAR_CENTRE: usize = 4;
pub const CAR_FRONT: usize = 5;
pub const CAR_REAR: usize = 6;
pub const STATIC_FORCE: usize = 7;

/// The roles, as names in a mapping file.
pub const ROLES: [&str; 8] = [
    "contact_force",
    "wheel_x",
    "wheel_w",
    "wheel_v",
    "car_centre_acc",
    "car_front_acc",
    "car_rear_acc",
    "static_contact_force",
];

/// The defaults of docs/fmi.md, in the order of [`ROLES`].
const DEFAULTS: [&str; 8] = [
    "contact_force_n[{i}]",
    "wheel_x_m[{i}]",
    "wheel_w_m[{i}]",
    "wheel_v_ms[{i}]",
    "car_centre_acc_ms2[{i}]",
    "car_front_acc_ms2[{i}]",
    "car_rear_acc_ms2[{i}]",
    "static_contact_force_n[{i}]",
];

#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    roles: BTreeMap<String, String>,
    #[serde(default)]
    scale: BTreeMap<String, f64>,
    #[serde(default)]
    parameters: BTreeMap<String, String>,
    #[serde(default)]
    set: BTreeMap<String, f64>,
}

/// How an FMU's variables are read.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapping {
    /// Per role (the order of [`ROLES`]): the name template ("{i}" the index).
    pub names: [String; 8],
    /// Per role: ours = scale × the FMU's.
    pub scales: [f64; 8],
    /// FMU parameter → scenario field.
    pub parameters: BTreeMap<String, String>,
    /// FMU variable → value, set before initialisation.
    pub set: BTreeMap<String, f64>,
}

impl Default for Mapping {
    fn default() -> Self {
        Mapping {
            names: DEFAULTS.map(String::from),
            scales: [1.0; 8],
            parameters: BTreeMap::new(),
            set: BTreeMap::new(),
        }
    }
}

/// A role's index in [`ROLES`].
pub fn role(name: &str) -> Option<usize> {
    ROLES.iter().position(|r| *r == name)
}

impl Mapping {
    /// A mapping file's text, from `source` (named in every refusal).
    pub fn parse(text: &str, source: &str) -> Result<Mapping, String> {
        if text.len() > MAX_MAPPING_BYTES {
            return Err(format!(
                "{source}: {} bytes, more than the {MAX_MAPPING_BYTES} a mapping file may have",
                text.len()
            ));
        }
        let f: File = toml::from_str(text).map_err(|e| format!("{source}: {e}"))?;
        let mut m = Mapping::default();
        let unknown = |what: &str, k: &str| {
            format!(
                "{source}: [{what}] {k} is not a role (the roles: {})",
                ROLES.join(", ")
            )
        };
        for (k, v) in f.roles {
            let r = role(&k).ok_or_else(|| unknown("roles", &k))?;
            if !v.contains(INDEX) {
                return Err(format!(
                    "{source}: [roles] {k} = \"{v}\" has no {{i}} (the 1-based wheelset or car)"
                ));
            }
            m.names[r] = v;
        }
        for (k, v) in f.scale {
            let r = role(&k).ok_or_else(|| unknown("scale", &k))?;
            if !v.is_finite() || v == 0.0 {
                return Err(format!(
                    "{source}: [scale] {k} = {v}: must be finite and not 0"
                ));
            }
            m.scales[r] = v;
        }
        m.parameters = f.parameters;
        for (k, v) in f.set {
            m.set_value(&k, v, source)?;
        }
        Ok(m)
    }

    /// Set FMU variable `name` to `value` before initialisation.
    pub fn set_value(&mut self, name: &str, value: f64, source: &str) -> Result<(), String> {
        if !value.is_finite() {
            return Err(format!("{source}: {name} = {value}: not a finite number"));
        }
        self.set.insert(name.to_string(), value);
        Ok(())
    }

    /// The name of the `i`-th (1-based) variable of role `r`.
    pub fn name(&self, r: usize, i: usize) -> String {
        self.names[r].replace(INDEX, &i.to_string())
    }
}
