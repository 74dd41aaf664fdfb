//! An FMU instance behind the coupling master's advance/commit interface.
//!
//! The serial-implicit iterations advance from the committed state: the
//! state is saved (fmi2GetFMUstate) at each commit and restored
//! (fmi2SetFMUstate) before every advance, so the same request always gives
//! the same answer. The inputs set before `doStep(t, h)` are the contact
//! forces at t + h; the outputs read after it are the states at t + h.

use crate::mapping::{
    CAR_CENTRE, CAR_FRONT, CAR_REAR, CONTACT_FORCE, STATIC_FORCE, WHEEL_V, WHEEL_W, WHEEL_X,
};
use crate::{FmuError, FmuFile};
use fmi_rs::fmi2::log::Logger;
use fmi_rs::fmi2::types::{fmi2FMUstate, fmi2Status, fmi2True};
use fmi_rs::fmi2::{CS, FMU2};
use railcosim_coupling::{
    AffineResponse, CarAcceleration, ParticipantError, VehicleParticipant, WheelState,
};
use railcosim_scenario::{CarRange, Scenario};
use std::sync::{Arc, Mutex};

mod explicit;
mod response;
use explicit::Explicit;
#[cfg(test)]
pub(crate) use response::blocks_of;
pub use response::LINEAR_EQUIVALENT;
use response::{linear, response_of, IMPULSE_N, PROBE_RATIO, PROBE_STEPS};

/// The FMU's log messages, the last few kept for the error that follows.
#[derive(Default)]
struct Messages(Mutex<Vec<String>>);

impl Logger for Messages {
    fn log_call(&self, _status: fmi2Status, _message: &str) {}
    fn log_message(&self, status: fmi2Status, category: &str, message: &str) {
        if let Ok(mut m) = self.0.lock() {
            if m.len() == 8 {
                m.remove(0);
            }
            m.push(format!("[{status:?}] [{category}] {}", message.trim_end()));
        }
    }
}

impl Messages {
    fn last(&self) -> String {
        self.0
            .lock()
            .map(|m| {
                if m.is_empty() {
                    String::new()
                } else {
                    format!(" (the FMU said: {})", m.join("; "))
                }
            })
            .unwrap_or_default()
    }
}

/// One instance of an FMU as a vehicle participant.
pub struct FmuVehicle {
    // Field order: the instance is freed before the unpacked files go.
    fmu: Arc<FMU2<CS>>,
    committed: fmi2FMUstate,
    file: Arc<FmuFile>,
    messages: Arc<Messages>,
    name: String,
    dt_s: f64,
    /// Steps committed.
    step: u64,
    statics: Vec<f64>,
    committed_wheels: Vec<WheelState>,
    response: Option<AffineResponse>,
    /// Car accelerations of the last advance's steps, and whether the FMU
    /// stands at that advance's end.
    pending_cars: Vec<Vec<CarAcceleration>>,
    pending_last: Option<Vec<WheelState>>,
    at_pending_end: bool,
    committed_cars: Option<Vec<Vec<CarAcceleration>>>,
    /// Scratch: outputs of one step, in the order of `outputs`.
    outputs: Vec<u32>,
    values: Vec<f64>,
    /// Some: coupled explicitly.
    explicit: Option<Explicit>,
}

impl Drop for FmuVehicle {
    fn drop(&mut self) {
        if !self.committed.is_null() {
            let _ = self.fmu.freeFMUstate(&mut self.committed);
        }
    }
}

impl FmuFile {
    /// Instantiate the FMU for the cars `cars` of scenario `s`: set its
    /// scenario parameters, initialise it, check its wheels against the
    /// train's geometry and measure its affine response over `lags` steps.
    pub fn vehicle(self, s: &Scenario, cars: CarRange) -> Result<FmuVehicle, FmuError> {
        self.vehicle_with(s, cars, false)
    }

