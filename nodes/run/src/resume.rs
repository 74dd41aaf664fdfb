//! Checkpoints and resume (docs/logs.md "Checkpoints and resume"). A run is
//! coupled in segments of `run.checkpoint_every` steps; between two nothing
//! is in flight, and the master's, the track's and the totals' state is one
//! [`Checkpoint`]. A run restarts from it with every model built again from
//! the scenario: the track and the master are restored, each vehicle is
//! brought to the checkpoint's step by replaying its recorded inputs (any
//! deterministic participant can be, in any language), and the monitor's
//! histories by the recorded steps. The rest of the run is then what it
//! would have been, bit for bit.

use crate::{Accumulator, RunError};
use railcosim_coupling::{CarAcceleration, CouplingState, Master, VehicleParticipant, WheelState};
use railcosim_msgs::master_to_logger::{Checkpoint, CouplingCheckpoint, TrackCheckpoint};
use railcosim_msgs::to_monitor::Step;
use railcosim_msgs::PROTOCOL_VERSION;
use railcosim_protocol::{
    per_step, wheel_from_wire, wheel_to_wire, Recorded, SharedSink, VehicleIdentity,
};
use railcosim_scenario::Scenario;
use railcosim_track_bridge::{TrackBridge, TrackSnapshot, TrackState};

/// Most steps one commit carries (the protocol's bound on a window).
pub const MAX_COMMIT_STEPS: usize = 1000;

/// Where a run restarts: its latest checkpoint and every step before it.
#[derive(Debug, Clone)]
pub struct Restore {
    pub checkpoint: Checkpoint,
    /// The recorded steps 1 … checkpoint.step, in order.
    pub steps: Vec<Step>,
    /// Every wheelset's state at step 0, in train order (the hellos'): the
    /// track is built from it, as at the start of the run.
    pub initial_wheels: Vec<WheelState>,
}

/// One committed window of a vehicle as its log has it: what the master
/// sent it, and what it answered.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowInput {
    /// First step of the window.
    pub first_step: u64,
    pub steps: usize,
    /// The forces of the advance whose prediction a commit without forces
    /// commits (per step, the vehicle's wheelsets); None with forces.
    pub advance: Option<Vec<Vec<f64>>>,
    /// The commit's forces (an exact response), per step.
    pub commit: Option<Vec<Vec<f64>>>,
    /// The car-body accelerations it answered, per step.
    pub cars: Vec<Vec<CarAcceleration>>,
}

fn bits_equal(a: &CarAcceleration, b: &CarAcceleration) -> bool {
    a.centre_ms2.to_bits() == b.centre_ms2.to_bits()
        && a.front_ms2.to_bits() == b.front_ms2.to_bits()
        && a.rear_ms2.to_bits() == b.rear_ms2.to_bits()
}

/// Bring a fresh vehicle (at step 0) to the end of `script` by sending it
/// the recorded commits again (consecutive commits with forces as one, up to
/// [`MAX_COMMIT_STEPS`]) and, before a commit without forces, the advance it
/// commits. Every answer must equal the recorded one bit for bit: a vehicle
/// that is not the recorded model, or not deterministic, is refused here
/// rather than giving a different run. Returns the steps committed.
pub fn fast_forward(
    v: &mut dyn VehicleParticipant,
    script: &[WindowInput],
) -> Result<u64, RunError> {
    let mut step = 0u64;
    let mut i = 0;
    let name = v.name();
    let fail = |m: String| RunError::Resume(format!("vehicle {name}: {m}"));
    while i < script.len() {
        let w = &script[i];
        if w.first_step != step + 1 {
            return Err(fail(format!(
                "the log's window at step {} does not follow step {step}",
                w.first_step
            )));
        }
        // A batch: this window, and the windows with forces after it.
        let (forces, expected): (Option<Vec<Vec<f64>>>, Vec<&Vec<CarAcceleration>>) =
            match &w.commit {
                Some(_) => {
                    let mut f = Vec::new();
                    let mut cars = Vec::new();
                    while let Some(x) = script.get(i) {
                        let Some(c) = &x.commit else { break };
                        if f.len() + c.len() > MAX_COMMIT_STEPS
                            || x.first_step != step + 1 + f.len() as u64
                        {
                            break;
                        }
                        f.extend(c.iter().cloned());
                        cars.extend(x.cars.iter());
                        i += 1;
                    }
                    (Some(f), cars)
                }
                None => {
                    let a = w.advance.as_ref().ok_or_else(|| {
                        fail(format!(
                            "the log has no advance before the commit of step {}",
                            w.first_step
                        ))
                    })?;
                    v.advance(a).map_err(|e| fail(e.to_string()))?;
                    i += 1;
                    (None, w.cars.iter().collect())
                }
            };
        v.begin_commit(forces.as_deref())
            .map_err(|e| fail(e.to_string()))?;
        let got = v.finish_commit().map_err(|e| fail(e.to_string()))?;
        if got.len() != expected.len() {
            return Err(fail(format!(
                "committed {} steps from step {}, the log has {}",
                got.len(),
                step + 1,
                expected.len()
            )));
        }
        for (k, (g, e)) in got.iter().zip(&expected).enumerate() {
            let at = step + 1 + k as u64;
            if g.len() != e.len() || !g.iter().zip(e.iter()).all(|(a, b)| bits_equal(a, b)) {
                let (a, b) = (
                    g.first().copied().unwrap_or_default(),
                    e.first().copied().unwrap_or_default(),
                );
                return Err(fail(format!(
                    "replaying its recorded inputs, step {at} gave car-body accelerations {:e}, … where the log has {:e}, …: not the recorded model, or not deterministic",
                    a.centre_ms2, b.centre_ms2
                )));
            }
        }
        step += got.len() as u64;
    }
    Ok(step)
}

