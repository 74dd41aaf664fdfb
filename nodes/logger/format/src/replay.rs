//! Re-run one node against a log's recorded inputs and compare its outputs
//! bit for bit: the vehicle models against the recorded advances and
//! commits, or the coupling master with the track-bridge against the
//! recorded vehicle answers.

use crate::diff::{first_difference, to_json};
use crate::{message_type, LogContents, LogError, LogMessage};
use railcosim_coupling::{CarAcceleration, ParticipantError, VehicleParticipant, WheelState};
use railcosim_msgs::master_to_vehicle::{Advance, Commit};
use railcosim_msgs::vehicle_to_master::{Committed, Hello, Wheels};
use railcosim_msgs::{decode, encode, StepHeader};
use railcosim_protocol::{
    car_from_wire, committed_of, hello_of, per_step, response_from_wire, step_message,
    wheel_from_wire, wheels_of, Admission, AffineResponse, Decision, VehicleIdentity,
};
use railcosim_scenario::{CarRange, Scenario};
use std::cell::RefCell;
use std::collections::{BTreeMap, VecDeque};
use std::rc::Rc;

/// The first difference a replay found.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// The step and iteration of the message, for those that have them (a
    /// hello has none).
    pub at: Option<StepHeader>,
    pub channel: String,
    pub field: String,
    pub recorded: String,
    pub replayed: String,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some(h) = self.at {
            write!(f, "step {}, iteration {}, ", h.step, h.iteration)?;
        }
        write!(
            f,
            "channel {}, field {}: recorded {} vs replayed {}",
            self.channel, self.field, self.recorded, self.replayed
        )
    }
}

/// The node to re-run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Node {
    Vehicle,
    TrackBridge,
}

/// Messages compared, and the first mismatch if any.
pub type ReplayResult = (u64, Option<Mismatch>);

pub fn replay(c: &LogContents, s: &Scenario, node: Node) -> Result<ReplayResult, LogError> {
    if !c
        .messages
        .iter()
        .any(|m| message_type(&m.topic) == "Advance")
    {
        return Err(LogError::Content(
            "the log holds nothing to replay: it records no advance (the run ended before its first step)".into(),
        ));
    }
    match node {
        Node::Vehicle => replay_vehicles(c, s),
        Node::TrackBridge => replay_track(c, s),
    }
}

fn compare(topic: &str, recorded: &[u8], replayed: &[u8]) -> Option<Mismatch> {
    if recorded == replayed {
        return None;
    }
    // Only the step channels begin with a header; a hello's first bytes are
    // its protocol version and a string.
    let at = if message_type(topic) == "Hello" {
        None
    } else {
        railcosim_msgs::peek_header(recorded)
    };
    let (field, a, b) = first_difference(
        &to_json(topic, recorded, false),
        &to_json(topic, replayed, false),
        String::new(),
    )
    .unwrap_or((
        "(bytes)".into(),
        format!("{recorded:?}"),
        format!("{replayed:?}"),
    ));
    Some(Mismatch {
        at,
        channel: topic.into(),
        field,
        recorded: a,
        replayed: b,
    })
}

/// The vehicles of a log: (vid, hello), in train order. Each hello is
/// judged by the master's own handshake rules against the logged scenario
/// (a log is input like a live hello: its cars, wheelsets and digest decide
/// what is built), and together they must cover the train.
pub(crate) fn vehicles_of(c: &LogContents, s: &Scenario) -> Result<Vec<(String, Hello)>, LogError> {
    let mut admission = Admission::new(s.train.cars as u32, s.digest());
    let mut v = Vec::new();
    for m in &c.messages {
        if message_type(&m.topic) == "Hello" {
            let vid = m.topic.split('/').nth(1).unwrap_or("");
            match admission.offer(vid, &m.data) {
                Decision::Admit(h) => v.push((vid.to_string(), h)),
                Decision::Repeat => {}
                Decision::Refuse { who, reason } => {
                    return Err(LogError::Content(format!(
                        "the log's hello on {} ({who}) would be refused live: {reason}",
                        m.topic
                    )))
                }
            }
        }
    }
    if v.is_empty() {
        return Err(LogError::Content("the log has no vehicle hello".into()));
    }
    if !admission.complete() {
        return Err(LogError::Content(format!(
            "the log's hellos leave cars {:?} of the {}-car train without a vehicle",
            admission.missing_cars(),
            admission.train_cars()
        )));
    }
    v.sort_by_key(|(_, h)| h.first_car);
    Ok(v)
}

