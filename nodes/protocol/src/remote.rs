//! A vehicle on the bus seen from the master: the coupling's
//! `VehicleParticipant` answered by advance/wheels/commit messages.

use crate::presence::Presence;
use crate::transport::{Inlet, Outlet, Transport};
use crate::wire::{car_from_wire, describe_vehicle, per_step, response_from_wire, wheel_from_wire};
use crate::ProtocolError;
use railcosim_coupling::{
    AffineResponse, CarAcceleration, ParticipantError, VehicleParticipant, WheelState,
};
use railcosim_msgs::master_to_vehicle::{Advance, Commit};
use railcosim_msgs::vehicle_to_master::{expect_count, Committed, Hello, Wheels};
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
    /// The advance sent and not yet answered (header, steps).
    pending: Option<(StepHeader, usize)>,
    /// Steps of the last answered advance: what a commit commits.
    answered: Option<usize>,
    /// The commit sent and not yet answered (header, steps).
    committing: Option<(StepHeader, usize)>,
    /// Answers that came while we waited for another (a window's wheels
    /// before the last commit's answer): (kind, bytes).
    early: Vec<(String, Vec<u8>)>,
    /// Its liveliness token went away. (Lost means a token seen to go, not
    /// one not seen yet: a watcher's history may arrive after the first
    /// advance, which must not read as a loss.)
    lost: bool,
}

/// Answers held for later at most (one per outstanding request is enough).
const EARLY_MAX: usize = 4;

