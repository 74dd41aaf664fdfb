//! The FMU's variables and its modelDescription.xml (FMI 2.0, co-simulation).
//!
//! The interface of docs/fmi.md: per wheelset j = 1…W (front to rear) the
//! input `contact_force_n[j]`, the outputs `wheel_x_m[j]`, `wheel_w_m[j]`,
//! `wheel_v_ms[j]` and the calculated parameter `static_contact_force_n[j]`;
//! per car c = 1…C the outputs `car_centre_acc_ms2[c]`, `car_front_acc_ms2[c]`,
//! `car_rear_acc_ms2[c]`; and, as parameters named by their scenario field,
//! the run's speed and the car's masses, stiffnesses, dampings and lengths.
//! Coordinates from static equilibrium, down positive; forces in compression.

use quick_xml::events::{BytesDecl, BytesEnd, BytesStart, Event};
use quick_xml::Writer;
use railcosim_scenario::Scenario;

/// The model identifier: the binary is `binaries/linux64/railcosim_vehicle.so`.
pub const MODEL_IDENTIFIER: &str = "railcosim_vehicle";

/// The parameter that switches the model to its equivalent linear car.
pub const LINEAR_EQUIVALENT: &str = "railcosim.linear_equivalent";

/// The scenario inside the FMU (`resources/scenario.toml`).
pub const SCENARIO_RESOURCE: &str = "scenario.toml";

/// What a variable is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    ContactForce,
    WheelX,
    WheelW,
    WheelV,
    CarCentreAcc,
    CarFrontAcc,
    CarRearAcc,
    StaticContactForce,
    /// `railcosim.linear_equivalent`: 1 runs the model's equivalent linear
    /// car (suspension type 1), whose response the importer measures.
    LinearEquivalent,
    /// A scenario field (its index in [`Layout::parameters`]).
    Parameter(usize),
}

/// The FMU's variables, in value-reference order.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub wheels: usize,
    pub cars: usize,
    /// Scenario fields exposed as parameters, with their values.
    pub parameters: Vec<(String, f64)>,
    /// (role, index) of every value reference: a lookup per get/set.
    by_vr: Vec<(Role, usize)>,
}

impl Layout {
    pub fn of(s: &Scenario) -> Layout {
        let mut l = Layout {
            wheels: 4 * s.train.cars,
            cars: s.train.cars,
            parameters: scenario_parameters(s),
            by_vr: Vec::new(),
        };
        l.by_vr = l
            .blocks()
            .into_iter()
            .flat_map(|(role, n)| (0..n).map(move |i| (role, i)))
            .collect();
        l
    }

    /// The blocks in value-reference order: (role, count).
    fn blocks(&self) -> Vec<(Role, usize)> {
        let (w, c) = (self.wheels, self.cars);
        let mut b = vec![
            (Role::ContactForce, w),
            (Role::WheelX, w),
            (Role::WheelW, w),
            (Role::WheelV, w),
            (Role::CarCentreAcc, c),
            (Role::CarFrontAcc, c),
            (Role::CarRearAcc, c),
            (Role::StaticContactForce, w),
            (Role::LinearEquivalent, 1),
        ];
        b.extend((0..self.parameters.len()).map(|i| (Role::Parameter(i), 1)));
        b
    }

