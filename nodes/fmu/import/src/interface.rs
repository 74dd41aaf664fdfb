//! Which of an FMU's variables play which role (docs/fmi.md, "The
//! interface"), read from its model description and checked: each role's
//! variables present for j = 1…W (wheelsets) or c = 1…C (cars), Real, with
//! the causality the role needs.

use crate::mapping::{
    Mapping, CAR_CENTRE, CAR_FRONT, CAR_REAR, CONTACT_FORCE, STATIC_FORCE, WHEEL_V, WHEEL_W,
    WHEEL_X,
};
use fmi_rs::model_description::fmi2::{Causality, ModelDescription, Variability, VariableType};
use std::collections::BTreeMap;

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
    /// Per role (the order of [`crate::mapping::ROLES`]): ours = scale ×
    /// the FMU's value.
    pub scales: [f64; 8],
    /// Set before initialisation: (value reference, value) of the
    /// mapping's `[set]`, and (value reference, scenario field) of its
    /// `[parameters]`.
    pub set: Vec<(u32, f64)>,
    pub from_scenario: Vec<(u32, String)>,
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
        Self::with_mapping(md, &Mapping::default())
    }

    pub fn with_mapping(md: &ModelDescription, map: &Mapping) -> Result<Interface, String> {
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
        let count = |r: usize| {
            (1..=MAX_WHEELS + 1)
                .take_while(|&j| by_name.contains_key(map.name(r, j).as_str()))
                .count()
        };
        let wheels = count(CONTACT_FORCE);
        if wheels == 0 {
            return Err(format!(
                "no input {}: the FMU's contact forces (docs/fmi.md); name them with a mapping file (--fmu-map) if the FMU calls them otherwise",
                map.name(CONTACT_FORCE, 1)
            ));
        }
        if wheels > MAX_WHEELS {
            return Err(format!(
                "more than {MAX_WHEELS} wheelsets ({}…): not a train railcosim runs",
                map.name(CONTACT_FORCE, 1)
            ));
        }
        let cars = count(CAR_CENTRE);
        let take = |r: usize, n: usize, ok: &[Causality], what: &str| -> Result<Vec<u32>, String> {
            (1..=n)
                .map(|j| {
                    let name = map.name(r, j);
                    let Some(&(vr, causality, real, _)) = by_name.get(name.as_str()) else {
                        return Err(format!(
                            "no variable {name}: expected {n} of {} ({what}), one per {}",
                            map.names[r],
                            if (CAR_CENTRE..STATIC_FORCE).contains(&r) {
                                "car"
                            } else {
                                "wheelset"
                            }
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
                "no output {}: the car-body accelerations (docs/fmi.md)",
                map.name(CAR_CENTRE, 1)
            ));
        }
        let real_var = |name: &str, what: &str| -> Result<u32, String> {
            match by_name.get(name) {
                Some(&(vr, _, true, _)) => Ok(vr),
                Some(_) => Err(format!("{name} ({what}) is not a Real variable")),
                None => Err(format!("{what}: the FMU has no variable {name}")),
            }
        };
        let set = map
            .set
            .iter()
            .map(|(k, &v)| {
                Ok((
                    real_var(k, "set by --set fmu.NAME or the mapping's [set]")?,
                    v,
                ))
            })
            .collect::<Result<Vec<_>, String>>()?;
        let from_scenario = map
            .parameters
            .iter()
            .map(|(k, field)| Ok((real_var(k, "the mapping's [parameters]")?, field.clone())))
            .collect::<Result<Vec<_>, String>>()?;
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
            contact_force: take(CONTACT_FORCE, wheels, &[Input], "the contact forces")?,
            wheel_x: take(WHEEL_X, wheels, &[Output], "positions along the track")?,
            wheel_w: take(WHEEL_W, wheels, &[Output], "wheel displacements")?,
            wheel_v: take(WHEEL_V, wheels, &[Output], "wheel velocities")?,
            car_centre_acc: take(CAR_CENTRE, cars, &[Output], "body accelerations")?,
            car_front_acc: take(CAR_FRONT, cars, &[Output], "body accelerations")?,
            car_rear_acc: take(CAR_REAR, cars, &[Output], "body accelerations")?,
            static_contact_force: take(
                STATIC_FORCE,
                wheels,
                &[Output, CalculatedParameter],
                "the static loads",
            )?,
            parameters,
            scales: map.scales,
            set,
            from_scenario,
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
