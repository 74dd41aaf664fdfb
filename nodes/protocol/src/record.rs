//! A vehicle whose traffic is written, byte for byte and in the master's
//! order, as if it were on the bus: the in-process run's log is then the
//! same as the logger node's, and `railcosim diff` finds the two identical.

use crate::wire::{committed_of, hello_of, wheels_of, VehicleIdentity};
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
    /// The advance written and its answer if the vehicle gave it at once.
    pending: Option<(StepHeader, Option<Vec<Vec<WheelState>>>)>,
    /// The commit written, with its window's steps.
    committing: Option<(StepHeader, usize)>,
    /// Steps of the last answered advance.
    answered: usize,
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
            committing: None,
            answered: 0,
        };
        r.write(
            "vehicle_to_master",
            "hello",
            encode(&hello_of(id, &*r.inner)),
        )?;
        r.write("master_to_vehicle", "welcome", encode(&Welcome::accept()))?;
        Ok(r)
    }

    /// Wrap a vehicle brought to `committed_step` by a resume: its
    /// handshake and the windows before are in the log already.
    pub fn resumed(
        inner: Box<dyn VehicleParticipant>,
        vid: &str,
        sink: SharedSink,
        committed_step: u64,
    ) -> Self {
        Recorded {
            vid: vid.to_string(),
            sink,
            inner,
            committed_step,
            iteration: 0,
            pending: None,
            committing: None,
            answered: 0,
        }
    }

    fn write(&self, dir: &str, kind: &str, data: Vec<u8>) -> Result<(), ParticipantError> {
        self.sink
            .borrow_mut()
            .push(&format!("{dir}/{}/{kind}", self.vid), data)
            .map_err(|e| ParticipantError::Transport {
                participant: self.inner.name(),
                message: format!("writing the log: {e}"),
            })
    }
}

impl VehicleParticipant for Recorded {
    railcosim_coupling::delegate_vehicle_description!(inner);
    fn begin_advance(
        &mut self,
        f: &[Vec<f64>],
    ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError> {
        self.iteration += 1;
        let header = StepHeader::new(self.committed_step + 1, self.iteration);
        let m = Advance {
            header,
            steps: f.len() as u32,
            contact_forces_n: f.iter().flatten().copied().collect(),
        };
        self.write("master_to_vehicle", "advance", encode(&m))?;
        let w = self.inner.begin_advance(f)?;
        self.pending = Some((header, w));
        // Answer in finish_advance, as a remote vehicle would: the log then
        // has every vehicle's advance before any vehicle's wheels.
        Ok(None)
    }
    fn finish_advance(&mut self) -> Result<Vec<Vec<WheelState>>, ParticipantError> {
        let (header, w) = self
            .pending
            .take()
            .ok_or_else(|| ParticipantError::out_of_order(self.inner.name(), "nothing pending"))?;
        let w = match w {
            Some(w) => w,
            None => self.inner.finish_advance()?,
        };
        self.write(
            "vehicle_to_master",
            "wheels",
            encode(&wheels_of(header, &w)),
        )?;
        self.answered = w.len();
        Ok(w)
    }
    fn begin_commit(&mut self, f: Option<&[Vec<f64>]>) -> Result<(), ParticipantError> {
        let header = StepHeader::new(self.committed_step + 1, 0);
        let steps = f.map(|f| f.len()).unwrap_or(self.answered);
        let m = Commit {
            header,
            steps: steps as u32,
            contact_forces_n: f.map(|f| f.iter().flatten().copied().collect()),
        };
        self.write("master_to_vehicle", "commit", encode(&m))?;
        self.inner.begin_commit(f)?;
        self.committing = Some((header, steps));
        self.committed_step += steps as u64;
        self.iteration = 0;
        Ok(())
    }
    fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError> {
        let (header, _) = self.committing.take().ok_or_else(|| {
            ParticipantError::out_of_order(self.inner.name(), "no commit pending")
        })?;
        let cars = self.inner.finish_commit()?;
        self.write(
            "vehicle_to_master",
            "committed",
            encode(&committed_of(header, &cars)),
        )?;
        Ok(cars)
    }
}