/// Rebuild each vehicle from the logged scenario and its cars, feed it the
/// recorded advances and commits, and compare its hello and every answer.
fn replay_vehicles(c: &LogContents, s: &Scenario) -> Result<ReplayResult, LogError> {
    struct V {
        model: Box<dyn VehicleParticipant>,
        expected: VecDeque<Vec<u8>>,
    }
    let mut vs: BTreeMap<String, V> = BTreeMap::new();
    let mut compared = 0u64;
    for (vid, h) in vehicles_of(c, s)? {
        let range = CarRange {
            first: h.first_car as usize,
            last: (h.first_car + h.cars - 1) as usize,
        };
        let model = railcosim_vehicle::build_cars(s, range)
            .map_err(|e| LogError::Content(format!("rebuilding vehicle {vid}: {e}")))?;
        if model.name() != h.model {
            return Err(LogError::Content(format!(
                "vehicle {vid} is `{}`, not one of railcosim's models (it rebuilds as `{}`): replay that model with its own tools",
                h.model,
                model.name()
            )));
        }
        let mut id = VehicleIdentity::new(vid.clone(), h.first_car, s.digest());
        id.protocol = h.protocol;
        let topic = format!("vehicle_to_master/{vid}/hello");
        if let Some(m) = compare(&topic, &encode(&h), &encode(&hello_of(&id, &*model))) {
            return Ok((compared, Some(m)));
        }
        compared += 1;
        vs.insert(
            vid,
            V {
                model,
                expected: VecDeque::new(),
            },
        );
    }
    let failed = |e: ParticipantError| LogError::Replay(format!("replayed vehicle: {e}"));
    for m in &c.messages {
        let mut parts = m.topic.splitn(3, '/');
        let (dir, vid, _) = (parts.next(), parts.next(), parts.next());
        let Some(v) = vid.and_then(|vid| vs.get_mut(vid)) else {
            continue;
        };
        match (dir, message_type(&m.topic)) {
            (Some("master_to_vehicle"), "Advance") => {
                let adv: Advance = decode(&m.data)
                    .map_err(|e| LogError::Content(format!("recorded advance: {e}")))?;
                let forces = per_step(&adv.contact_forces_n, adv.steps as usize);
                let w = v.model.advance(&forces).map_err(failed)?;
                v.expected.push_back(encode(&wheels_of(adv.header, &w)));
            }
            (Some("master_to_vehicle"), "Commit") => {
                let c: Commit = decode(&m.data)
                    .map_err(|e| LogError::Content(format!("recorded commit: {e}")))?;
                let forces = c
                    .contact_forces_n
                    .as_ref()
                    .map(|f| per_step(f, c.steps as usize));
                v.model.begin_commit(forces.as_deref()).map_err(failed)?;
                let cars = v.model.finish_commit().map_err(failed)?;
                v.expected.push_back(encode(&committed_of(c.header, &cars)));
            }
            (Some("vehicle_to_master"), "Wheels" | "Committed") => {
                let Some(replayed) = v.expected.pop_front() else {
                    return Err(LogError::Content(format!(
                        "recorded {} at step {} without a request before it",
                        m.topic, m.step
                    )));
                };
                if let Some(x) = compare(&m.topic, &m.data, &replayed) {
                    return Ok((compared, Some(x)));
                }
                compared += 1;
            }
            _ => {}
        }
    }
    Ok((compared, None))
}

/// What a replayed track-bridge node shares with its recorded vehicles.
#[derive(Default)]
struct TrackReplay {
    compared: u64,
    mismatch: Option<Mismatch>,
    /// The log ran out (an incomplete log): stop there.
    exhausted: bool,
}

/// A vehicle that answers with what the log recorded, and checks that the
/// master asks exactly what it asked then.
struct Recorded {
    vid: String,
    hello: Hello,
    /// (advance bytes, wheels bytes) in order.
    exchanges: VecDeque<(Vec<u8>, Vec<u8>)>,
    /// (commit bytes, committed bytes) in order.
    commits: VecDeque<(Vec<u8>, Vec<u8>)>,
    committed: u64,
    iteration: u32,
    answered: usize,
    cars: Option<Vec<Vec<CarAcceleration>>>,
    state: Rc<RefCell<TrackReplay>>,
}

impl Recorded {
    fn stop(&self, why: &str) -> ParticipantError {
        ParticipantError::model("replay", why.to_string())
    }

    /// The next recorded request of this kind, checked against the one asked;
    /// returns the recorded answer.
    fn check(
        &mut self,
        commit: bool,
        topic: &str,
        asked: Vec<u8>,
    ) -> Result<Vec<u8>, ParticipantError> {
        let next = if commit {
            self.commits.pop_front()
        } else {
            self.exchanges.pop_front()
        };
        let Some((req, answer)) = next else {
            self.state.borrow_mut().exhausted = true;
            return Err(self.stop("the log ends here"));
        };
        if let Some(m) = compare(topic, &req, &asked) {
            self.state.borrow_mut().mismatch = Some(m);
            return Err(self.stop("mismatch"));
        }
        self.state.borrow_mut().compared += 1;
        Ok(answer)
    }
}