    /// As [`FmuFile::vehicle`]; `explicit`: couple it explicitly (stepped
    /// once per window, no state get/set, no response).
    pub fn vehicle_with(
        self,
        s: &Scenario,
        cars: CarRange,
        explicit: bool,
    ) -> Result<FmuVehicle, FmuError> {
        let fmu_name = self.name();
        let i = self.interface.clone();
        let bad = |message: String| FmuError::Scenario {
            fmu: fmu_name.clone(),
            message,
        };
        if i.wheels != 4 * cars.count() || i.cars != cars.count() {
            return Err(bad(format!(
                "it has {} wheelsets and {} cars; the train's cars {}-{} have {} and {}",
                i.wheels,
                i.cars,
                cars.first,
                cars.last,
                4 * cars.count(),
                cars.count()
            )));
        }
        if !i.can_get_and_set_state && !explicit {
            return Err(FmuError::File {
                fmu: fmu_name,
                message: "canGetAndSetFMUstate is false: the implicit coupling advances every iteration from the committed state, which needs fmi2GetFMUstate/fmi2SetFMUstate; such an FMU can only be coupled explicitly (--fmu-explicit --in-process: stepped once per window, its coupling residual reported; docs/fmi.md)".into(),
            });
        }
        let dt_s = s.run.dt_s;
        if !i.can_handle_variable_step {
            if let Some(h) = i.default_step_s {
                if (h - dt_s).abs() > 1e-12 * dt_s {
                    return Err(bad(format!(
                        "it steps at {h} s only (canHandleVariableCommunicationStepSize is false, DefaultExperiment stepSize {h}); the scenario's run.dt_s is {dt_s} s"
                    )));
                }
            }
        }
        let file = Arc::new(self);
        let mut v = FmuVehicle::instantiate(file.clone(), s, None)?;
        v.check_geometry(s, cars)?;
        if explicit {
            v.explicit = Some(Explicit::default());
            return Ok(v);
        }
        let lags = 2 * s.coupling.window_steps;
        let exact = linear(&v.probe(IMPULSE_N)?, &v.probe(PROBE_RATIO * IMPULSE_N)?);
        // An FMU that offers its equivalent linear model (docs/fmi.md)
        // gives the response of that model, as our Berg rubber cars do;
        // else its own.
        let h = match file.interface.parameters.contains_key(LINEAR_EQUIVALENT) {
            true => FmuVehicle::instantiate(file.clone(), s, Some((LINEAR_EQUIVALENT, 1.0)))?
                .measure(lags, IMPULSE_N)?,
            false => v.measure(lags, IMPULSE_N)?,
        };
        v.restore_committed()?;
        v.response = Some(response_of(&h, file.interface.wheels, lags, exact));
        Ok(v)
    }
}

impl FmuVehicle {
    /// A new instance of `file`, initialised for scenario `s` (with
    /// `extra` set after the scenario's parameters), its state saved.
    fn instantiate(
        file: Arc<FmuFile>,
        s: &Scenario,
        extra: Option<(&str, f64)>,
    ) -> Result<FmuVehicle, FmuError> {
        let i = file.interface.clone();
        if crate::python::is_python_fmu(file.dir.path()) {
            let lib = crate::python::ensure_loaded().map_err(|m| FmuError::File {
                fmu: file.name(),
                message: format!("a pythonfmu FMU needs libpython in the process: {m}"),
            })?;
            tracing::info!(fmu = %file.name(), libpython = %lib.display(), "a pythonfmu FMU: libpython loaded first (RTLD_GLOBAL)");
        }
        let messages = Arc::new(Messages::default());
        let cs = file
            .description
            .coSimulation
            .as_ref()
            .expect("checked when opened");
        let fmu = FMU2::<CS>::new(
            file.dir.path(),
            &i.model_identifier,
            if extra.is_some() {
                "railcosim-twin"
            } else {
                "railcosim"
            },
            &i.guid,
            false,
            false,
            false,
            messages.clone(),
            !cs.canNotUseMemoryManagementFunctions,
        )
        .map_err(|e| FmuError::Call {
            fmu: file.name(),
            call: "loading and fmi2Instantiate".into(),
            status: "an error".into(),
            detail: format!(": {e}{}", messages.last()),
        })?;
        let mut v = FmuVehicle {
            fmu,
            committed: std::ptr::null_mut(),
            name: format!("fmu {}", file.model_name()),
            file,
            messages,
            dt_s: s.run.dt_s,
            step: 0,
            statics: Vec::new(),
            committed_wheels: Vec::new(),
            response: None,
            pending_cars: Vec::new(),
            pending_last: None,
            at_pending_end: false,
            committed_cars: None,
            outputs: [&i.wheel_x, &i.wheel_w, &i.wheel_v]
                .into_iter()
                .chain([&i.car_centre_acc, &i.car_front_acc, &i.car_rear_acc])
                .flatten()
                .copied()
                .collect(),
            values: Vec::new(),
            explicit: None,
        };
        v.values = vec![0.0; v.outputs.len()];
        v.initialise(s, extra)?;
        Ok(v)
    }

