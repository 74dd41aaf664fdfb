//! One FMU instance as plain Rust: the FMI 2.0 co-simulation state machine
//! (instantiated → initialisation → stepping) over one of our vehicle
//! models. The C API of `ffi` is a thin shell around it, so the machine is
//! tested without loading a library.

use crate::description::{Layout, Role};
use railcosim_coupling::{CarAcceleration, WheelState};
use railcosim_scenario::{CarRange, Scenario, VehicleKind};
use railcosim_vehicle::{Sks300Train, SprungMasses, VehicleError, VehicleModel};
use std::any::Any;

/// Why a call is refused (the FMU answers fmi2Error and logs this).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InstanceError {
    #[error("resources/scenario.toml: {0}")]
    Scenario(String),
    #[error("GUID {got} is not this FMU's ({want})")]
    Guid { got: String, want: String },
    #[error("{call} is not allowed {state}")]
    State {
        call: &'static str,
        state: &'static str,
    },
    #[error("value reference {vr} is not a variable of this FMU")]
    NoVariable { vr: u32 },
    #[error("value reference {vr} ({what}) cannot be set {state}")]
    NotSettable {
        vr: u32,
        what: &'static str,
        state: &'static str,
    },
    #[error("parameter {name} = {value}: not a finite number")]
    BadParameter { name: String, value: f64 },
    #[error("doStep from t = {t_s} s: the FMU is at t = {at_s} s")]
    Time { t_s: f64, at_s: f64 },
    #[error("doStep of {h_s} s: this FMU steps at the scenario's dt = {dt_s} s only")]
    StepSize { h_s: f64, dt_s: f64 },
    #[error("the vehicle model: {0}")]
    Model(#[from] VehicleError),
    #[error("the FMU state does not belong to this instance")]
    ForeignState,
}

/// A vehicle model with its current state, behind one interface.
trait Stepper {
    fn static_forces(&self) -> Vec<f64>;
    fn step(&mut self, forces_n: &[f64]) -> Result<(), VehicleError>;
    fn wheels(&self) -> Vec<WheelState>;
    fn cars(&self) -> Vec<CarAcceleration>;
    fn save(&self) -> Box<dyn Any>;
    fn restore(&mut self, s: &dyn Any) -> bool;
    /// A saved state as bytes (bincode of the model's state), and back.
    fn encode(&self, s: &dyn Any) -> Option<Vec<u8>>;
    fn decode(&self, bytes: &[u8]) -> Option<Box<dyn Any>>;
}

struct Live<M: VehicleModel> {
    model: M,
    state: M::State,
}

impl<M: VehicleModel> Stepper for Live<M>
where
    M::State: 'static + serde::Serialize + serde::de::DeserializeOwned,
{
    fn encode(&self, s: &dyn Any) -> Option<Vec<u8>> {
        let s = s.downcast_ref::<M::State>()?;
        bincode::serde::encode_to_vec(s, bincode::config::standard()).ok()
    }
    fn decode(&self, bytes: &[u8]) -> Option<Box<dyn Any>> {
        let limit = bincode::config::standard().with_limit::<{ MAX_STATE_BYTES }>();
        let (s, used): (M::State, usize) = bincode::serde::decode_from_slice(bytes, limit).ok()?;
        (used == bytes.len()).then(|| Box::new(s) as Box<dyn Any>)
    }
    fn static_forces(&self) -> Vec<f64> {
        self.model.static_contact_forces()
    }
    fn step(&mut self, forces_n: &[f64]) -> Result<(), VehicleError> {
        self.state = self.model.advance(&self.state, forces_n)?;
        Ok(())
    }
    fn wheels(&self) -> Vec<WheelState> {
        self.model.wheels(&self.state)
    }
    fn cars(&self) -> Vec<CarAcceleration> {
        self.model.car_accelerations(&self.state)
    }
    fn save(&self) -> Box<dyn Any> {
        Box::new(self.state.clone())
    }
    fn restore(&mut self, s: &dyn Any) -> bool {
        match s.downcast_ref::<M::State>() {
            Some(s) => {
                self.state = s.clone();
                true
            }
            None => false,
        }
    }
}

