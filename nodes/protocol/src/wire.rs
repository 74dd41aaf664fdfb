//! The coupling's types to and from the wire's, and the messages built from
//! a participant's state: one place for each conversion.

use railcosim_coupling::{CarAcceleration, StepReport, VehicleParticipant, WheelState};
use railcosim_msgs::to_monitor::Step;
use railcosim_msgs::vehicle_to_master::{CarAcc, Hello, Wheel, Wheels};
use railcosim_msgs::StepHeader;

pub fn wheel_to_wire(w: &WheelState) -> Wheel {
    Wheel {
        x_m: w.x_m,
        w_m: w.w_m,
        v_ms: w.v_ms,
        prescribed_force_n: w.prescribed_force_n,
        assumed_force_n: w.assumed_force_n,
        compliance_m_per_n: w.compliance_m_per_n,
    }
}

pub fn wheel_from_wire(w: &Wheel) -> WheelState {
    WheelState {
        x_m: w.x_m,
        w_m: w.w_m,
        v_ms: w.v_ms,
        prescribed_force_n: w.prescribed_force_n,
        assumed_force_n: w.assumed_force_n,
        compliance_m_per_n: w.compliance_m_per_n,
    }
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
    }
}

/// The wheels message answering an advance (`header`) with a prediction.
pub fn wheels_of(
    header: StepHeader,
    wheels: &[WheelState],
    vehicle: &dyn VehicleParticipant,
) -> Wheels {
    Wheels {
        header,
        wheels: wheels.iter().map(wheel_to_wire).collect(),
        cars: vehicle
            .predicted_car_accelerations()
            .iter()
            .map(car_to_wire)
            .collect(),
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

/// How messages name a vehicle participant: its id, model and cars.
pub fn describe_vehicle(vid: &str, h: &Hello) -> String {
    format!(
        "vehicle {vid} ({}, cars {}-{})",
        h.model,
        h.first_car,
        h.first_car + h.cars.max(1) - 1
    )
}