    fn check(&self, call: &str, status: fmi2Status) -> Result<(), FmuError> {
        match status {
            fmi2Status::Ok | fmi2Status::Warning => Ok(()),
            s => Err(FmuError::Call {
                fmu: self.file.name(),
                call: call.into(),
                status: format!("{s:?}"),
                detail: self.messages.last(),
            }),
        }
    }

    fn initialise(&mut self, s: &Scenario, extra: Option<(&str, f64)>) -> Result<(), FmuError> {
        self.check(
            "fmi2SetupExperiment",
            self.fmu.setupExperiment(None, 0.0, None),
        )?;
        self.check(
            "fmi2EnterInitializationMode",
            self.fmu.enterInitializationMode(),
        )?;
        // Parameters named like a scenario field take the scenario's value;
        // the FMU's other variables are left alone.
        let mut fields = scenario_numbers(s);
        if let Some((name, x)) = extra {
            fields.insert(name.to_string(), x);
        }
        for (name, &vr) in &self.file.interface.parameters {
            if let Some(&x) = fields.get(name.as_str()) {
                self.check(
                    &format!("fmi2SetReal of parameter {name}"),
                    self.fmu.setReal(&[vr], &[x]),
                )?;
            }
        }
        // Then the mapping's: its [parameters] from the scenario, its [set]
        // (and --set fmu.NAME=VALUE) as given.
        for (vr, field) in &self.file.interface.from_scenario {
            let Some(&x) = fields.get(field.as_str()) else {
                return Err(FmuError::Scenario {
                    fmu: self.file.name(),
                    message: format!(
                        "the mapping's [parameters] names {field}, which is not a number of the scenario"
                    ),
                });
            };
            self.check(
                &format!("fmi2SetReal of value reference {vr} (from {field})"),
                self.fmu.setReal(&[*vr], &[x]),
            )?;
        }
        for (vr, x) in &self.file.interface.set {
            self.check(
                &format!("fmi2SetReal of value reference {vr} (--set fmu.…)"),
                self.fmu.setReal(&[*vr], &[*x]),
            )?;
        }
        self.check(
            "fmi2ExitInitializationMode",
            self.fmu.exitInitializationMode(),
        )?;
        let i = &self.file.interface;
        let mut statics = vec![0.0; i.wheels];
        self.check(
            "fmi2GetReal of static_contact_force_n",
            self.fmu.getReal(&i.static_contact_force, &mut statics),
        )?;
        if let Some(j) = statics.iter().position(|f| !f.is_finite()) {
            return Err(FmuError::Scenario {
                fmu: self.file.name(),
                message: format!("static_contact_force_n[{}] is {}", j + 1, statics[j]),
            });
        }
        let scale = i.scales[STATIC_FORCE];
        statics.iter_mut().for_each(|f| *f *= scale);
        self.statics = statics.clone();
        self.committed_wheels = self.read_step(&statics)?.0;
        if self.file.interface.can_get_and_set_state {
            let status = self.fmu.getFMUstate(&mut self.committed);
            self.check("fmi2GetFMUstate", status)?;
        }
        Ok(())
    }

    /// Every wheelset at t = 0 where the scenario's train puts it.
    fn check_geometry(&self, s: &Scenario, cars: CarRange) -> Result<(), FmuError> {
        let offsets = s.axle_offsets_of_m(cars);
        for (j, w) in self.committed_wheels.iter().enumerate() {
            let want = s.front_axle_start_m() - offsets[j];
            if (w.x_m - want).abs() > 1e-9 * want.abs().max(1.0) {
                return Err(FmuError::Scenario {
                    fmu: self.file.name(),
                    message: format!(
                        "wheel_x_m[{}] = {} m at t = 0; the scenario's train has that wheelset at {want} m (check run.approach_m, train.car_spacing_m and the car's lengths)",
                        j + 1,
                        w.x_m
                    ),
                });
            }
        }
        Ok(())
    }