/// The most bytes of a serialized FMU state this FMU reads (a 100-car
/// train's is ~100 kB).
pub const MAX_STATE_BYTES: usize = 64 << 20;

fn live<M: VehicleModel + 'static>(model: M) -> Box<dyn Stepper>
where
    M::State: 'static + serde::Serialize + serde::de::DeserializeOwned,
{
    let state = model.initial_state();
    Box::new(Live { model, state })
}

/// The vehicles an FMU can carry: those whose wheels answer forces with
/// displacements (a moving force prescribes its force: it has no place in
/// this interface).
pub fn exportable(kind: VehicleKind) -> Result<(), String> {
    match kind {
        VehicleKind::Sks300 | VehicleKind::SprungMass => Ok(()),
        VehicleKind::MovingForce => Err(
            "a moving-force vehicle prescribes its contact forces; an FMU of docs/fmi.md answers forces with displacements (export sks300 or sprung-mass)"
                .into(),
        ),
    }
}

fn build(s: &Scenario) -> Result<Box<dyn Stepper>, InstanceError> {
    let cars = CarRange::all(s);
    exportable(s.train.model).map_err(InstanceError::Scenario)?;
    Ok(match s.train.model {
        VehicleKind::Sks300 => live(Sks300Train::for_cars(s, cars)?),
        _ => live(SprungMasses::for_cars(s, cars)?),
    })
}

/// A saved FMU state: the model's state, the time and the inputs.
pub struct Saved {
    model: Box<dyn Any>,
    step: u64,
    inputs: Vec<f64>,
}

enum Phase {
    Instantiated,
    Initialising,
    Stepping(Box<dyn Stepper>),
    Terminated,
}

impl Phase {
    fn name(&self) -> &'static str {
        match self {
            Phase::Instantiated => "before initialisation",
            Phase::Initialising => "in initialisation mode",
            Phase::Stepping(_) => "after initialisation",
            Phase::Terminated => "after terminate",
        }
    }
}

pub struct Instance {
    text: String,
    layout: Layout,
    dt_s: f64,
    /// The parameters' values (as set, else the scenario's).
    parameters: Vec<f64>,
    /// `railcosim.linear_equivalent` as set.
    linear_equivalent: f64,
    inputs: Vec<f64>,
    statics: Vec<f64>,
    step: u64,
    phase: Phase,
}

