//! Who may join a run: the master's handshake rules as a state machine with
//! no I/O. Each hello is offered with the vehicle id it came from; the
//! answer says whether to welcome it, welcome it again (a repeated hello),
//! or refuse it (and stop: a run with a wrong participant must not start).

use crate::wire::describe_vehicle;
use railcosim_msgs::vehicle_to_master::Hello;
use railcosim_msgs::{decode, WireError};

#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// A new participant: welcome it (the hello is kept).
    Admit(Hello),
    /// A hello from a participant already admitted (sent before our welcome
    /// arrived): welcome it again.
    Repeat,
    /// Refuse `who` because of `reason`.
    Refuse { who: String, reason: String },
}

/// The train's cars and the scenario the master runs; the participants so far.
#[derive(Debug, Clone)]
pub struct Admission {
    train_cars: u32,
    digest: String,
    joined: Vec<(String, Hello)>,
}

impl Admission {
    pub fn new(train_cars: u32, scenario_digest: impl Into<String>) -> Self {
        Admission {
            train_cars,
            digest: scenario_digest.into(),
            joined: Vec::new(),
        }
    }

    /// Judge the hello `bytes` from vehicle `vid`.
    pub fn offer(&mut self, vid: &str, bytes: &[u8]) -> Decision {
        if self.joined.iter().any(|(v, _)| v == vid) {
            return Decision::Repeat;
        }
        let refuse = |who: String, reason: String| Decision::Refuse { who, reason };
        let hello: Hello = match decode(bytes) {
            Ok(h) => h,
            Err(WireError::Version { got, expected, .. }) => {
                return refuse(
                    format!("vehicle node {vid}"),
                    format!("protocol version {got}; the track-bridge node speaks protocol {expected} only (coupling windows and affine responses, docs/protocol.md)"),
                )
            }
            Err(e) => return refuse(format!("vehicle node {vid}"), format!("malformed hello: {e}")),
        };
        let who = describe_vehicle(vid, &hello);
        if hello.scenario_digest != self.digest {
            return refuse(
                who,
                format!(
                    "scenario digest {} differs from the track-bridge node's {} (the two were given different scenarios)",
                    hello.scenario_digest, self.digest
                ),
            );
        }
        let train = self.train_cars;
        let last = hello.first_car as u64 + hello.cars as u64 - 1;
        if hello.cars == 0 || last > train as u64 {
            return refuse(who, format!("cars outside the {train}-car train"));
        }
        if hello.wheelsets as u64 != 4 * hello.cars as u64 {
            return refuse(
                who,
                format!(
                    "{} wheelsets for {} cars (4 per car)",
                    hello.wheelsets, hello.cars
                ),
            );
        }
        if let Some((ovid, o)) = self.joined.iter().find(|(_, h)| {
            hello.first_car < h.first_car + h.cars && h.first_car < hello.first_car + hello.cars
        }) {
            return refuse(
                who,
                format!(
                    "its cars overlap those of {} (each car must be owned once)",
                    describe_vehicle(ovid, o)
                ),
            );
        }
        self.joined.push((vid.to_string(), hello.clone()));
        Decision::Admit(hello)
    }

    /// Do the admitted vehicles cover the train? (Overlaps are refused, so
    /// covering every car once is counting them.)
    pub fn complete(&self) -> bool {
        self.joined.iter().map(|(_, h)| h.cars).sum::<u32>() >= self.train_cars
    }

    /// The cars (1-based) that no admitted vehicle owns.
    pub fn missing_cars(&self) -> Vec<u32> {
        (1..=self.train_cars)
            .filter(|c| {
                !self
                    .joined
                    .iter()
                    .any(|(_, h)| (h.first_car..h.first_car + h.cars).contains(c))
            })
            .collect()
    }

    pub fn train_cars(&self) -> u32 {
        self.train_cars
    }
}
