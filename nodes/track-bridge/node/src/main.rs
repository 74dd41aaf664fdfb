//! track-bridge-node: the track-bridge subsystem and the coupling master.
//! Answers scenario queries, admits vehicles until their cars cover the
//! train exactly once (`railcosim_protocol::master::handshake`), then drives
//! the crossing step by step over the bus with the same loop as the
//! in-process run, publishing every committed step to the comfort monitor
//! and the logger, and the summary at the end.

use anyhow::anyhow;
use clap::Parser;
use railcosim_args::{failed, BusArgs, CliError, FailureKind, ScenarioArgs, Status};
use railcosim_coupling::VehicleParticipant;
use railcosim_msgs::master_to_logger::{Journal, Record};
use railcosim_msgs::to_monitor::{End, Step, Steps};
use railcosim_msgs::{encode, keys, PROTOCOL_VERSION};
use railcosim_protocol::master::{handshake, wait_logger};
use railcosim_protocol::{
    step_message, Admission, Outlet, Presence, Sink, Transport, VehicleIdentity,
};
use std::cell::RefCell;
use std::rc::Rc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Steps per message to the monitor and the logger at least (20 ms of
/// simulated time at the default step): per-step messages cost the master
/// ~15% at K = 1 in zenoh's threads on a 2-core machine, batches of 64 under 3%
/// (docs/performance.md).
const STREAM_BATCH_STEPS: usize = 64;

/// The master's messages since the last flush, for the logger.
#[derive(Default)]
struct JournalSink {
    records: Vec<Record>,
    /// Journals sent so far (the next one's `seq` is this + 1).
    sent: u64,
}

/// Send `records` to the logger as the next journal.
fn send_journal(
    j: &RefCell<JournalSink>,
    out: &dyn Outlet,
    records: Vec<Record>,
) -> Result<(), railcosim_protocol::TransportError> {
    let seq = {
        let mut j = j.borrow_mut();
        j.sent += 1;
        j.sent
    };
    out.put(encode(&Journal {
        protocol: PROTOCOL_VERSION,
        seq,
        records,
    }))
}

impl Sink for JournalSink {
    fn push(&mut self, topic: &str, data: Vec<u8>) -> Result<(), String> {
        self.records.push(Record {
            topic: topic.to_string(),
            data,
        });
        Ok(())
    }
}

/// The streams off the coupling's critical path: committed steps to the
/// monitor and the journal to the logger, one message each per window.
struct Streams<'a> {
    steps: Vec<Step>,
    step_pub: &'a dyn Outlet,
    journal: Option<(Rc<RefCell<JournalSink>>, &'a dyn Outlet)>,
    /// Hold everything back until a checkpoint (a lost vehicle may rejoin).
    hold: bool,
    /// With `hold`: every record flushed, for the rejoin's resume point.
    sent: Vec<(String, Vec<u8>)>,
    /// A logger hears the journal (else it is kept for a rejoin only).
    relay: bool,
}

impl Streams<'_> {
    fn record(&self, topic: &str, data: Vec<u8>) {
        if let Some((j, _)) = &self.journal {
            let _ = j.borrow_mut().push(topic, data);
        }
    }

    fn flush_steps(&mut self) -> Result<(), railcosim_protocol::TransportError> {
        if !self.steps.is_empty() {
            let batch = Steps {
                protocol: PROTOCOL_VERSION,
                steps: std::mem::take(&mut self.steps),
            };
            self.step_pub.put(encode(&batch))?;
        }
        Ok(())
    }

    /// Flush what was held back (in journals of a bounded size).
    fn flush_held(&mut self) -> Result<(), railcosim_protocol::TransportError> {
        if !self.hold {
            return self.flush();
        }
        for chunk in std::mem::take(&mut self.steps).chunks(RESUME_STEPS_BATCH) {
            self.steps = chunk.to_vec();
            self.flush_steps()?;
        }
        if let Some((j, out)) = &self.journal {
            let records = std::mem::take(&mut j.borrow_mut().records);
            self.sent
                .extend(records.iter().map(|r| (r.topic.clone(), r.data.clone())));
            let mut batch = Vec::new();
            let mut bytes = 0;
            let records = if self.relay { records } else { Vec::new() };
            for r in records {
                bytes += r.data.len() + r.topic.len();
                batch.push(r);
                if bytes >= RESUME_JOURNAL_BYTES {
                    send_journal(j, *out, std::mem::take(&mut batch))?;
                    bytes = 0;
                }
            }
            if !batch.is_empty() {
                send_journal(j, *out, batch)?;
            }
        }
        Ok(())
    }

    /// Drop what was held back since the last checkpoint (it is run again).
    fn discard_held(&mut self) {
        self.steps.clear();
        if let Some((j, _)) = &self.journal {
            j.borrow_mut().records.clear();
        }
    }

    fn flush(&mut self) -> Result<(), railcosim_protocol::TransportError> {
        self.flush_steps()?;
        if let Some((j, out)) = &self.journal {
            let records = std::mem::take(&mut j.borrow_mut().records);
            if self.hold {
                self.sent
                    .extend(records.iter().map(|r| (r.topic.clone(), r.data.clone())));
            }
            if !records.is_empty() && self.relay {
                send_journal(j, *out, records)?;
            }
        }
        Ok(())
    }
}

