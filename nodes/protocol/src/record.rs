//! A vehicle whose traffic is written, byte for byte and in the master's
//! order, as if it were on the bus: the in-process run's log is then the
//! same as the logger node's, and `railcosim diff` finds the two identical.

use crate::wire::{hello_of, wheels_of, VehicleIdentity};
use railcosim_coupling::{CarAcceleration, ParticipantError, VehicleParticipant, WheelState};
use railcosim_msgs::master_to_vehicle::{Advance, Commit, Welcome};
use railcosim_msgs::{encode, StepHeader};
use std::cell::RefCell;
use std::rc::Rc;

/// Where recorded messages go (a run log): `topic` is the key below the run's root.
pub trait Sink {
    fn push(&mut self, topic: &str, data: Vec<u8>) -> Result<(), String>;
}

pub type SharedSink = Rc<RefCell<dyn Sink>>;

pub struct Recorded {
    inner: Box<dyn VehicleParticipant>,
    vid: String,
    sink: SharedSink,
    committed_step: u64,
    iteration: u32,
    pending: Option<(StepHeader, Vec<WheelState>)>,
}

impl Recorded {
    /// Record the handshake (hello, welcome) and wrap the vehicle.
    pub fn new(
        inner: Box<dyn VehicleParticipant>,
        id: &VehicleIdentity,
        sink: SharedSink,
    ) -> Result<Self, ParticipantError> {
        let r = Recorded {
            vid: id.vid.clone(),
            sink,
            inner,
            committed_step: 0,
            iteration: 0,
            pending: None,
        };
        r.write(
            "vehicle_to_master",
            "hello",
            encode(&hello_of(id, &*r.inner)),
        )?;
        r.write("master_to_vehicle", "welcome", encode(&Welcome::accept()))?;
        Ok(r)
    }

    fn write(&self, dir: &str, kind: &str, data: Vec<u8>) -> Result<(), ParticipantError> {
        self.sink
            .borrow_mut()
            .push(&format!("{dir}/{}/{kind}", self.vid), data)
            .map_err(|e| ParticipantError::new(self.inner.name(), format!("writing the log: {e}")))
    }
}

impl VehicleParticipant for Recorded {
    fn name(&self) -> String {
        self.inner.name()
    }
    fn wheel_count(&self) -> usize {
        self.inner.wheel_count()
    }
    fn car_count(&self) -> usize {
        self.inner.car_count()
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        self.inner.static_contact_forces()
    }
    fn committed_wheels(&self) -> Vec<WheelState> {
        self.inner.committed_wheels()
    }
    fn advance(&mut self, f: &[f64]) -> Result<Vec<WheelState>, ParticipantError> {
        self.begin_advance(f)?;
        self.finish_advance()
    }
    fn begin_advance(&mut self, f: &[f64]) -> Result<Option<Vec<WheelState>>, ParticipantError> {
        self.iteration += 1;
        let header = StepHeader::new(self.committed_step + 1, self.iteration);
        let m = Advance {
            header,
            contact_forces_n: f.to_vec(),
        };
        self.write("master_to_vehicle", "advance", encode(&m))?;
        let w = self.inner.advance(f)?;
        self.pending = Some((header, w));
        // Answer in finish_advance, as a remote vehicle would: the log then
        // has every vehicle's advance before any vehicle's wheels.
        Ok(None)
    }
    fn finish_advance(&mut self) -> Result<Vec<WheelState>, ParticipantError> {
        let (header, w) = self
            .pending
            .take()
            .ok_or_else(|| ParticipantError::new(self.inner.name(), "nothing pending"))?;
        let m = wheels_of(header, &w, &*self.inner);
        self.write("vehicle_to_master", "wheels", encode(&m))?;
        Ok(w)
    }
    fn predicted_car_accelerations(&self) -> Vec<CarAcceleration> {
        self.inner.predicted_car_accelerations()
    }
    fn commit(&mut self) -> Result<Vec<CarAcceleration>, ParticipantError> {
        let header = StepHeader::new(self.committed_step + 1, 0);
        self.write("master_to_vehicle", "commit", encode(&Commit { header }))?;
        self.committed_step += 1;
        self.iteration = 0;
        self.inner.commit()
    }
}