    /// Number of variables.
    pub fn len(&self) -> usize {
        self.by_vr.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The role and index (0-based: wheelset, car or 0) of value reference `vr`.
    pub fn role(&self, vr: u32) -> Option<(Role, usize)> {
        self.by_vr.get(vr as usize).copied()
    }

    /// The value reference of the `i`-th (0-based) variable of `role`.
    pub fn vr(&self, role: Role, i: usize) -> u32 {
        let mut base = 0usize;
        for (r, n) in self.blocks() {
            if r == role {
                return (base + i) as u32;
            }
            base += n;
        }
        unreachable!("every role has a block")
    }
}

/// The scenario fields an FMU of this scenario exposes as parameters: the
/// run's speed and every number of `[train.car]`, with their values.
pub fn scenario_parameters(s: &Scenario) -> Vec<(String, f64)> {
    let mut out = vec![("run.speed_kmh".to_string(), s.run.speed_kmh)];
    if let Ok(toml::Value::Table(t)) = toml::from_str::<toml::Value>(&s.to_toml_string()) {
        if let Some(car) = t
            .get("train")
            .and_then(|v| v.get("car"))
            .and_then(|v| v.as_table())
        {
            // toml's table is ordered by key: the same list every time.
            for (k, v) in car {
                if let Some(x) = v.as_float() {
                    out.push((format!("train.car.{k}"), x));
                }
            }
        }
    }
    out
}

/// The FMU's GUID: the digest of the scenario it was exported with.
pub fn guid(s: &Scenario) -> String {
    format!("railcosim-{}", s.digest())
}

/// modelDescription.xml of the vehicle of scenario `s`.
pub fn model_description(s: &Scenario) -> String {
    let layout = Layout::of(s);
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    let ok = |r: std::io::Result<()>| r.expect("writing XML to memory");
    ok(w.write_event(Event::Decl(BytesDecl::new("1.0", Some("UTF-8"), None))));
    let desc = format!(
        "railcosim vehicle: {} car(s) of {:?}, suspension {} (docs/fmi.md)",
        s.train.cars,
        s.train.model,
        s.train.suspension.number()
    );
    let guid = guid(s);
    let root = BytesStart::new("fmiModelDescription").with_attributes([
        ("fmiVersion", "2.0"),
        ("modelName", "railcosim_vehicle"),
        ("guid", guid.as_str()),
        ("description", desc.as_str()),
        (
            "generationTool",
            concat!("railcosim ", env!("CARGO_PKG_VERSION")),
        ),
        ("variableNamingConvention", "structured"),
        ("numberOfEventIndicators", "0"),
    ]);
    ok(w.write_event(Event::Start(root)));
    let dt = format!("{:?}", s.run.dt_s);
    ok(w.write_event(Event::Empty(
        BytesStart::new("CoSimulation").with_attributes([
            ("modelIdentifier", MODEL_IDENTIFIER),
            ("canHandleVariableCommunicationStepSize", "false"),
            ("canGetAndSetFMUstate", "true"),
            ("canSerializeFMUstate", "true"),
            ("canNotUseMemoryManagementFunctions", "true"),
            ("canInterpolateInputs", "false"),
        ]),
    )));
    let stop = format!("{:?}", s.run_steps() as f64 * s.run.dt_s);
    ok(w.write_event(Event::Empty(
        BytesStart::new("DefaultExperiment").with_attributes([
            ("startTime", "0.0"),
            ("stopTime", stop.as_str()),
            ("stepSize", dt.as_str()),
        ]),
    )));
    ok(w.write_event(Event::Start(BytesStart::new("ModelVariables"))));
    let statics = vec![s.static_axle_load_n(); layout.wheels];
    let mut outputs = Vec::new();
    let mut initial_unknowns = Vec::new();
    for vr in 0..layout.len() as u32 {
        let (role, i) = layout.role(vr).expect("in the layout");
        let (name, causality, variability, initial, start, doc) = match role {
            Role::ContactForce => (
                format!("contact_force_n[{}]", i + 1),
                "input",
                "continuous",
                None,
                Some(statics[i]),
                "contact force on the wheelset at the end of the step (N, compression positive)",
            ),
            Role::WheelX => (
                format!("wheel_x_m[{}]", i + 1),
                "output",
                "continuous",
                Some("calculated"),
                None,
                "position along the track from the bridge entrance (m)",
            ),
            Role::WheelW => (
                format!("wheel_w_m[{}]", i + 1),
                "output",
                "continuous",
                Some("calculated"),
                None,
                "vertical displacement from static equilibrium (m, down positive)",
            ),
            Role::WheelV => (
                format!("wheel_v_ms[{}]", i + 1),
                "output",
                "continuous",
                Some("calculated"),
                None,
                "vertical velocity (m/s, down positive)",
            ),
            Role::CarCentreAcc | Role::CarFrontAcc | Role::CarRearAcc => (
                format!(
                    "car_{}_acc_ms2[{}]",
                    match role {
                        Role::CarCentreAcc => "centre",
                        Role::CarFrontAcc => "front",
                        _ => "rear",
                    },
                    i + 1
                ),
                "output",
                "continuous",
                Some("calculated"),
                None,
                "car-body vertical acceleration (m/s^2, down positive)",
            ),
            Role::StaticContactForce => (
                format!("static_contact_force_n[{}]", i + 1),
                "calculatedParameter",
                "fixed",
                Some("calculated"),
                None,
                "contact force at static equilibrium (N)",
            ),
            Role::LinearEquivalent => (
                LINEAR_EQUIVALENT.to_string(),
                "parameter",
                "fixed",
                Some("exact"),
                Some(0.0),
                "1: the equivalent linear car (suspension type 1), for the importer's response measurement (docs/fmi.md)",
            ),
            Role::Parameter(p) => (
                layout.parameters[p].0.clone(),
                "parameter",
                "fixed",
                Some("exact"),
                Some(layout.parameters[p].1),
                "scenario field (docs/scenario.md)",
            ),
        };
        if causality == "output" {
            outputs.push(vr + 1);
        }
        if causality == "output" || causality == "calculatedParameter" {
            initial_unknowns.push(vr + 1);
        }
        let vr_text = vr.to_string();
        let mut sv = BytesStart::new("ScalarVariable").with_attributes([
            ("name", name.as_str()),
            ("valueReference", vr_text.as_str()),
            ("description", doc),
            ("causality", causality),
            ("variability", variability),
        ]);
        if let Some(i) = initial {
            sv.push_attribute(("initial", i));
        }
        ok(w.write_event(Event::Start(sv)));
        let mut real = BytesStart::new("Real");
        let start = start.map(|x| format!("{x:?}"));
        if let Some(x) = &start {
            real.push_attribute(("start", x.as_str()));
        }
        ok(w.write_event(Event::Empty(real)));
        ok(w.write_event(Event::End(BytesEnd::new("ScalarVariable"))));
    }
    ok(w.write_event(Event::End(BytesEnd::new("ModelVariables"))));
    ok(w.write_event(Event::Start(BytesStart::new("ModelStructure"))));
    for (tag, list) in [
        ("Outputs", &outputs),
        ("InitialUnknowns", &initial_unknowns),
    ] {
        ok(w.write_event(Event::Start(BytesStart::new(tag))));
        for index in list {
            let i = index.to_string();
            ok(w.write_event(Event::Empty(
                BytesStart::new("Unknown").with_attributes([("index", i.as_str())]),
            )));
        }
        ok(w.write_event(Event::End(BytesEnd::new(tag))));
    }
    ok(w.write_event(Event::End(BytesEnd::new("ModelStructure"))));
    ok(w.write_event(Event::End(BytesEnd::new("fmiModelDescription"))));
    String::from_utf8(w.into_inner()).expect("XML written from UTF-8 strings") + "\n"
}