/// The run's state at a checkpoint (between two segments).
pub fn checkpoint_of(s: &Scenario, master: &Master<TrackBridge>, acc: &Accumulator) -> Checkpoint {
    let c = master.state();
    let t = master.track.snapshot();
    Checkpoint {
        protocol: PROTOCOL_VERSION,
        step: c.step,
        scenario_digest: s.digest(),
        coupling: CouplingCheckpoint {
            forces_n: c.forces_n,
            previous_forces_n: c.previous_forces_n,
        },
        track: TrackCheckpoint {
            u: t.committed.u,
            v: t.committed.v,
            a: t.committed.a,
            wheels: t.committed.wheels.iter().map(wheel_to_wire).collect(),
            forces_n: t.committed.forces,
            in_contact: t.in_contact,
            contact_loss_events: t.contact_loss_events,
            newton_iterations_max: t.newton_iterations_max as u64,
            solves: t.solves,
            newton_iterations_total: t.newton_iterations_total,
        },
        totals: acc.totals(),
        digest: String::new(),
    }
    .sealed()
}

/// Restore the master (coupling and track) and the totals from `r`; the
/// vehicles are brought to the same step separately ([`fast_forward`]).
pub fn restore(
    s: &Scenario,
    master: &mut Master<TrackBridge>,
    acc: &mut Accumulator,
    r: &Restore,
) -> Result<(), RunError> {
    let c = &r.checkpoint;
    let bad = |m: String| RunError::Resume(format!("the checkpoint of step {}: {m}", c.step));
    if c.scenario_digest != s.digest() {
        return Err(bad(format!(
            "it is of scenario {}, this run's is {}",
            c.scenario_digest,
            s.digest()
        )));
    }
    if c.digest != c.compute_digest() {
        return Err(bad("its digest does not match its contents".into()));
    }
    if r.steps.len() as u64 != c.step
        || r.steps
            .iter()
            .enumerate()
            .any(|(i, st)| st.header.step != i as u64 + 1)
    {
        return Err(bad(format!(
            "the log's steps before it are not 1 … {} in order ({} of them)",
            c.step,
            r.steps.len()
        )));
    }
    if c.totals.steps != c.step {
        return Err(bad(format!("its totals count {} steps", c.totals.steps)));
    }
    let t = &c.track;
    master
        .track
        .restore(TrackSnapshot {
            committed: TrackState {
                step: c.step,
                u: t.u.clone(),
                v: t.v.clone(),
                a: t.a.clone(),
                wheels: t.wheels.iter().map(wheel_from_wire).collect(),
                forces: t.forces_n.clone(),
            },
            in_contact: t.in_contact.clone(),
            contact_loss_events: t.contact_loss_events,
            newton_iterations_max: t.newton_iterations_max as usize,
            solves: t.solves,
            newton_iterations_total: t.newton_iterations_total,
        })
        .map_err(|e| bad(e.to_string()))?;
    master
        .restore(CouplingState {
            step: c.step,
            forces_n: c.coupling.forces_n.clone(),
            previous_forces_n: c.coupling.previous_forces_n.clone(),
        })
        .map_err(|e| bad(e.to_string()))?;
    acc.restore(&c.totals, &r.steps).map_err(bad)?;
    Ok(())
}

