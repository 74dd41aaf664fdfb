//! The FMI 2.0 C API (co-simulation) over [`Instance`]: every function a
//! co-simulation importer loads. Each checks its pointers, calls the
//! instance, and turns a refusal into fmi2Error with the reason sent to the
//! importer's logger. A panic never crosses into the importer: it becomes
//! fmi2Fatal.

#![allow(non_snake_case, clippy::missing_safety_doc)]

use crate::description::SCENARIO_RESOURCE;
use crate::instance::{Instance, InstanceError, Saved};
use fmi_rs::fmi2::types::*;
use std::ffi::{CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

struct Component {
    instance: Instance,
    name: CString,
    logger: fmi2CallbackLogger,
    env: fmi2ComponentEnvironment,
}

impl Component {
    fn log(&self, status: fmi2Status, message: &str) {
        let m = CString::new(message.replace('\0', " ")).unwrap_or_default();
        // '#' starts a value reference in FMI's logger syntax: none here.
        let category = c"logStatusError";
        // SAFETY: the importer gave us this logger for this environment.
        unsafe {
            (self.logger)(
                self.env,
                self.name.as_ptr(),
                status,
                category.as_ptr(),
                m.as_ptr(),
            )
        };
    }
}

/// Run `f` on the component behind `c`, logging a refusal; fmi2Error for
/// a null component, fmi2Fatal for a panic.
unsafe fn with(
    c: fmi2Component,
    f: impl FnOnce(&mut Instance) -> Result<(), InstanceError>,
) -> fmi2Status {
    let Some(comp) = (c as *mut Component).as_mut() else {
        return fmi2Status::Error;
    };
    match catch_unwind(AssertUnwindSafe(|| f(&mut comp.instance))) {
        Ok(Ok(())) => fmi2Status::Ok,
        Ok(Err(e)) => {
            comp.log(fmi2Status::Error, &e.to_string());
            fmi2Status::Error
        }
        Err(_) => {
            comp.log(
                fmi2Status::Fatal,
                "internal error (a panic in the vehicle model)",
            );
            fmi2Status::Fatal
        }
    }
}

unsafe fn slice<'a, T>(p: *const T, n: usize) -> &'a [T] {
    if n == 0 || p.is_null() {
        &[]
    } else {
        std::slice::from_raw_parts(p, n)
    }
}

unsafe fn text(p: fmi2String) -> String {
    if p.is_null() {
        String::new()
    } else {
        CStr::from_ptr(p).to_string_lossy().into_owned()
    }
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> fmi2String {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> fmi2String {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    _logging_on: fmi2Boolean,
    _n: usize,
    _categories: *const fmi2String,
) -> fmi2Status {
    with(c, |_| Ok(()))
}

/// The scenario of the FMU's resources, from `file:` URI `location`.
fn read_scenario(location: &str) -> Result<String, String> {
    let url =
        url::Url::parse(location).map_err(|e| format!("resource location {location}: {e}"))?;
    let dir = url
        .to_file_path()
        .map_err(|_| format!("resource location {location}: not a local file URI"))?;
    let path = dir.join(SCENARIO_RESOURCE);
    std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: fmi2String,
    fmu_type: fmi2Type,
    guid: fmi2String,
    resource_location: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    _logging_on: fmi2Boolean,
) -> fmi2Component {
    let Some(functions) = functions.as_ref() else {
        return std::ptr::null_mut();
    };
    let name = CString::new(text(instance_name)).unwrap_or_default();
    let fail = |m: String| {
        let m = CString::new(m.replace('\0', " ")).unwrap_or_default();
        (functions.logger)(
            functions.componentEnvironment,
            name.as_ptr(),
            fmi2Status::Error,
            c"logStatusError".as_ptr(),
            m.as_ptr(),
        );
        std::ptr::null_mut()
    };
    if fmu_type != fmi2Type::CoSimulation {
        return fail("this FMU is for co-simulation only (fmi2CoSimulation)".into());
    }
    let made = catch_unwind(|| {
        let scenario = read_scenario(&text(resource_location))?;
        Instance::new(&scenario, &text(guid)).map_err(|e| e.to_string())
    });
    match made {
        Ok(Ok(instance)) => Box::into_raw(Box::new(Component {
            instance,
            name: name.clone(),
            logger: functions.logger,
            env: functions.componentEnvironment,
        })) as fmi2Component,
        Ok(Err(m)) => fail(m),
        Err(_) => fail("internal error while instantiating".into()),
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    if !c.is_null() {
        drop(Box::from_raw(c as *mut Component));
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    _tolerance_defined: fmi2Boolean,
    _tolerance: fmi2Real,
    start_time: fmi2Real,
    _stop_time_defined: fmi2Boolean,
    _stop_time: fmi2Real,
) -> fmi2Status {
    // Every run of ours starts at t = 0 (the step counts from there).
    with(c, |_| match start_time {
        0.0 => Ok(()),
        t_s => Err(InstanceError::Time { t_s, at_s: 0.0 }),
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    with(c, |i| i.enter_initialisation())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    with(c, |i| i.exit_initialisation())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    with(c, |i| i.terminate())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    with(c, |i| {
        i.reset();
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    let vrs = slice(vr, nvr);
    if value.is_null() && nvr > 0 {
        return fmi2Status::Error;
    }
    let out: &mut [f64] = if nvr == 0 {
        &mut []
    } else {
        std::slice::from_raw_parts_mut(value, nvr)
    };
    with(c, |i| i.get_reals(vrs, out))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    let (vrs, values) = (slice(vr, nvr), slice(value, nvr));
    with(c, |i| {
        for (v, x) in vrs.iter().zip(values) {
            i.set_real(*v, *x)?;
        }
        Ok(())
    })
}

/// This FMU has Real variables only.
unsafe fn no_such(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize) -> fmi2Status {
    let vrs = slice(vr, nvr);
    with(c, |_| match vrs.first() {
        Some(&vr) => Err(InstanceError::NoVariable { vr }),
        None => Ok(()),
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *mut fmi2Integer,
) -> fmi2Status {
    no_such(c, vr, nvr)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *mut fmi2Boolean,
) -> fmi2Status {
    no_such(c, vr, nvr)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *mut fmi2String,
) -> fmi2Status {
    no_such(c, vr, nvr)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *const fmi2Integer,
) -> fmi2Status {
    no_such(c, vr, nvr)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *const fmi2Boolean,
) -> fmi2Status {
    no_such(c, vr, nvr)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    _value: *const fmi2String,
) -> fmi2Status {
    no_such(c, vr, nvr)
}

/// Save the state into `*state` (a new one when null, else overwritten).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    if state.is_null() {
        return fmi2Status::Error;
    }
    with(c, |i| {
        let saved = i.save()?;
        match ((*state) as *mut Saved).as_mut() {
            Some(old) => *old = saved,
            None => *state = Box::into_raw(Box::new(saved)) as fmi2FMUstate,
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    with(c, |i| match (state as *const Saved).as_ref() {
        Some(s) => i.restore(s),
        None => Err(InstanceError::ForeignState),
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(
    _c: fmi2Component,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    if let Some(s) = state.as_mut() {
        if !s.is_null() {
            drop(Box::from_raw(*s as *mut Saved));
            *s = std::ptr::null_mut();
        }
    }
    fmi2Status::Ok
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    with(c, |i| {
        let s = (state as *const Saved)
            .as_ref()
            .ok_or(InstanceError::ForeignState)?;
        let n = i.serialize(s)?.len();
        match size.as_mut() {
            Some(out) => *out = n,
            None => return Err(InstanceError::ForeignState),
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    with(c, |i| {
        let s = (state as *const Saved)
            .as_ref()
            .ok_or(InstanceError::ForeignState)?;
        let b = i.serialize(s)?;
        if bytes.is_null() || size < b.len() {
            return Err(InstanceError::ForeignState);
        }
        std::ptr::copy_nonoverlapping(b.as_ptr(), bytes, b.len());
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    if state.is_null() {
        return fmi2Status::Error;
    }
    with(c, |i| {
        let saved = i.deserialize(slice(bytes, size))?;
        match ((*state) as *mut Saved).as_mut() {
            Some(old) => *old = saved,
            None => *state = Box::into_raw(Box::new(saved)) as fmi2FMUstate,
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    _unknown: *const fmi2ValueReference,
    _n_unknown: usize,
    _known: *const fmi2ValueReference,
    _n_known: usize,
    _dv_known: *const fmi2Real,
    _dv_unknown: *mut fmi2Real,
) -> fmi2Status {
    with(c, |_| {
        Err(InstanceError::State {
            call: "fmi2GetDirectionalDerivative",
            state: "(providesDirectionalDerivative is false)",
        })
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    with(c, |_| {
        Err(InstanceError::State {
            call: "fmi2SetRealInputDerivatives",
            state: "(canInterpolateInputs is false)",
        })
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _nvr: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    with(c, |_| {
        Err(InstanceError::State {
            call: "fmi2GetRealOutputDerivatives",
            state: "(maxOutputDerivativeOrder is 0)",
        })
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    t: fmi2Real,
    h: fmi2Real,
    _no_set_prior: fmi2Boolean,
) -> fmi2Status {
    with(c, |i| i.do_step(t, h))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    // Steps are synchronous: there is nothing to cancel.
    with(c, |_| Ok(()))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    with(c, |_| {
        if let Some(v) = value.as_mut() {
            *v = fmi2Status::Ok;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    kind: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    with(c, |i| {
        if let (fmi2StatusKind::LastSuccessfulTime, Some(v)) = (kind, value.as_mut()) {
            *v = i.time_s();
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    _value: *mut fmi2Integer,
) -> fmi2Status {
    with(c, |_| Ok(()))
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    with(c, |_| {
        if let Some(v) = value.as_mut() {
            *v = fmi2False;
        }
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    _kind: fmi2StatusKind,
    _value: *mut fmi2String,
) -> fmi2Status {
    with(c, |_| Ok(()))
}
