//! The in-process session: the same coupling, the same log, the same bits
//! as the distributed run, with every participant in this process.

use crate::{failed, LaunchError, Plan, Report};
use railcosim_args::Progress;
use railcosim_coupling::VehicleParticipant;
use railcosim_log::RunLog;
use railcosim_msgs::to_monitor::End;
use railcosim_msgs::{encode, keys, PROTOCOL_VERSION};
use railcosim_protocol::{hello_of, step_message, SharedSink, VehicleIdentity};
use std::cell::RefCell;
use std::rc::Rc;
use std::time::Instant;

/// Who reports an in-process run's failure.
const NODE: &str = "railcosim";

pub(crate) fn run(plan: &Plan) -> Result<Report, LaunchError> {
    let s = &plan.scenario;
    let total = s.run_steps();
    let bad = |m: String| LaunchError::BadInput(m);
    let point = match &plan.resume {
        Some(log) => {
            let c = railcosim_log::read_run(log).map_err(|e| bad(e.to_string()))?;
            let p = railcosim_log::resume_point(&c)
                .map_err(|e| bad(format!("{}: {e}", log.display())))?;
            let old_id = c
                .metadata
                .get(railcosim_log::META_RUN)
                .and_then(|m| m.get("run_id"))
                .cloned()
                .unwrap_or_default();
            let abs = std::fs::canonicalize(log).unwrap_or_else(|_| log.clone());
            Some((abs.display().to_string(), old_id, p))
        }
        None => None,
    };
    let mut reply = railcosim_run::scenario_reply(s, plan.given.clone());
    if let Some((log, run_id, p)) = &point {
        reply.resumed_from = Some(railcosim_msgs::master_to_nodes::ResumedFrom {
            log: log.clone(),
            run_id: run_id.clone(),
            step: p.step(),
        });
    }
    // The same log as the distributed run's: the wire messages the vehicle
    // would exchange with the master, every step, the end.
    let log = match &plan.log {
        Some(p) => Some(Rc::new(RefCell::new(
            RunLog::create(p, &plan.run_id, &reply)
                .map_err(|e| LaunchError::Failed(e.to_string()))?,
        ))),
        None => None,
    };
    // The built-in vehicle of the whole train, named as the vehicle node
    // names it; or the FMUs, each over its cars.
    let built: Vec<(railcosim_scenario::CarRange, Box<dyn VehicleParticipant>)> =
        if plan.fmus.is_empty() {
            let v = railcosim_vehicle::build(s).map_err(|e| bad(format!("vehicle: {e}")))?;
            vec![(railcosim_scenario::CarRange::all(s), v)]
        } else {
            railcosim_fmu::train_of(s, &plan.fmus)
                .map_err(LaunchError::from)?
                .into_iter()
                .map(|(c, v)| (c, Box::new(v) as Box<dyn VehicleParticipant>))
                .collect()
        };
    let mut vehicles = Vec::with_capacity(built.len());
    for (cars, vehicle) in built {
        let id = VehicleIdentity::new(
            keys::vehicle_id(cars.first, cars.last),
            cars.first as u32,
            s.digest(),
        );
        let hello = encode(&hello_of(&id, &*vehicle));
        let sink = log.as_ref().map(|l| -> SharedSink { l.clone() });
        vehicles.push(
            railcosim_run::resume::enrol(
                vehicle,
                &id,
                &hello,
                point.as_ref().map(|p| &p.2),
                sink,
                "resume it with the vehicles it was run with",
            )
            .map_err(|e| LaunchError::Run(e.failure(NODE)))?,
        );
    }
    let mut progress = Progress::new(total, plan.quiet);
    let clock = {
        let t0 = Instant::now();
        move || t0.elapsed().as_secs_f64()
    };
    let mut log_error = None;
    let dt = s.run.dt_s;
    let log2 = log.clone();
    let result = railcosim_run::drive_with(
        s,
        vehicles,
        railcosim_run::Drive {
            keep_history: plan.csv.is_some(),
            on_checkpoint: &mut |c| {
                if let Some(l) = &log2 {
                    let _ = l
                        .borrow_mut()
                        .push(railcosim_run::resume::CHECKPOINT_TOPIC, encode(c));
                }
            },
            restore: point.as_ref().and_then(|p| p.2.restore.as_ref()),
            stop: &|| false,
            on_step: &mut |r, _| {
                if let (Some(l), None) = (&log, &log_error) {
                    if let Err(e) = l
                        .borrow_mut()
                        .push("to_monitor/step", encode(&step_message(r, dt)))
                    {
                        log_error = Some(e);
                    }
                }
                if plan.report_every > 0 && r.step.is_multiple_of(plan.report_every) {
                    eprintln!("railcosim: step {} of {total}", r.step);
                }
                if let Some(p) = &plan.on_progress {
                    (p.0)(r.step, total);
                }
                progress.update(r.step)
            },
            clock: &clock,
        },
    );
    drop(log2);
    let end = match &result {
        Ok(o) => End {
            protocol: PROTOCOL_VERSION,
            ok: true,
            steps: o.summary.steps,
            reason: String::new(),
            summary_json: serde_json::to_string_pretty(&o.summary)
                .map_err(|e| failed("the summary")(e.to_string()))?,
        },
        Err(e) => End {
            protocol: PROTOCOL_VERSION,
            ok: false,
            steps: 0,
            reason: e.to_string(),
            summary_json: String::new(),
        },
    };
    if let Some(l) = log {
        let mut l = Rc::try_unwrap(l)
            .map_err(|_| LaunchError::Failed("the log is still shared".into()))?
            .into_inner();
        l.push("control/end", encode(&end))
            .map_err(|e| LaunchError::Failed(e.to_string()))?;
        l.finish(end.ok)
            .map_err(|e| LaunchError::Failed(e.to_string()))?;
    }
    if let Some(e) = log_error {
        return Err(failed("writing the log")(e.to_string()));
    }
    let outcome = result.map_err(|e| LaunchError::Run(e.failure(NODE)))?;
    progress.finish();
    if let (Some(dir), Some(h)) = (&plan.csv, &outcome.history) {
        railcosim_log::tables::write_history(dir, h)
            .map_err(|e| failed(format!("writing CSV to {}", dir.display()))(e.to_string()))?;
    }
    Ok(Report {
        summary: outcome.summary,
        restarts: Vec::new(),
        interrupted: false,
    })
}
