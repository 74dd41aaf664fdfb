//! A vehicle on the bus seen from the master: the coupling's
//! `VehicleParticipant` answered by advance/wheels/commit messages.

use crate::presence::Presence;
use crate::transport::{Inlet, Outlet, Transport};
use crate::wire::{car_from_wire, describe_vehicle, wheel_from_wire};
use crate::ProtocolError;
use railcosim_coupling::{CarAcceleration, ParticipantError, VehicleParticipant, WheelState};
use railcosim_msgs::master_to_vehicle::{Advance, Commit};
use railcosim_msgs::vehicle_to_master::{expect_count, Hello, Wheels};
use railcosim_msgs::{decode, encode, keys, peek_header, Message, StepHeader, WireError};
use std::time::{Duration, Instant};

pub struct RemoteVehicle {
    /// The participant's key chunk (`cars-1-5`).
    vid: String,
    hello: Hello,
    advance: Box<dyn Outlet>,
    commit: Box<dyn Outlet>,
    inbox: Box<dyn Inlet>,
    presence: Presence,
    committed_step: u64,
    iteration: u32,
    timeout: Duration,
    committed_wheels: Vec<WheelState>,
    last_refusal: Option<String>,
    /// The advance sent and not yet answered.
    pending: Option<StepHeader>,
    /// Car-body accelerations that came with the last wheels.
    predicted_cars: Vec<CarAcceleration>,
    /// Relays every accepted wheels message to the logger, byte for byte.
    relay: Option<Box<dyn Outlet>>,
    /// Its liveliness token went away. (Lost means a token seen to go, not
    /// one not seen yet: a watcher's history may arrive after the first
    /// advance, which must not read as a loss.)
    lost: bool,
}

impl RemoteVehicle {
    /// Declare the publishers and the inbox of vehicle `vid`, whose hello was
    /// accepted (call before sending the welcome, so that our subscription
    /// is known to the vehicle before it can answer). With `relay`, the hello
    /// and every accepted wheels message are relayed to the logger.
    pub fn new(
        t: &dyn Transport,
        run_id: &str,
        vid: &str,
        hello: Hello,
        timeout: Duration,
        relay: bool,
    ) -> Result<Self, ProtocolError> {
        let relay = if relay {
            let below = format!("vehicle_to_master/{vid}");
            let hp = t.publisher(&keys::relay(run_id, &format!("{below}/hello")))?;
            hp.put(encode(&hello))?;
            Some(t.publisher(&keys::relay(run_id, &format!("{below}/wheels")))?)
        } else {
            None
        };
        let committed_wheels = hello.initial_wheels.iter().map(wheel_from_wire).collect();
        Ok(RemoteVehicle {
            vid: vid.to_string(),
            advance: t.publisher(&keys::advance(run_id, vid))?,
            commit: t.publisher(&keys::commit(run_id, vid))?,
            inbox: t.subscribe(&format!("{}/vehicle_to_master/{vid}/*", keys::root(run_id)))?,
            presence: Presence::new(t, run_id)?,
            hello,
            committed_step: 0,
            iteration: 0,
            timeout,
            committed_wheels,
            last_refusal: None,
            pending: None,
            predicted_cars: Vec::new(),
            relay,
            lost: false,
        })
    }

    pub fn id(&self) -> &str {
        &self.vid
    }

    pub fn hello(&self) -> &Hello {
        &self.hello
    }

    /// How errors name this participant: its id, model and cars.
    fn who(&self) -> String {
        describe_vehicle(&self.vid, &self.hello)
    }

    fn fail(&self, m: impl Into<String>) -> ParticipantError {
        ParticipantError::new(self.who(), m.into())
    }