#[derive(Parser)]
#[command(
    name = "track-bridge-node",
    version,
    about = "railcosim track-bridge node and coupling master: admits the vehicles, runs the crossing, publishes every committed step and the summary"
)]
struct Args {
    #[command(flatten)]
    bus: BusArgs,
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Also wait for these nodes before step 0 (comma-separated: comfort-monitor,mcap-logger).
    #[arg(long, value_delimiter = ',')]
    wait_for: Vec<String>,
    /// Start-up timeout (s): the vehicle's hello and the nodes of --wait-for.
    #[arg(long, default_value_t = 30.0)]
    startup_timeout_s: f64,
    /// A vehicle that does not answer an advance or commit within this is lost (s).
    #[arg(long, default_value_t = 5.0)]
    step_timeout_s: f64,
    /// Write the summary as JSON.
    #[arg(long)]
    summary_json: Option<String>,
    /// Write time histories (CSV) here.
    #[arg(long)]
    csv: Option<String>,
    /// Show a progress bar on stderr (after the run has lasted a second).
    #[arg(long)]
    progress: bool,
    /// Print "track-bridge-node: step N of M" on stderr every N committed steps (0: never).
    #[arg(long, default_value_t = 0)]
    report_every: u64,
    /// Continue the run of this log from its latest checkpoint (the
    /// scenario must be the log's): every vehicle that says hello is brought
    /// there by its recorded inputs, the monitor by the recorded steps, and
    /// the new log starts with the old one's records.
    #[arg(long, value_name = "LOG")]
    resume: Option<std::path::PathBuf>,
    /// When the run's vehicle is lost (killed, hung, no answer), wait this
    /// long (s) for a new instance to say hello for the same cars, bring it
    /// to the latest checkpoint by its recorded inputs and go on (0: the run
    /// stops). The monitor and the logger then get each segment at its
    /// checkpoint, and the master keeps the run's records in memory.
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    rejoin_timeout_s: f64,
}

/// The admitted vehicles as the coupling's participants: recorded into the
/// journal when there is one; with a resume point, checked against the log
/// and brought to its checkpoint first.
fn participants(
    vehicles: Vec<railcosim_protocol::RemoteVehicle>,
    point: Option<&railcosim_run::resume::ResumePoint>,
    journal: Option<&Rc<RefCell<JournalSink>>>,
) -> Result<Vec<Box<dyn VehicleParticipant>>, CliError> {
    let mut out: Vec<Box<dyn VehicleParticipant>> = Vec::new();
    for v in vehicles {
        let id = VehicleIdentity {
            protocol: v.hello().protocol,
            ..VehicleIdentity::new(
                v.id(),
                v.hello().first_car,
                v.hello().scenario_digest.clone(),
            )
        };
        let hello = encode(v.hello());
        let sink = journal
            .cloned()
            .map(|j| j as railcosim_protocol::SharedSink);
        out.push(
            railcosim_run::resume::enrol(
                Box::new(v),
                &id,
                &hello,
                point,
                sink,
                "a resumed run needs the same vehicles",
            )
            .map_err(|e| CliError::Run(e.failure(NODE)))?,
        );
    }
    Ok(out)
}

/// Most bytes of records in one journal message while a resume hands the
/// old log to the logger (a message may hold 16 MiB).
const RESUME_JOURNAL_BYTES: usize = 4 << 20;
/// Steps per message while a resume hands the old steps to the monitor.
const RESUME_STEPS_BATCH: usize = 500;

/// Read the run of `log` for a resume of scenario `s`: where it restarts,
/// and what the new log says it continues (the log by its absolute path:
/// the new one names it, and `read_run` joins them).
fn resume_point(
    log: &std::path::Path,
    s: &railcosim_scenario::Scenario,
) -> Result<
    (
        railcosim_run::resume::ResumePoint,
        railcosim_msgs::master_to_nodes::ResumedFrom,
    ),
    CliError,
