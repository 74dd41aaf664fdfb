//! The coupling's types to and from the wire's, and the messages built from
//! a participant's state: one place for each conversion.

use railcosim_coupling::{
    AffineResponse, CarAcceleration, ResponseBlock, StepReport, VehicleParticipant, WheelState,
};
use railcosim_msgs::to_monitor::Step;
use railcosim_msgs::vehicle_to_master::{
    self as v2m, CarAcc, Committed, Hello, Response, Wheel, Wheels,
};
use railcosim_msgs::StepHeader;

pub fn wheel_to_wire(w: &WheelState) -> Wheel {
    Wheel {
        x_m: w.x_m,
        w_m: w.w_m,
        v_ms: w.v_ms,
        prescribed_force_n: w.prescribed_force_n,
        assumed_force_n: w.assumed_force_n,
    }
}

/// The wire carries no compliance: the master takes it from the response.
pub fn wheel_from_wire(w: &Wheel) -> WheelState {
    WheelState {
        x_m: w.x_m,
        w_m: w.w_m,
        v_ms: w.v_ms,
        prescribed_force_n: w.prescribed_force_n,
        assumed_force_n: w.assumed_force_n,
        compliance_m_per_n: 0.0,
    }
}

pub fn response_to_wire(r: &AffineResponse) -> Response {
    Response {
        exact: r.exact,
        lags: r.lags as u32,
        blocks: r
            .blocks
            .iter()
            .map(|b| v2m::ResponseBlock {
                first: b.first as u32,
                wheels: b.wheels as u32,
                compliance_m_per_n: b.compliance_m_per_n.clone(),
            })
            .collect(),
    }
}

pub fn response_from_wire(r: &Response) -> AffineResponse {
    AffineResponse {
        exact: r.exact,
        lags: r.lags as usize,
        blocks: r
            .blocks
            .iter()
            .map(|b| ResponseBlock {
                first: b.first as usize,
                wheels: b.wheels as usize,
                compliance_m_per_n: b.compliance_m_per_n.clone(),
            })
            .collect(),
    }
}

/// A window's step-major sequence cut into its steps.
pub fn per_step<T: Clone>(flat: &[T], steps: usize) -> Vec<Vec<T>> {
    let n = flat.len() / steps.max(1);
    flat.chunks(n.max(1))
        .map(<[T]>::to_vec)
        .take(steps)
        .collect()
}

pub fn car_to_wire(c: &CarAcceleration) -> CarAcc {
    CarAcc {
        centre_ms2: c.centre_ms2,
        front_ms2: c.front_ms2,
        rear_ms2: c.rear_ms2,
    }
}

pub fn car_from_wire(c: &CarAcc) -> CarAcceleration {
    CarAcceleration {
        centre_ms2: c.centre_ms2,
        front_ms2: c.front_ms2,
        rear_ms2: c.rear_ms2,
    }
}

/// Who a vehicle is on the bus.
#[derive(Debug, Clone)]
pub struct VehicleIdentity {
    /// Key chunk of this participant (`keys::vehicle_id(first, last)` by default).
    pub vid: String,
    /// First car of the train this vehicle owns (1-based).
    pub first_car: u32,
    /// Digest of the scenario the model was built from.
    pub scenario_digest: String,
    /// Protocol version announced in the hello (ours unless testing the handshake).
    pub protocol: u32,
    /// Give up when no welcome came within this.
    pub welcome_timeout: std::time::Duration,
}

impl VehicleIdentity {
    pub fn new(vid: impl Into<String>, first_car: u32, scenario_digest: impl Into<String>) -> Self {
        VehicleIdentity {
            vid: vid.into(),
            first_car,
            scenario_digest: scenario_digest.into(),
            protocol: railcosim_msgs::PROTOCOL_VERSION,
            welcome_timeout: std::time::Duration::from_secs(30),
        }
    }
}

/// The hello a vehicle sends: who it is and what it was built from.
pub fn hello_of(id: &VehicleIdentity, vehicle: &dyn VehicleParticipant) -> Hello {
    Hello {
        protocol: id.protocol,
        scenario_digest: id.scenario_digest.clone(),
        model: vehicle.name(),
        first_car: id.first_car,
        cars: vehicle.car_count() as u32,
        wheelsets: vehicle.wheel_count() as u32,
        static_forces_n: vehicle.static_contact_forces(),
        initial_wheels: vehicle
            .committed_wheels()
            .iter()
            .map(wheel_to_wire)
            .collect(),
        response: vehicle.response().as_ref().map(response_to_wire),
    }
}

/// The wheels message answering an advance (`header`) with a window's prediction.
pub fn wheels_of(header: StepHeader, wheels: &[Vec<WheelState>]) -> Wheels {
    Wheels {
        header,
        steps: wheels.len() as u32,
        wheels: wheels.iter().flatten().map(wheel_to_wire).collect(),
    }
}

/// The answer to a commit (`header`): the window's car-body accelerations.
pub fn committed_of(header: StepHeader, cars: &[Vec<CarAcceleration>]) -> Committed {
    Committed {
        header,
        steps: cars.len() as u32,
        cars: cars.iter().flatten().map(car_to_wire).collect(),
    }
}

/// The `Step` message of a committed step (to the monitor and the logger).
pub fn step_message(r: &StepReport, dt_s: f64) -> Step {
    Step {
        header: StepHeader::new(r.step, r.iterations as u32),
        t_s: r.step as f64 * dt_s,
        cars: r.cars.iter().map(car_to_wire).collect(),
        midspan_deflection_m: r.track.midspan_deflection_m,
        midspan_acc_ms2: r.track.midspan_acc_ms2,
        contact_forces_n: r.contact_forces_n.clone(),
        coupling_residual: r.residual,
        front_x_m: r.wheels.first().map(|w| w.x_m).unwrap_or(0.0),
        front_irregularity_m: r.track.irregularity_front_m,
    }
}

/// How messages name a vehicle participant: its model, cars and node id,
/// each word once ("vehicle sks300, cars 1-10"; the id where it says more
/// than the cars: "vehicle python (node py, cars 1-2)").
pub fn describe_vehicle(vid: &str, h: &Hello) -> String {
    let cars = format!("{}-{}", h.first_car, h.first_car + h.cars.max(1) - 1);
    let model = if h.model.starts_with("vehicle") {
        h.model.clone()
    } else {
        format!("vehicle {}", h.model)
    };
    if vid == format!("cars-{cars}") {
        format!("{model}, cars {cars}")
    } else {
        format!("{model} (node {vid}, cars {cars})")
    }
}