/// Topic of the checkpoint records (below the run's root).
pub use railcosim_msgs::master_to_logger::CHECKPOINT_TOPIC;

/// Where a log lets a run restart, read from its wire records in order.
#[derive(Debug, Clone, Default)]
pub struct ResumePoint {
    /// The latest checkpoint with every step and every vehicle window
    /// before it; None: the run restarts from step 0.
    pub restore: Option<Restore>,
    /// Per vehicle id: its hello's bytes and the windows it committed up to
    /// the checkpoint.
    pub vehicles: std::collections::BTreeMap<String, (Vec<u8>, Vec<WindowInput>)>,
    /// The records up to and including the checkpoint (topic, bytes): the
    /// new log starts with them, so it is the whole run's.
    pub records: Vec<(String, Vec<u8>)>,
    /// The last step the records hold (for the report: the work after the
    /// checkpoint is done again).
    pub last_step: u64,
}

/// A vehicle joining the run as `id`: at a resume, brought to the
/// checkpoint (the log must hold it, with the same hello: the same model,
/// cars and scenario); with a log, recorded as the logger node records the
/// bus, so the in-process and the distributed run write the same log.
/// `hello` is its hello's bytes as it gave it; `missing` is said when the
/// log has no vehicle of that id.
pub fn enrol(
    mut v: Box<dyn VehicleParticipant>,
    id: &VehicleIdentity,
    hello: &[u8],
    point: Option<&ResumePoint>,
    sink: Option<SharedSink>,
    missing: &str,
) -> Result<Box<dyn VehicleParticipant>, RunError> {
    let resume = |m: String| RunError::Resume(m);
    if let Some(p) = point {
        let Some((logged, script)) = p.vehicles.get(&id.vid) else {
            return Err(resume(format!(
                "vehicle {} is not in the log (it has {}): {missing}",
                id.vid,
                p.vehicles.keys().cloned().collect::<Vec<_>>().join(", ")
            )));
        };
        if logged.as_slice() != hello {
            return Err(RunError::Refused(format!(
                "vehicle {}'s hello ({}) is not the one in the log: a resumed run needs the same model",
                id.vid,
                v.name()
            )));
        }
        fast_forward(v.as_mut(), script).map_err(|e| match e {
            RunError::Resume(m) => RunError::Refused(m),
            e => e,
        })?;
    }
    Ok(match (sink, point) {
        (Some(s), Some(p)) => Box::new(Recorded::resumed(v, &id.vid, s, p.step())),
        (Some(s), None) => Box::new(
            Recorded::new(v, id, s).map_err(|e| resume(format!("recording the handshake: {e}")))?,
        ),
        (None, _) => v,
    })
}

impl ResumePoint {
    pub fn step(&self) -> u64 {
        self.restore
            .as_ref()
            .map(|r| r.checkpoint.step)
            .unwrap_or(0)
    }
}