    /// The outputs after a step taken under `forces`: the wheels (with the
    /// forces they were advanced with) and the cars.
    fn read_step(
        &mut self,
        forces: &[f64],
    ) -> Result<(Vec<WheelState>, Vec<CarAcceleration>), FmuError> {
        let status = self.fmu.getReal(&self.outputs, &mut self.values);
        self.check("fmi2GetReal of the outputs", status)?;
        let (n, c) = (self.file.interface.wheels, self.file.interface.cars);
        // The mapping's scales (1: the FMU speaks docs/fmi.md; exact).
        let sc = self.file.interface.scales;
        let v = &self.values;
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            return Err(FmuError::Call {
                fmu: self.file.name(),
                call: "fmi2GetReal of the outputs".into(),
                status: "fmi2OK".into(),
                detail: format!(": value reference {} is {}", self.outputs[k], v[k]),
            });
        }
        let wheels = (0..n)
            .map(|j| WheelState {
                x_m: sc[WHEEL_X] * v[j],
                w_m: sc[WHEEL_W] * v[n + j],
                v_ms: sc[WHEEL_V] * v[2 * n + j],
                prescribed_force_n: None,
                assumed_force_n: forces[j],
                compliance_m_per_n: 0.0,
            })
            .collect();
        let b = 3 * n;
        let cars = (0..c)
            .map(|k| CarAcceleration {
                centre_ms2: sc[CAR_CENTRE] * v[b + k],
                front_ms2: sc[CAR_FRONT] * v[b + c + k],
                rear_ms2: sc[CAR_REAR] * v[b + 2 * c + k],
            })
            .collect();
        Ok((wheels, cars))
    }

    /// One step from committed step `n` under the forces at n + 1.
    fn step(
        &mut self,
        n: u64,
        forces: &[f64],
    ) -> Result<(Vec<WheelState>, Vec<CarAcceleration>), FmuError> {
        let i = &self.file.interface;
        if forces.len() != i.wheels {
            return Err(FmuError::Call {
                fmu: self.file.name(),
                call: "fmi2SetReal of contact_force_n".into(),
                status: "not called".into(),
                detail: format!(": {} forces for {} wheelsets", forces.len(), i.wheels),
            });
        }
        let status = if i.scales[CONTACT_FORCE] == 1.0 {
            self.fmu.setReal(&i.contact_force, forces)
        } else {
            let f: Vec<f64> = forces.iter().map(|f| f / i.scales[CONTACT_FORCE]).collect();
            self.fmu.setReal(&i.contact_force, &f)
        };
        self.check("fmi2SetReal of contact_force_n", status)?;
        let t = n as f64 * self.dt_s;
        self.check(
            &format!("fmi2DoStep(t = {t} s)"),
            self.fmu.doStep(t, self.dt_s, fmi2True),
        )?;
        self.read_step(forces)
    }

    fn restore_committed(&mut self) -> Result<(), FmuError> {
        self.at_pending_end = false;
        self.pending_last = None;
        self.check("fmi2SetFMUstate", self.fmu.setFMUstate(self.committed))
    }

    /// The window's steps from the committed state.
    fn run(&mut self, forces: &[Vec<f64>]) -> Result<Vec<Vec<WheelState>>, FmuError> {
        self.restore_committed()?;
        self.pending_cars.clear();
        let mut out = Vec::with_capacity(forces.len());
        for (k, f) in forces.iter().enumerate() {
            let (w, c) = self.step(self.step + k as u64, f)?;
            out.push(w);
            self.pending_cars.push(c);
        }
        self.at_pending_end = !forces.is_empty();
        self.pending_last = out.last().cloned();
        Ok(out)
    }

    /// The wheel displacements over [`PROBE_STEPS`] from the state after
    /// initialisation under the static loads plus `amplitude` times a
    /// pattern that differs by wheelset and step (every mode excited).
    fn probe(&mut self, amplitude: f64) -> Result<Vec<f64>, FmuError> {
        self.restore_committed()?;
        let rest = self.statics.clone();
        let mut out = Vec::new();
        for n in 0..PROBE_STEPS {
            let f: Vec<f64> = rest
                .iter()
                .enumerate()
                .map(|(j, f)| f + amplitude * (0.37 * (n as f64 + 1.0) + 1.3 * j as f64).sin())
                .collect();
            out.extend(self.step(n, &f)?.0.iter().map(|w| w.w_m));
        }
        Ok(out)
    }

    /// The Markov parameters from the state after initialisation, full
    /// W × W per lag (h[l][r][c]): the responses to an impulse of
    /// `amplitude` on each wheelset in turn, as our own models measure
    /// theirs.
    fn measure(&mut self, lags: usize, amplitude: f64) -> Result<Vec<f64>, FmuError> {
        let n = self.file.interface.wheels;
        let rest = self.statics.clone();
        let mut h = vec![0.0; lags * n * n];
        for c in 0..n {
            self.restore_committed()?;
            let mut kick = rest.clone();
            kick[c] += amplitude;
            let du = kick[c] - rest[c];
            for l in 0..lags {
                let (w, _) = self.step(l as u64, if l == 0 { &kick } else { &rest })?;
                for r in 0..n {
                    h[l * n * n + r * n + c] = w[r].w_m / du;
                }
            }
        }
        Ok(h)
    }

    fn fail(&self, e: FmuError) -> ParticipantError {
        ParticipantError::model(&self.name, e.to_string())
    }
}