    /// Wait for the wheels answering `header`, watching the vehicle's liveliness.
    fn await_wheels(&mut self, header: StepHeader) -> Result<Wheels, ParticipantError> {
        let t0 = Instant::now();
        let node = keys::vehicle_node(&self.vid);
        loop {
            self.lost |= self.presence.poll().contains(&node);
            if self.lost {
                return Err(self.fail(format!(
                    "lost (its liveliness token went away) at step {}, iteration {}",
                    header.step, header.iteration
                )));
            }
            let left = self.timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                let refused = self
                    .last_refusal
                    .as_ref()
                    .map(|r| format!(" (last refused message: {r})"))
                    .unwrap_or_default();
                return Err(self.fail(format!(
                    "no answer to step {}, iteration {} within {} s{refused}",
                    header.step,
                    header.iteration,
                    self.timeout.as_secs_f64()
                )));
            }
            let sample = match self
                .inbox
                .recv_timeout(left.min(Duration::from_millis(100)))
            {
                Ok(Some(s)) => s,
                Ok(None) => continue,
                Err(e) => return Err(self.fail(e.to_string())),
            };
            let bytes = sample.payload;
            match sample.key.rsplit('/').next().unwrap_or("") {
                "wheels" => {}
                "hello" => {
                    // A repeated hello is harmless; a malformed one is reported.
                    if let Err(e) = decode::<Hello>(&bytes) {
                        self.refused("hello", header, e.to_string());
                    }
                    continue;
                }
                _ => continue,
            }
            let w: Wheels = match decode(&bytes) {
                Ok(m) => m,
                // A well-formed answer to this very request with a NaN or a
                // wrong count: the model is wrong, waiting will not help.
                Err(e @ (WireError::NonFinite { .. } | WireError::Count { .. }))
                    if peek_header(&bytes) == Some(header) =>
                {
                    return Err(self.fail(format!(
                        "answered step {}, iteration {} wrongly: {e}",
                        header.step, header.iteration
                    )));
                }
                Err(e) => {
                    // Refused, reported, and the wait goes on: a valid answer may still come.
                    self.refused("wheels", header, e.to_string());
                    continue;
                }
            };
            if w.header != header {
                continue; // a stale answer (an earlier iteration)
            }
            // Wrong counts are the model's fault, not noise on the bus: stop.
            let wrong = |e: WireError| {
                self.fail(format!(
                    "answered step {}, iteration {} wrongly: {e}",
                    header.step, header.iteration
                ))
            };
            expect_count(Wheels::NAME, "wheels", w.wheels.len(), self.wheel_count())
                .map_err(wrong)?;
            expect_count(Wheels::NAME, "cars", w.cars.len(), self.car_count()).map_err(wrong)?;
            if let Some(r) = &self.relay {
                r.put(bytes).map_err(|e| self.fail(e.to_string()))?;
            }
            return Ok(w);
        }
    }

    fn refused(&mut self, what: &str, header: StepHeader, e: String) {
        eprintln!(
            "track-bridge-node: refused a malformed {what} from {} at step {}: {e}",
            self.who(),
            header.step
        );
        self.last_refusal = Some(e);
    }
}

impl VehicleParticipant for RemoteVehicle {
    /// The vehicle's own name (from its hello): the same as in-process.
    fn name(&self) -> String {
        self.hello.model.clone()
    }
    fn wheel_count(&self) -> usize {
        self.hello.wheelsets as usize
    }
    fn car_count(&self) -> usize {
        self.hello.cars as usize
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        self.hello.static_forces_n.clone()
    }
    fn committed_wheels(&self) -> Vec<WheelState> {
        self.committed_wheels.clone()
    }
    fn advance(&mut self, forces: &[f64]) -> Result<Vec<WheelState>, ParticipantError> {
        match self.begin_advance(forces)? {
            Some(w) => Ok(w),
            None => self.finish_advance(),
        }
    }
    fn begin_advance(
        &mut self,
        forces: &[f64],
    ) -> Result<Option<Vec<WheelState>>, ParticipantError> {
        self.iteration += 1;
        let header = StepHeader::new(self.committed_step + 1, self.iteration);
        let m = Advance {
            header,
            contact_forces_n: forces.to_vec(),
        };
        self.advance
            .put(encode(&m))
            .map_err(|e| self.fail(e.to_string()))?;
        self.pending = Some(header);
        Ok(None)
    }
    fn finish_advance(&mut self) -> Result<Vec<WheelState>, ParticipantError> {
        let header = self
            .pending
            .take()
            .ok_or_else(|| self.fail("finish_advance without a pending advance"))?;
        let w = self.await_wheels(header)?;
        self.predicted_cars = w.cars.iter().map(car_from_wire).collect();
        Ok(w.wheels.iter().map(wheel_from_wire).collect())
    }
    /// One-way: the vehicle commits on receipt (links are ordered, so it does
    /// so before the next advance); the accelerations came with the wheels.
    fn commit(&mut self) -> Result<Vec<CarAcceleration>, ParticipantError> {
        let header = StepHeader::new(self.committed_step + 1, 0);
        if self.iteration == 0 {
            return Err(self.fail(format!("commit of step {} without an advance", header.step)));
        }
        self.commit
            .put(encode(&Commit { header }))
            .map_err(|e| self.fail(e.to_string()))?;
        self.committed_step += 1;
        self.iteration = 0;
        Ok(std::mem::take(&mut self.predicted_cars))
    }
}