/// Read the records of a run's log (its wire channels, in log order; other
/// topics are skipped). Every message is decoded with the protocol's checks;
/// one that does not decode ends the readable part there (`err` names it).
pub fn resume_point<'a>(
    records: impl IntoIterator<Item = (&'a str, &'a [u8])>,
) -> Result<ResumePoint, String> {
    use railcosim_msgs::master_to_vehicle::{Advance, Commit};
    use railcosim_msgs::vehicle_to_master::{Committed, Hello};
    use railcosim_msgs::{decode, StepHeader};
    use std::collections::BTreeMap;

    /// A commit's header, steps, the advance it commits and its forces.
    type PendingCommit = (
        StepHeader,
        usize,
        Option<Vec<Vec<f64>>>,
        Option<Vec<Vec<f64>>>,
    );
    #[derive(Default)]
    struct Vehicle {
        hello: Vec<u8>,
        windows: Vec<WindowInput>,
        advance: Option<(StepHeader, Vec<Vec<f64>>)>,
        commit: Option<PendingCommit>,
    }
    let mut vehicles: BTreeMap<String, Vehicle> = BTreeMap::new();
    let mut kept: Vec<(String, Vec<u8>)> = Vec::new();
    let mut steps: Vec<Step> = Vec::new();
    // At the latest usable checkpoint: it, the records, steps and windows then.
    let mut best: Option<(Checkpoint, usize, usize, BTreeMap<String, usize>)> = None;
    let mut last_step = 0;
    for (topic, data) in records {
        let parts: Vec<&str> = topic.split('/').collect();
        let bad = |e: railcosim_msgs::WireError| format!("{topic}: {e}");
        match parts.as_slice() {
            ["vehicle_to_master", vid, "hello"] => {
                decode::<Hello>(data).map_err(bad)?;
                let v = vehicles.entry(vid.to_string()).or_default();
                if v.hello.is_empty() {
                    v.hello = data.to_vec();
                }
            }
            ["master_to_vehicle", vid, "advance"] => {
                let m: Advance = decode(data).map_err(bad)?;
                let f = per_step(&m.contact_forces_n, m.steps as usize);
                vehicles.entry(vid.to_string()).or_default().advance = Some((m.header, f));
            }
            ["master_to_vehicle", vid, "commit"] => {
                let m: Commit = decode(data).map_err(bad)?;
                let v = vehicles.entry(vid.to_string()).or_default();
                let steps = m.steps as usize;
                let advance = match (&m.contact_forces_n, &v.advance) {
                    (None, Some((h, f))) if h.step == m.header.step => Some(f.clone()),
                    _ => None,
                };
                let forces = m.contact_forces_n.as_ref().map(|f| per_step(f, steps));
                v.commit = Some((m.header, steps, advance, forces));
            }
            ["vehicle_to_master", vid, "committed"] => {
                let m: Committed = decode(data).map_err(bad)?;
                let v = vehicles.entry(vid.to_string()).or_default();
                if let Some((h, n, advance, commit)) = v.commit.take() {
                    if h == m.header && n > 0 && m.cars.len().is_multiple_of(n) {
                        let per = m.cars.len() / n;
                        let cars = m
                            .cars
                            .chunks(per.max(1))
                            .map(|c| {
                                c.iter()
                                    .map(|x| CarAcceleration {
                                        centre_ms2: x.centre_ms2,
                                        front_ms2: x.front_ms2,
                                        rear_ms2: x.rear_ms2,
                                    })
                                    .collect()
                            })
                            .collect();
                        v.windows.push(WindowInput {
                            first_step: h.step,
                            steps: n,
                            advance,
                            commit,
                            cars,
                        });
                    }
                }
            }
            ["to_monitor", "step"] => {
                let m: Step = decode(data).map_err(bad)?;
                last_step = last_step.max(m.header.step);
                steps.push(m);
            }
            ["checkpoint", "track-bridge"] => {
                let c: Checkpoint = decode(data).map_err(bad)?;
                let complete = steps.len() as u64 == c.step
                    && vehicles
                        .values()
                        .all(|v| v.windows.iter().map(|w| w.steps as u64).sum::<u64>() == c.step);
                if complete {
                    let lens = vehicles
                        .iter()
                        .map(|(k, v)| (k.clone(), v.windows.len()))
                        .collect();
                    best = Some((c, kept.len() + 1, steps.len(), lens));
                }
            }
            ["master_to_vehicle", _, "welcome"] | ["vehicle_to_master", _, "wheels"] => {}
            _ => continue,
        }
        kept.push((topic.to_string(), data.to_vec()));
    }
    let mut out = ResumePoint {
        last_step,
        ..Default::default()
    };
    match best {
        Some((checkpoint, records, nsteps, lens)) => {
            kept.truncate(records);
            steps.truncate(nsteps);
            for (vid, mut v) in vehicles {
                v.windows.truncate(lens.get(&vid).copied().unwrap_or(0));
                out.vehicles.insert(vid, (v.hello, v.windows));
            }
            out.records = kept;
            // Train order: by each hello's first car.
            let mut hellos: Vec<Hello> = out
                .vehicles
                .values()
                .map(|(h, _)| decode::<Hello>(h))
                .collect::<Result<_, _>>()
                .map_err(|e| format!("a hello: {e}"))?;
            hellos.sort_by_key(|h| h.first_car);
            let initial_wheels = hellos
                .iter()
                .flat_map(|h| h.initial_wheels.iter().map(wheel_from_wire))
                .collect();
            out.restore = Some(Restore {
                checkpoint,
                steps,
                initial_wheels,
            });
        }
        None => {
            // From step 0: the handshake's records only.
            out.records = kept
                .into_iter()
                .filter(|(t, _)| t.ends_with("/hello") || t.ends_with("/welcome"))
                .collect();
            for (vid, v) in vehicles {
                out.vehicles.insert(vid, (v.hello, Vec::new()));
            }
        }
    }
    Ok(out)
}