> {
    let what = log.display();
    let c =
        railcosim_log::read_run(log).map_err(|e| CliError::BadInput(anyhow!("--resume: {e}")))?;
    let logged = railcosim_log::scenario_of(&c)
        .map_err(|e| CliError::BadInput(anyhow!("--resume {what}: {e}")))?;
    if logged.digest() != s.digest() {
        return Err(CliError::BadInput(anyhow!(
            "--resume {what}: the log is of scenario {}, this node was given {}: give it the log's (railcosim resume does)",
            logged.digest(),
            s.digest()
        )));
    }
    let p = railcosim_log::resume_point(&c)
        .map_err(|e| CliError::BadInput(anyhow!("--resume {what}: {e}")))?;
    let from = railcosim_msgs::master_to_nodes::ResumedFrom {
        log: std::fs::canonicalize(log)
            .unwrap_or_else(|_| log.to_path_buf())
            .display()
            .to_string(),
        run_id: c
            .metadata
            .get(railcosim_log::META_RUN)
            .and_then(|m| m.get("run_id"))
            .cloned()
            .unwrap_or_default(),
        step: p.step(),
    };
    Ok((p, from))
}

fn main() -> std::process::ExitCode {
    railcosim_args::init_logging();
    let a = Args::parse();
    let bus = a.bus.clone();
    railcosim_args::node_exit("track-bridge-node", &bus, run(a))
}

/// Steps between progress status lines (they drive the launcher's bar).
const STATUS_EVERY: u64 = 64;

/// How this node names itself in its failures and status lines.
const NODE: &str = "track-bridge-node";