impl Instance {
    /// An instance of the FMU whose scenario is `text` (its resources'
    /// scenario.toml), asked for with `guid`.
    pub fn new(text: &str, guid: &str) -> Result<Instance, InstanceError> {
        let s = Scenario::from_toml_str(text, &[])
            .map_err(|e| InstanceError::Scenario(e.to_string()))?;
        let want = crate::description::guid(&s);
        if guid != want {
            return Err(InstanceError::Guid {
                got: guid.into(),
                want,
            });
        }
        exportable(s.train.model).map_err(InstanceError::Scenario)?;
        let layout = Layout::of(&s);
        let statics = vec![s.static_axle_load_n(); layout.wheels];
        Ok(Instance {
            text: text.into(),
            parameters: layout.parameters.iter().map(|p| p.1).collect(),
            linear_equivalent: 0.0,
            inputs: statics.clone(),
            statics,
            dt_s: s.run.dt_s,
            layout,
            step: 0,
            phase: Phase::Instantiated,
        })
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    pub fn enter_initialisation(&mut self) -> Result<(), InstanceError> {
        match self.phase {
            Phase::Instantiated => {
                self.phase = Phase::Initialising;
                Ok(())
            }
            _ => Err(self.wrong("fmi2EnterInitializationMode")),
        }
    }

    /// Builds the model from the scenario with the parameters as set.
    pub fn exit_initialisation(&mut self) -> Result<(), InstanceError> {
        if !matches!(self.phase, Phase::Initialising) {
            return Err(self.wrong("fmi2ExitInitializationMode"));
        }
        let overrides: Vec<String> = self
            .layout
            .parameters
            .iter()
            .zip(&self.parameters)
            .map(|((name, _), v)| format!("{name}={v:?}"))
            .chain((self.linear_equivalent != 0.0).then(|| "train.suspension=1".to_string()))
            .collect();
        let s = Scenario::from_toml_str(&self.text, &overrides)
            .map_err(|e| InstanceError::Scenario(e.to_string()))?;
        let model = build(&s)?;
        self.statics = model.static_forces();
        self.phase = Phase::Stepping(model);
        Ok(())
    }

    pub fn terminate(&mut self) -> Result<(), InstanceError> {
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// Back to the state after instantiation.
    pub fn reset(&mut self) {
        self.parameters = self.layout.parameters.iter().map(|p| p.1).collect();
        self.linear_equivalent = 0.0;
        self.inputs = self.statics.clone();
        self.step = 0;
        self.phase = Phase::Instantiated;
    }

    fn wrong(&self, call: &'static str) -> InstanceError {
        InstanceError::State {
            call,
            state: self.phase.name(),
        }
    }

    pub fn get_real(&self, vr: u32) -> Result<f64, InstanceError> {
        let (role, i) = self
            .layout
            .role(vr)
            .ok_or(InstanceError::NoVariable { vr })?;
        let model = match &self.phase {
            Phase::Stepping(m) => Some(m),
            _ => None,
        };
        let wheel = |f: fn(&WheelState) -> f64| -> Result<f64, InstanceError> {
            match model {
                Some(m) => Ok(f(&m.wheels()[i])),
                None => Err(self.wrong("fmi2GetReal of an output")),
            }
        };
        let car = |f: fn(&CarAcceleration) -> f64| -> Result<f64, InstanceError> {
            match model {
                Some(m) => Ok(f(&m.cars()[i])),
                None => Err(self.wrong("fmi2GetReal of an output")),
            }
        };
        match role {
            Role::ContactForce => Ok(self.inputs[i]),
            Role::WheelX => wheel(|w| w.x_m),
            Role::WheelW => wheel(|w| w.w_m),
            Role::WheelV => wheel(|w| w.v_ms),
            Role::CarCentreAcc => car(|c| c.centre_ms2),
            Role::CarFrontAcc => car(|c| c.front_ms2),
            Role::CarRearAcc => car(|c| c.rear_ms2),
            Role::StaticContactForce => Ok(self.statics[i]),
            Role::LinearEquivalent => Ok(self.linear_equivalent),
            Role::Parameter(p) => Ok(self.parameters[p]),
        }
    }

    /// All outputs at once (the importer's hot path through fmi2GetReal
    /// asks for many value references; the model is read once per call).
    pub fn get_reals(&self, vrs: &[u32], out: &mut [f64]) -> Result<(), InstanceError> {
        if let Phase::Stepping(m) = &self.phase {
            let (wheels, cars) = (m.wheels(), m.cars());
            for (vr, o) in vrs.iter().zip(out.iter_mut()) {
                let (role, i) = self
                    .layout
                    .role(*vr)
                    .ok_or(InstanceError::NoVariable { vr: *vr })?;
                *o = match role {
                    Role::WheelX => wheels[i].x_m,
                    Role::WheelW => wheels[i].w_m,
                    Role::WheelV => wheels[i].v_ms,
                    Role::CarCentreAcc => cars[i].centre_ms2,
                    Role::CarFrontAcc => cars[i].front_ms2,
                    Role::CarRearAcc => cars[i].rear_ms2,
                    _ => self.get_real(*vr)?,
                };
            }
            return Ok(());
        }
        for (vr, o) in vrs.iter().zip(out.iter_mut()) {
            *o = self.get_real(*vr)?;
        }
        Ok(())
    }

    pub fn set_real(&mut self, vr: u32, value: f64) -> Result<(), InstanceError> {
        let (role, i) = self
            .layout
            .role(vr)
            .ok_or(InstanceError::NoVariable { vr })?;
        match role {
            Role::ContactForce => {
                self.inputs[i] = value;
                Ok(())
            }
            Role::LinearEquivalent | Role::Parameter(_) => {
                if !matches!(self.phase, Phase::Instantiated | Phase::Initialising) {
                    return Err(InstanceError::NotSettable {
                        vr,
                        what: "a fixed parameter",
                        state: self.phase.name(),
                    });
                }
                let name = match role {
                    Role::Parameter(p) => self.layout.parameters[p].0.clone(),
                    _ => crate::description::LINEAR_EQUIVALENT.to_string(),
                };
                if !value.is_finite() {
                    return Err(InstanceError::BadParameter { name, value });
                }
                match role {
                    Role::Parameter(p) => self.parameters[p] = value,
                    _ => self.linear_equivalent = value,
                }
                Ok(())
            }
            _ => Err(InstanceError::NotSettable {
                vr,
                what: "an output",
                state: "ever",
            }),
        }
    }

    /// One step from `t_s` of `h_s`: the model advances under the inputs
    /// (the contact forces at t + h).
    pub fn do_step(&mut self, t_s: f64, h_s: f64) -> Result<(), InstanceError> {
        let at_s = self.step as f64 * self.dt_s;
        let dt_s = self.dt_s;
        // The importer's clock may drift from n·dt in the last bits.
        if (t_s - at_s).abs() > 1e-9 * dt_s.max(at_s) {
            return Err(InstanceError::Time { t_s, at_s });
        }
        if (h_s - dt_s).abs() > 1e-12 * dt_s {
            return Err(InstanceError::StepSize { h_s, dt_s });
        }
        let Phase::Stepping(m) = &mut self.phase else {
            return Err(self.wrong("fmi2DoStep"));
        };
        m.step(&self.inputs)?;
        self.step += 1;
        Ok(())
    }

    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.dt_s
    }

    pub fn save(&self) -> Result<Saved, InstanceError> {
        match &self.phase {
            Phase::Stepping(m) => Ok(Saved {
                model: m.save(),
                step: self.step,
                inputs: self.inputs.clone(),
            }),
            _ => Err(self.wrong("fmi2GetFMUstate")),
        }
    }

    /// A saved state as bytes: the step, the inputs, the model's state.
    pub fn serialize(&self, s: &Saved) -> Result<Vec<u8>, InstanceError> {
        let Phase::Stepping(m) = &self.phase else {
            return Err(self.wrong("fmi2SerializeFMUstate"));
        };
        let model = m.encode(&*s.model).ok_or(InstanceError::ForeignState)?;
        let head = (s.step, s.inputs.clone(), model);
        bincode::serde::encode_to_vec(&head, bincode::config::standard())
            .map_err(|_| InstanceError::ForeignState)
    }

    /// A state from the bytes of [`Instance::serialize`] (of this FMU).
    pub fn deserialize(&self, bytes: &[u8]) -> Result<Saved, InstanceError> {
        let Phase::Stepping(m) = &self.phase else {
            return Err(self.wrong("fmi2DeSerializeFMUstate"));
        };
        let limit = bincode::config::standard().with_limit::<{ MAX_STATE_BYTES }>();
        let ((step, inputs, model), used): ((u64, Vec<f64>, Vec<u8>), usize) =
            bincode::serde::decode_from_slice(bytes, limit)
                .map_err(|_| InstanceError::ForeignState)?;
        if used != bytes.len() || inputs.len() != self.inputs.len() {
            return Err(InstanceError::ForeignState);
        }
        Ok(Saved {
            model: m.decode(&model).ok_or(InstanceError::ForeignState)?,
            step,
            inputs,
        })
    }

    pub fn restore(&mut self, s: &Saved) -> Result<(), InstanceError> {
        let Phase::Stepping(m) = &mut self.phase else {
            return Err(self.wrong("fmi2SetFMUstate"));
        };
        if !m.restore(&*s.model) {
            return Err(InstanceError::ForeignState);
        }
        self.step = s.step;
        self.inputs.clone_from(&s.inputs);
        Ok(())
    }
}