/// Every number of the scenario by its field name (`run.speed_kmh`, …).
fn scenario_numbers(s: &Scenario) -> std::collections::BTreeMap<String, f64> {
    fn walk(prefix: &str, v: &toml::Value, out: &mut std::collections::BTreeMap<String, f64>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let name = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&name, v, out);
                }
            }
            toml::Value::Float(x) => {
                out.insert(prefix.to_string(), *x);
            }
            toml::Value::Integer(i) => {
                out.insert(prefix.to_string(), *i as f64);
            }
            _ => {}
        }
    }
    let mut out = std::collections::BTreeMap::new();
    if let Ok(v) = toml::from_str::<toml::Value>(&s.to_toml_string()) {
        walk("", &v, &mut out);
    }
    out
}

impl VehicleParticipant for FmuVehicle {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn wheel_count(&self) -> usize {
        self.file.interface.wheels
    }
    fn car_count(&self) -> usize {
        self.file.interface.cars
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        self.statics.clone()
    }
    fn committed_wheels(&self) -> Vec<WheelState> {
        self.committed_wheels.clone()
    }
    fn response(&self) -> Option<AffineResponse> {
        self.response.clone()
    }
    fn begin_advance(
        &mut self,
        contact_forces_n: &[Vec<f64>],
    ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError> {
        if self.explicit.is_some() {
            return self.explicit_advance(contact_forces_n).map(Some);
        }
        self.run(contact_forces_n)
            .map(Some)
            .map_err(|e| self.fail(e))
    }
    fn explicit_residual(&self) -> Option<f64> {
        self.explicit.as_ref().map(|e| e.max.unwrap_or(0.0))
    }
    fn begin_commit(
        &mut self,
        final_forces_n: Option<&[Vec<f64>]>,
    ) -> Result<(), ParticipantError> {
        if self.explicit.is_some() {
            return self.explicit_commit(final_forces_n);
        }
        // With forces: the window advanced again under them, from the
        // committed state; without: the last advance's window, where the
        // FMU stands.
        if let Some(f) = final_forces_n {
            self.run(f).map_err(|e| self.fail(e))?;
        }
        let (true, Some(last)) = (self.at_pending_end, self.pending_last.take()) else {
            return Err(ParticipantError::out_of_order(
                &self.name,
                "commit without a preceding advance",
            ));
        };
        let status = self.fmu.getFMUstate(&mut self.committed);
        self.check("fmi2GetFMUstate", status)
            .map_err(|e| self.fail(e))?;
        self.step += self.pending_cars.len() as u64;
        self.committed_wheels = last;
        self.at_pending_end = false;
        self.committed_cars = Some(std::mem::take(&mut self.pending_cars));
        Ok(())
    }
    fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError> {
        self.committed_cars
            .take()
            .ok_or_else(|| ParticipantError::out_of_order(&self.name, "no commit to finish"))
    }
}