fn run(a: Args) -> Result<(), CliError> {
    let status = a.bus.status();
    let s = a.scenario.load()?;
    // A resume reads the old log while the bus comes up and the other
    // nodes start (they wait for the scenario query and the welcome).
    let reading = a.resume.clone().map(|log| {
        let s = s.clone();
        std::thread::spawn(move || resume_point(&log, &s))
    });
    let startup = railcosim_args::seconds("startup-timeout-s", a.startup_timeout_s)?;
    let step_timeout = railcosim_args::seconds("step-timeout-s", a.step_timeout_s)?;
    let run_id = a.bus.run_id.clone();
    // SIGINT/SIGTERM end the run at the next window's end, reported as
    // far as it went (`railcosim run` forwards them here).
    let stop = railcosim_args::stop_flag()?;
    let bus = a.bus.open("track-bridge-node")?;
    let hellos = bus
        .subscribe(&keys::vehicle_hello_all(&run_id))
        .map_err(failed)?;
    let (point, resumed_from) = match reading {
        Some(h) => {
            let (p, f) = h
                .join()
                .map_err(|_| failed(anyhow!("reading the log to resume panicked")))??;
            (Some(p), Some(f))
        }
        None => (None, None),
    };
    let from = point.as_ref().map(|p| p.step()).unwrap_or(0);
    let mut reply = railcosim_run::scenario_reply(&s, a.scenario.given());
    reply.resumed_from = resumed_from;
    let _scenario_q = railcosim_bus::serve_scenario(&bus, &run_id, &reply).map_err(failed)?;
    // A logger hears the master only (peers do not forward): the master
    // journals what it sent and accepted, in the order it used it, and sends
    // the journal once per window.
    let relay = a.wait_for.iter().any(|n| n == "mcap-logger");
    let logger_done = bus.subscribe(&keys::logger_done(&run_id)).map_err(failed)?;
    let step_pub = bus.publisher(&keys::steps(&run_id)).map_err(failed)?;
    let journal_pub = bus.publisher(&keys::journal(&run_id)).map_err(failed)?;
    let keep_journal = relay || a.rejoin_timeout_s > 0.0;
    let mut streams = Streams {
        hold: false,
        sent: Vec::new(),
        relay,
        steps: Vec::new(),
        step_pub: step_pub.as_ref(),
        journal: keep_journal.then(|| {
            (
                Rc::new(RefCell::new(JournalSink::default())),
                journal_pub.as_ref(),
            )
        }),
    };
    let end_pub = bus.publisher(&keys::end(&run_id)).map_err(failed)?;
    let mut live = Presence::new(&bus, &run_id).map_err(failed)?;
    // The token last: a peer that sees it already knows our subscriptions.
    let _token = bus
        .token(&keys::alive(&run_id, "track-bridge"))
        .map_err(failed)?;

    let mut vehicle_nodes: Vec<String> = Vec::new();
    // The last committed step: what a failed run's End reports.
    let mut reached = from;
    let rejoin = railcosim_args::seconds("rejoin-timeout-s", a.rejoin_timeout_s)?;
    if !rejoin.is_zero() && s.run.checkpoint_every == 0 {
        return Err(CliError::BadInput(anyhow!(
            "--rejoin-timeout-s: a lost vehicle rejoins at the latest checkpoint, and run.checkpoint_every is 0 (no checkpoints)"
        )));
    }
    // With rejoin, the streams hold a segment back until its checkpoint:
    // after a loss the run goes back there, and the monitor and the logger
    // must not have seen the steps it runs again.
    streams.hold = !rejoin.is_zero();
    let streams = RefCell::new(streams);
    let mut point = point;
    let mut hellos = Some(hellos);
    let result = (|| -> Result<railcosim_run::Outcome, CliError> {
        // The others first, so that a logger sees the handshake too.
        for node in &a.wait_for {
            live.wait_for(node, startup).map_err(failed)?;
        }
        // The old log's records and steps go to the logger and the monitor
        // once, before a resumed run's first step.
        let mut hand_over = point.is_some();
        loop {
            let rejoining = !hand_over && point.is_some();
            let sub = match hellos.take() {
                Some(h) => h,
                None => bus
                    .subscribe(&keys::vehicle_hello_all(&run_id))
                    .map_err(failed)?,
            };
            let mut admission = Admission::new(s.train.cars as u32, s.digest());
            let vehicles = handshake(
                &bus,
                &run_id,
                &mut admission,
                sub.as_ref(),
                if rejoining { rejoin } else { startup },
                step_timeout,
            )
            .map_err(failed)?;
            drop(sub);
            vehicle_nodes = vehicles
                .iter()
                .map(|v| keys::vehicle_node(v.id()))
                .collect();
            let count = vehicles.len();
            let from = point.as_ref().map(|p| p.step()).unwrap_or(0);
            let journal = streams.borrow().journal.as_ref().map(|(j, _)| j.clone());
            let participants = participants(vehicles, point.as_ref(), journal.as_ref())?;
            if hand_over {
                hand_over = false;
                let p = point.as_ref().expect("a resume");
                let mut st = streams.borrow_mut();
                if let Some(r) = &p.restore {
                    for chunk in r.steps.chunks(RESUME_STEPS_BATCH) {
                        st.steps.extend(chunk.iter().cloned());
                        st.flush_steps().map_err(failed)?;
                    }
                }
                // The logger writes the continuation only: the log names
                // the one it continues (railcosim_log::read_run joins them).
                if st.hold {
                    st.sent.extend(p.records.iter().cloned());
                }
                eprintln!(
                    "track-bridge-node: resumed at step {from} (the log holds {}; the steps after the checkpoint are run again)",
                    p.last_step
                );
                status.send(&Status::Resumed {
                    step: from,
                    log_last_step: p.last_step,
                });
            }
            if rejoining {
                eprintln!("track-bridge-node: rejoined at step {from}");
                status.send(&Status::Rejoined { step: from });
            }
            reached = from;
            let window = s.coupling.window_steps.max(1) as u64;
            let clock = {
                let t0 = Instant::now();
                move || t0.elapsed().as_secs_f64()
            };
            let mut publish_error = None;
            let mut progress = railcosim_args::Progress::new(s.run_steps(), !a.progress);
            let dt = s.run.dt_s;
            let flush_error = RefCell::new(None);
            let outcome = railcosim_run::drive_with(
                &s,
                participants,
                railcosim_run::Drive {
                    keep_history: a.csv.is_some(),
                    on_checkpoint: &mut |c| {
                        let mut st = streams.borrow_mut();
                        if st.journal.is_some() {
                            st.record(railcosim_run::resume::CHECKPOINT_TOPIC, encode(c));
                        }
                        // In the log at once: a run lost after it restarts here.
                        if let Err(e) = st.flush_held() {
                            flush_error.borrow_mut().get_or_insert(e);
                        }
                    },
                    restore: point.as_ref().and_then(|p| p.restore.as_ref()),
                    on_step: &mut |r, total| {
                        reached = r.step;
                        let m = step_message(r, dt);
                        let mut st = streams.borrow_mut();
                        st.record("to_monitor/step", encode(&m));
                        st.steps.push(m);
                        // At a window's end, once a batch holds STREAM_BATCH_STEPS (every
                        // step is in it; the messages are what costs, not the bytes).
                        let batch_full = st.steps.len() >= STREAM_BATCH_STEPS;
                        if ((r.step.is_multiple_of(window) && batch_full && !st.hold)
                            || r.step == total)
                            && publish_error.is_none()
                        {
                            if let Err(e) = st.flush_held() {
                                publish_error = Some(e);
                            }
                        }
                        if a.report_every > 0 && r.step.is_multiple_of(a.report_every) {
                            eprintln!("track-bridge-node: step {} of {total}", r.step);
                        }
                        if r.step.is_multiple_of(STATUS_EVERY) || r.step == total {
                            status.send(&Status::Progress {
                                step: r.step,
                                steps: total,
                            });
                        }
                        progress.update(r.step);
                    },
                    clock: &clock,
                    stop: &|| stop.load(Ordering::Relaxed),
                },
            );
            progress.finish();
            let outcome = match outcome {
                Ok(o) => o,
                Err(e) => {
                    let mut f = e.failure(NODE);
                    if rejoin.is_zero() || !e.node_lost() {
                        return Err(CliError::Run(f));
                    }
                    if count > 1 {
                        f.message.push_str(" (a lost vehicle rejoins only when it is the run's one vehicle participant: the others cannot go back to the checkpoint; resume the run from its log instead)");
                        return Err(CliError::Run(f));
                    }
                    // Back to the latest checkpoint the logger and the monitor have.
                    let mut st = streams.borrow_mut();
                    st.discard_held();
                    let p = railcosim_run::resume::resume_point(
                        st.sent.iter().map(|(t, d)| (t.as_str(), d.as_slice())),
                    )
                    .map_err(|m| failed(anyhow!("rejoin: {m}")))?;
                    eprintln!(
                        "track-bridge-node: {e}; waiting up to {} s for a vehicle to rejoin at step {} (--rejoin-timeout-s)",
                        rejoin.as_secs_f64(),
                        p.step()
                    );
                    status.send(&Status::AwaitingRejoin {
                        step: p.step(),
                        timeout_s: rejoin.as_secs_f64(),
                        cause: f,
                    });
                    point = Some(p);
                    continue;
                }
            };
            if let Some(e) = publish_error.or(flush_error.into_inner()) {
                return Err(failed(e));
            }
            return Ok(outcome);
        }
    })();
    let mut streams = streams.into_inner();

    match result {
        Ok(outcome) => {
            let json = serde_json::to_string_pretty(&outcome.summary)
                .map_err(|e| failed(anyhow!("{e}")))?;
            // Stopped by a signal: an end like any other (the monitor and the
            // logger finish what they have), with the reason.
            let stopped = (outcome.summary.steps < s.run_steps()).then(|| {
                format!(
                    "stopped by a signal at step {} of {}",
                    outcome.summary.steps,
                    s.run_steps()
                )
            });
            let end = End {
                protocol: PROTOCOL_VERSION,
                ok: true,
                steps: outcome.summary.steps,
                reason: stopped.clone().unwrap_or_default(),
                summary_json: json.clone(),
            };
            streams.record("control/end", encode(&end));
            streams.flush().map_err(failed)?;
            end_pub.put(encode(&end)).map_err(failed)?;
            if relay {
                // Nothing lost: the run is over when the logger has written it all.
                wait_logger(
                    logger_done.as_ref(),
                    outcome.summary.steps,
                    &mut live,
                    Duration::from_secs(60),
                )
                .map_err(failed)?;
            }
            if let Some(p) = &a.summary_json {
                std::fs::write(p, json + "\n").map_err(|e| failed(anyhow!("writing {p}: {e}")))?;
            }
            if let (Some(dir), Some(h)) = (&a.csv, &outcome.history) {
                railcosim_log::tables::write_history(std::path::Path::new(dir), h)
                    .map_err(failed)?;
            }
            // Give the others a moment to receive the end before the session closes.
            let t0 = Instant::now();
            while vehicle_nodes.iter().any(|n| live.is_alive(n))
                && t0.elapsed() < Duration::from_secs(2)
            {
                std::thread::sleep(Duration::from_millis(10));
            }
            match stopped {
                Some(why) => Err(railcosim_args::failure(
                    FailureKind::Interrupted,
                    NODE,
                    format!("{why}; the summary is of the steps run"),
                )),
                None => Ok(()),
            }
        }
        Err(e) => {
            let reason = match &e {
                CliError::BadInput(m) | CliError::Failed(m) => format!("{m:#}"),
                CliError::Run(f) => f.to_string(),
            };
            let end = End {
                protocol: PROTOCOL_VERSION,
                ok: false,
                steps: reached,
                reason,
                summary_json: String::new(),
            };
            // The logger keeps every step committed before the failure.
            streams.record("control/end", encode(&end));
            let _ = streams.flush();
            let _ = end_pub.put(encode(&end));
            std::thread::sleep(Duration::from_millis(100));
            Err(e)
        }
    }
}