impl RemoteVehicle {
    /// Declare the publishers and the inbox of vehicle `vid`, whose hello was
    /// accepted (call before sending the welcome, so that our subscription
    /// is known to the vehicle before it can answer).
    pub fn new(
        t: &dyn Transport,
        run_id: &str,
        vid: &str,
        hello: Hello,
        timeout: Duration,
    ) -> Result<Self, ProtocolError> {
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
            answered: None,
            committing: None,
            early: Vec::new(),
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

    fn out_of_order(&self, m: impl Into<String>) -> ParticipantError {
        ParticipantError::out_of_order(self.who(), m)
    }

    fn transport(&self, e: impl std::fmt::Display) -> ParticipantError {
        ParticipantError::Transport {
            participant: self.who(),
            message: e.to_string(),
        }
    }

    fn wrong(&self, at: String, why: impl std::fmt::Display) -> ParticipantError {
        ParticipantError::WrongAnswer {
            participant: self.who(),
            at,
            why: why.to_string(),
        }
    }

    /// Wait for the answer of `kind` (`wheels`, `committed`) to `header`,
    /// watching the vehicle's liveliness; decoded and checked as `M`.
    fn await_answer<M: Message>(
        &mut self,
        kind: &str,
        header: StepHeader,
        what: &str,
    ) -> Result<M, ParticipantError> {
        let t0 = Instant::now();
        let node = keys::vehicle_node(&self.vid);
        let mut held = std::mem::take(&mut self.early);
        let when = match what {
            "commit" => format!("the commit of step {}", header.step),
            _ => format!("step {}, iteration {}", header.step, header.iteration),
        };
        loop {
            let (got, bytes) = if let Some(i) = held.iter().position(|(k, _)| k == kind) {
                held.remove(i)
            } else {
                self.lost |= self.presence.poll().contains(&node);
                if self.lost {
                    self.early = held;
                    return Err(ParticipantError::Lost {
                        participant: self.who(),
                        at: when,
                    });
                }
                let left = self.timeout.saturating_sub(t0.elapsed());
                if left.is_zero() {
                    self.early = held;
                    return Err(ParticipantError::NoAnswer {
                        participant: self.who(),
                        at: when,
                        timeout_s: self.timeout.as_secs_f64(),
                        last_refusal: self.last_refusal.clone(),
                    });
                }
                let sample = match self
                    .inbox
                    .recv_timeout(left.min(Duration::from_millis(100)))
                {
                    Ok(Some(s)) => s,
                    Ok(None) => continue,
                    Err(e) => return Err(self.transport(e)),
                };
                (sample.suffix().to_string(), sample.payload)
            };
            match got.as_str() {
                k if k == kind => {}
                "wheels" | "committed" => {
                    // The answer to our other outstanding request: keep it.
                    let ours = match got.as_str() {
                        "wheels" => self.pending.map(|p| p.0),
                        _ => self.committing.map(|p| p.0),
                    };
                    if ours.is_some() && peek_header(&bytes) == ours && held.len() < EARLY_MAX {
                        held.push((got, bytes));
                    }
                    continue;
                }
                "hello" => {
                    // A repeated hello is harmless; a malformed one is reported.
                    if let Err(e) = decode::<Hello>(&bytes) {
                        self.refused("hello", header, e.to_string());
                    }
                    continue;
                }
                _ => continue,
            }
            let m: M = match decode(&bytes) {
                Ok(m) => m,
                // A well-formed answer to this very request with a NaN or a
                // wrong count: the model is wrong, waiting will not help.
                Err(
                    e @ (WireError::NonFinite { .. }
                    | WireError::Count { .. }
                    | WireError::Uneven { .. }),
                ) if peek_header(&bytes) == Some(header) => {
                    self.early = held;
                    return Err(self.wrong(when, e));
                }
                Err(e) => {
                    // Refused, reported, and the wait goes on: a valid answer may still come.
                    self.refused(kind, header, e.to_string());
                    continue;
                }
            };
            if peek_header(&bytes) != Some(header) {
                continue; // a stale answer (an earlier iteration)
            }
            self.early = held;
            return Ok(m);
        }
    }

    /// Wrong counts are the model's fault, not noise on the bus.
    fn expect(
        &self,
        what: &'static str,
        field: &'static str,
        got: usize,
        want: usize,
        header: StepHeader,
    ) -> Result<(), ParticipantError> {
        expect_count(what, field, got, want).map_err(|e| {
            self.wrong(
                format!("step {}, iteration {}", header.step, header.iteration),
                e,
            )
        })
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
    fn response(&self) -> Option<AffineResponse> {
        self.hello.response.as_ref().map(response_from_wire)
    }
    fn begin_advance(
        &mut self,
        forces: &[Vec<f64>],
    ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError> {
        self.iteration += 1;
        // A commit sent and not yet answered counts: this advance follows it.
        let header = StepHeader::new(self.committed_step + 1, self.iteration);
        let m = Advance {
            header,
            steps: forces.len() as u32,
            contact_forces_n: forces.iter().flatten().copied().collect(),
        };
        self.advance
            .put(encode(&m))
            .map_err(|e| self.transport(e))?;
        self.pending = Some((header, forces.len()));
        Ok(None)
    }
    fn finish_advance(&mut self) -> Result<Vec<Vec<WheelState>>, ParticipantError> {
        let (header, steps) = self
            .pending
            .ok_or_else(|| self.out_of_order("finish_advance without a pending advance"))?;
        let w: Wheels = self.await_answer("wheels", header, "advance")?;
        self.pending = None;
        self.answered = Some(steps);
        self.expect(
            Wheels::NAME,
            "wheels",
            w.wheels.len(),
            steps * self.wheel_count(),
            header,
        )?;
        let states: Vec<WheelState> = w.wheels.iter().map(wheel_from_wire).collect();
        Ok(per_step(&states, steps))
    }
    /// The vehicle commits on receipt (links are ordered, so it does so
    /// before the next advance) and answers with the accelerations.
    fn begin_commit(
        &mut self,
        final_forces_n: Option<&[Vec<f64>]>,
    ) -> Result<(), ParticipantError> {
        // With forces, the steps they cover (a prediction may reach beyond
        // them, or none be needed); else the prediction answered last.
        let answered = self.answered.take();
        let Some(steps) = final_forces_n.map(|f| f.len()).or(answered) else {
            return Err(self.out_of_order(format!(
                "commit of step {} without an answered advance",
                self.committed_step + 1
            )));
        };
        let header = StepHeader::new(self.committed_step + 1, 0);
        let m = Commit {
            header,
            steps: steps as u32,
            contact_forces_n: final_forces_n.map(|f| f.iter().flatten().copied().collect()),
        };
        self.commit.put(encode(&m)).map_err(|e| self.transport(e))?;
        self.committing = Some((header, steps));
        self.committed_step += steps as u64;
        self.iteration = 0;
        Ok(())
    }
    fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError> {
        let (header, steps) = self
            .committing
            .ok_or_else(|| self.out_of_order("finish_commit without a commit"))?;
        let c: Committed = self.await_answer("committed", header, "commit")?;
        self.committing = None;
        self.expect(
            Committed::NAME,
            "cars",
            c.cars.len(),
            steps * self.car_count(),
            header,
        )?;
        let cars: Vec<CarAcceleration> = c.cars.iter().map(car_from_wire).collect();
        Ok(per_step(&cars, steps))
    }
}
