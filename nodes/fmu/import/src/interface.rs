//! Which of an FMU's variables play which role (docs/fmi.md, "The
//! interface"), read from its model description and checked: each role's
//! variables present for j = 1…W (wheelsets) or c = 1…C (cars), Real, with
//! the causality the role needs.

use fmi_rs::model_description::fmi2::{Causality, ModelDescription, Variability, VariableType};
use std::collections::BTreeMap;

/// The variable names of each role (the defaults of docs/fmi.md; a mapping
/// file may rename them).
#[derive(Debug, Clone, PartialEq)]
pub struct Roles {
    pub contact_force: String,
    pub wheel_x: String,
    pub wheel_w: String,
    pub wheel_v: String,
    pub car_centre_acc: String,
    pub car_front_acc: String,
    pub car_rear_acc: String,
    pub static_contact_force: String,
}

impl Default for Roles {
    fn default() -> Self {
        Roles {
            contact_force: "contact_force_n".into(),
            wheel_x: "wheel_x_m".into(),
            wheel_w: "wheel_w_m".into(),
            wheel_v: "wheel_v_ms".into(),
            car_centre_acc: "car_centre_acc_ms2".into(),
            car_front_acc: "car_front_acc_ms2".into(),
            car_rear_acc: "car_rear_acc_ms2".into(),
            static_contact_force: "static_contact_force_n".into(),
        }
    }
}

/// The value references of every role, front to rear.
#[derive(Debug, Clone, PartialEq)]
pub struct Interface {
    pub wheels: usize,
    pub cars: usize,
    pub contact_force: Vec<u32>,
    pub wheel_x: Vec<u32>,
    pub wheel_w: Vec<u32>,
    pub wheel_v: Vec<u32>,
    pub car_centre_acc: Vec<u32>,
    pub car_front_acc: Vec<u32>,
    pub car_rear_acc: Vec<u32>,
    pub static_contact_force: Vec<u32>,
    /// Real parameters (fixed or tunable), by name: those named like a
    /// scenario field are set from the scenario.
    pub parameters: BTreeMap<String, u32>,
    pub model_identifier: String,
    pub guid: String,
    pub can_get_and_set_state: bool,
    pub can_handle_variable_step: bool,
    /// The step size the FMU was built for (DefaultExperiment), if given.
    pub default_step_s: Option<f64>,
}

/// The most wheelsets an FMU may declare (a 100-car train).
pub const MAX_WHEELS: usize = 400;

impl Interface {
    pub fn of(md: &ModelDescription) -> Result<Interface, String> {
        Self::with_roles(md, &Roles::default())
    }

    pub fn with_roles(md: &ModelDescription, roles: &Roles) -> Result<Interface, String> {
        let cs = md
            .coSimulation
            .as_ref()
            .ok_or_else(|| "model exchange only: railcosim runs co-simulation FMUs".to_string())?;
        // name → (vr, causality, is Real)
        let by_name: BTreeMap<&str, (u32, Causality, bool, Variability)> = md
            .modelVariables
            .iter()
            .map(|v| {
                (
                    v.name.as_str(),
                    (
                        v.valueReference,
                        v.causality,
                        matches!(v.variableType, VariableType::Real { .. }),
                        v.variability,
                    ),
                )
            })
            .collect();
        let count = |base: &str| {
            (1..=MAX_WHEELS + 1)
                .take_while(|j| by_name.contains_key(format!("{base}[{j}]").as_str()))
                .count()
        };
        let wheels = count(&roles.contact_force);
        if wheels == 0 {
            return Err(format!(
                "no input {}[1]: the FMU's contact forces (docs/fmi.md); name them with a mapping file if the FMU calls them otherwise",
                roles.contact_force
            ));
        }
        if wheels > MAX_WHEELS {
            return Err(format!(
                "more than {MAX_WHEELS} wheelsets ({}[…]): not a train railcosim runs",
                roles.contact_force
            ));
        }
        let cars = count(&roles.car_centre_acc);
        let take =
            |base: &str, n: usize, ok: &[Causality], what: &str| -> Result<Vec<u32>, String> {
                (1..=n)
                    .map(|j| {
                        let name = format!("{base}[{j}]");
                        let Some(&(vr, causality, real, _)) = by_name.get(name.as_str()) else {
                            return Err(format!(
                            "no variable {name}: expected {n} of {base}[…] ({what}), one per {}",
                            if n == cars { "car" } else { "wheelset" }
                        ));
                        };
                        if !real {
                            return Err(format!("{name} is not a Real variable"));
                        }
                        if !ok.contains(&causality) {
                            return Err(format!(
                                "{name} has causality {causality:?}; expected {} ({what})",
                                ok.iter()
                                    .map(|c| format!("{c:?}"))
                                    .collect::<Vec<_>>()
                                    .join(" or ")
                            ));
                        }
                        Ok(vr)
                    })
                    .collect()
            };
        use Causality::{CalculatedParameter, Input, Output};
        if cars == 0 {
            return Err(format!(
                "no output {}[1]: the car-body accelerations (docs/fmi.md)",
                roles.car_centre_acc
            ));
        }
        let parameters = md
            .modelVariables
            .iter()
            .filter(|v| {
                v.causality == Causality::Parameter
                    && matches!(v.variableType, VariableType::Real { .. })
                    && matches!(v.variability, Variability::Fixed | Variability::Tunable)
            })
            .map(|v| (v.name.clone(), v.valueReference))
            .collect();
        Ok(Interface {
            wheels,
            cars,
            contact_force: take(&roles.contact_force, wheels, &[Input], "the contact forces")?,
            wheel_x: take(
                &roles.wheel_x,
                wheels,
                &[Output],
                "positions along the track",
            )?,
            wheel_w: take(&roles.wheel_w, wheels, &[Output], "wheel displacements")?,
            wheel_v: take(&roles.wheel_v, wheels, &[Output], "wheel velocities")?,
            car_centre_acc: take(&roles.car_centre_acc, cars, &[Output], "body accelerations")?,
            car_front_acc: take(&roles.car_front_acc, cars, &[Output], "body accelerations")?,
            car_rear_acc: take(&roles.car_rear_acc, cars, &[Output], "body accelerations")?,
            static_contact_force: take(
                &roles.static_contact_force,
                wheels,
                &[Output, CalculatedParameter],
                "the static loads",
            )?,
            parameters,
            model_identifier: cs.modelIdentifier.clone(),
            guid: md.guid.clone(),
            can_get_and_set_state: cs.canGetAndSetFMUstate,
            can_handle_variable_step: cs.canHandleVariableCommunicationStepSize,
            default_step_s: md
                .defaultExperiment
                .as_ref()
                .and_then(|d| d.stepSize.as_deref())
                .and_then(|s| s.trim().parse().ok()),
        })
    }
}