impl VehicleParticipant for Recorded {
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
        self.hello
            .initial_wheels
            .iter()
            .map(wheel_from_wire)
            .collect()
    }
    fn response(&self) -> Option<AffineResponse> {
        self.hello.response.as_ref().map(response_from_wire)
    }
    fn begin_advance(
        &mut self,
        f: &[Vec<f64>],
    ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError> {
        self.iteration += 1;
        let header = StepHeader::new(self.committed + 1, self.iteration);
        let asked = encode(&Advance {
            header,
            steps: f.len() as u32,
            contact_forces_n: f.iter().flatten().copied().collect(),
        });
        let topic = format!("master_to_vehicle/{}/advance", self.vid);
        let wheels = self.check(false, &topic, asked)?;
        let w: Wheels = decode(&wheels).map_err(|e| self.stop(&e.to_string()))?;
        self.answered = w.steps as usize;
        let states: Vec<WheelState> = w.wheels.iter().map(wheel_from_wire).collect();
        Ok(Some(per_step(&states, self.answered)))
    }
    fn begin_commit(&mut self, f: Option<&[Vec<f64>]>) -> Result<(), ParticipantError> {
        let header = StepHeader::new(self.committed + 1, 0);
        let steps = f.map(|f| f.len()).unwrap_or(self.answered);
        let asked = encode(&Commit {
            header,
            steps: steps as u32,
            contact_forces_n: f.map(|f| f.iter().flatten().copied().collect()),
        });
        let topic = format!("master_to_vehicle/{}/commit", self.vid);
        let answer = self.check(true, &topic, asked)?;
        let c: Committed = decode(&answer).map_err(|e| self.stop(&e.to_string()))?;
        let cars: Vec<CarAcceleration> = c.cars.iter().map(car_from_wire).collect();
        self.cars = Some(per_step(&cars, c.steps as usize));
        self.committed += steps as u64;
        self.iteration = 0;
        Ok(())
    }
    fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError> {
        self.cars
            .take()
            .ok_or_else(|| self.stop("no commit recorded"))
    }
}

/// Re-run the coupling master and the track-bridge from the logged scenario
/// against the recorded vehicle answers; compare every advance it sends and
/// every committed step.
fn replay_track(c: &LogContents, s: &Scenario) -> Result<ReplayResult, LogError> {
    let state = Rc::new(RefCell::new(TrackReplay::default()));
    let mut vehicles: Vec<Box<dyn VehicleParticipant>> = Vec::new();
    for (vid, hello) in vehicles_of(c, s)? {
        let pairs = |request: &str, answer: &str| -> VecDeque<(Vec<u8>, Vec<u8>)> {
            let (kr, ka) = (
                format!("master_to_vehicle/{vid}/{request}"),
                format!("vehicle_to_master/{vid}/{answer}"),
            );
            let req: Vec<&LogMessage> = c.topic(&kr).collect();
            let ans: Vec<&LogMessage> = c.topic(&ka).collect();
            req.iter()
                .zip(&ans)
                .map(|(a, w)| (a.data.clone(), w.data.clone()))
                .collect()
        };
        vehicles.push(Box::new(Recorded {
            exchanges: pairs("advance", "wheels"),
            commits: pairs("commit", "committed"),
            vid,
            hello,
            committed: 0,
            iteration: 0,
            answered: 0,
            cars: None,
            state: state.clone(),
        }));
    }
    let mut steps = c.topic("to_monitor/step").map(|m| m.data.clone());
    let dt = s.run.dt_s;
    let st = state.clone();
    let r = railcosim_run::drive(
        s,
        vehicles,
        false,
        &mut |r, _| {
            let mut b = st.borrow_mut();
            if b.mismatch.is_some() {
                return;
            }
            match steps.next() {
                Some(rec) => {
                    match compare("to_monitor/step", &rec, &encode(&step_message(r, dt))) {
                        Some(m) => b.mismatch = Some(m),
                        None => b.compared += 1,
                    }
                }
                None => b.exhausted = true,
            }
        },
        &|| 0.0,
    );
    let mut b = state.borrow_mut();
    if let Err(e) = r {
        if b.mismatch.is_none() && !b.exhausted {
            return Err(LogError::Replay(format!(
                "the replayed track-bridge node failed: {e}"
            )));
        }
    }
    Ok((b.compared, b.mismatch.take()))
}
