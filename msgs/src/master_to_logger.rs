//! Messages from the coupling master to the logger.

use crate::{Message, WireError};
use serde::{Deserialize, Serialize};

/// One message of the run as the master sent or accepted it: its key below
/// the run's root (`master_to_vehicle/cars-1-10/advance`) and its bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub topic: String,
    pub data: Vec<u8>,
}

/// The master's messages of one stretch of the run (a coupling window or a
/// few), in the order it sent or used them; the last journal holds the End.
/// One message per stretch keeps the logger off the vehicles' critical path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Journal {
    pub protocol: u32,
    /// The journal's number in the run, from 1: the logger writes journal
    /// n + 1 after n only, so a repeated (or stale) copy is dropped, never
    /// written twice.
    pub seq: u64,
    pub records: Vec<Record>,
}

impl Message for Journal {
    const NAME: &'static str = "Journal";
    const LAYOUT: &'static str =
        "protocol u32, seq u64, records Vec<Record { topic String, data Vec<u8> }>";
    fn protocol(&self) -> u32 {
        self.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        Ok(())
    }
}

/// The whole state of a run where a checkpointed segment ends (docs/logs.md
/// "Checkpoints"): the coupling master's, the track-bridge's and the run's
/// running totals. Nothing is in flight there; the vehicles are brought to
/// the same step by replaying their recorded inputs and the monitor by its
/// recorded steps, so this is all `railcosim resume` needs besides the log.
/// Journaled on topic `checkpoint/track-bridge`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    pub protocol: u32,
    /// Steps committed (the last step the state includes).
    pub step: u64,
    /// The scenario the state belongs to.
    pub scenario_digest: String,
    pub coupling: CouplingCheckpoint,
    pub track: TrackCheckpoint,
    pub totals: RunTotals,
    /// FNV-1a 64 of this message's bytes before this field (16 hex digits):
    /// a checkpoint damaged or edited by hand is not restored.
    pub digest: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CouplingCheckpoint {
    /// Contact forces of the last committed step (N), every wheelset in train order.
    pub forces_n: Vec<f64>,
    /// Of the step before, for the predictor.
    pub previous_forces_n: Option<Vec<f64>>,
}

/// The track-bridge's committed state (Newmark: displacement, velocity,
/// acceleration of every degree of freedom, rail then bridge modes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackCheckpoint {
    pub u: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    /// The wheel states the last step was solved for.
    pub wheels: Vec<crate::vehicle_to_master::Wheel>,
    pub forces_n: Vec<f64>,
    pub in_contact: Vec<bool>,
    pub contact_loss_events: u64,
    pub newton_iterations_max: u64,
    pub solves: u64,
    pub newton_iterations_total: u64,
}

/// The summary's running totals over the committed steps (the per-step
/// histories are rebuilt from the log's steps).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunTotals {
    pub steps: u64,
    pub iterations_sum: u64,
    pub iterations_max: u64,
    pub exchanges: u64,
    pub residual_max: f64,
    pub unconverged: u64,
    pub deflection_max_m: f64,
    pub acceleration_max_ms2: f64,
    pub out_of_contact_steps: u64,
}

impl Checkpoint {
    /// The digest of everything before the digest field.
    pub fn compute_digest(&self) -> String {
        let bytes = crate::encode(&Checkpoint {
            digest: String::new(),
            ..self.clone()
        });
        // The empty digest is its u64 length, 8 zero bytes, at the end.
        let body = &bytes[..bytes.len() - 8];
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in body {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        format!("{h:016x}")
    }

    pub fn sealed(mut self) -> Self {
        self.digest = self.compute_digest();
        self
    }
}

impl Message for Checkpoint {
    const NAME: &'static str = "Checkpoint";
    const LAYOUT: &'static str = "protocol u32, step u64, scenario_digest String, \
coupling CouplingCheckpoint { forces_n Vec<f64>, previous_forces_n Option<Vec<f64>> }, \
track TrackCheckpoint { u Vec<f64>, v Vec<f64>, a Vec<f64>, wheels Vec<Wheel>, forces_n Vec<f64>, \
in_contact Vec<bool>, contact_loss_events u64, newton_iterations_max u64, solves u64, newton_iterations_total u64 }, \
totals RunTotals { steps u64, iterations_sum u64, iterations_max u64, exchanges u64, residual_max f64, \
unconverged u64, deflection_max_m f64, acceleration_max_ms2 f64, out_of_contact_steps u64 }, digest String";
    fn protocol(&self) -> u32 {
        self.protocol
    }
    fn check(&self) -> Result<(), WireError> {
        let t = &self.track;
        let n = t.u.len();
        for (field, got) in [("track.v", t.v.len()), ("track.a", t.a.len())] {
            if got != n {
                return Err(WireError::Count {
                    what: Self::NAME,
                    field,
                    got,
                    expected: n,
                });
            }
        }
        let w = self.coupling.forces_n.len();
        for (field, got) in [
            ("track.wheels", t.wheels.len()),
            ("track.forces_n", t.forces_n.len()),
            ("track.in_contact", t.in_contact.len()),
        ] {
            if got != w {
                return Err(WireError::Count {
                    what: Self::NAME,
                    field,
                    got,
                    expected: w,
                });
            }
        }
        let vectors = [
            ("track.u", &t.u),
            ("track.v", &t.v),
            ("track.a", &t.a),
            ("track.forces_n", &t.forces_n),
            ("coupling.forces_n", &self.coupling.forces_n),
        ];
        for (name, v) in vectors.into_iter().chain(
            self.coupling
                .previous_forces_n
                .as_ref()
                .map(|p| ("coupling.previous_forces_n", p)),
        ) {
            for (i, x) in v.iter().enumerate() {
                crate::finite(Self::NAME, || format!("{name}[{i}]"), *x)?;
            }
        }
        for (i, wh) in t.wheels.iter().enumerate() {
            for (f, x) in [("x_m", wh.x_m), ("w_m", wh.w_m), ("v_ms", wh.v_ms)] {
                crate::finite(Self::NAME, || format!("track.wheels[{i}].{f}"), x)?;
            }
        }
        crate::finite(
            Self::NAME,
            || "totals.residual_max".into(),
            self.totals.residual_max,
        )?;
        if self.digest != self.compute_digest() {
            return Err(WireError::Malformed {
                what: Self::NAME,
                detail: format!(
                    "its digest {} is not that of its contents ({}): damaged or edited",
                    self.digest,
                    self.compute_digest()
                ),
            });
        }
        Ok(())
    }
}

/// Topic of the checkpoint records in a run's log (below the run's root):
/// the master's [`Checkpoint`] at every segment's end.
pub const CHECKPOINT_TOPIC: &str = "checkpoint/track-bridge";
