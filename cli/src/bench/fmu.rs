//! `railcosim bench --fmu`: the base case's vehicle as an exported FMU
//! against the built-in model, in process and as a vehicle node; the
//! runs alternate (A B A B) so that a shared machine's drift falls on both.

use super::BenchArgs;
use crate::CliError;
use railcosim_launch::{Nodes, Plan};

#[derive(Debug, Clone, serde::Serialize)]
struct FmuRow {
    steps: u64,
    built_in_step_us: f64,
    fmu_step_us: f64,
    /// fmu / built-in − 1.
    fmu_overhead: f64,
    built_in_node_step_us: f64,
    fmu_node_step_us: f64,
    fmu_node_overhead: f64,
}

pub fn fmu_bench(a: &BenchArgs) -> Result<(), CliError> {
    let s = a.scenario.load()?;
    let dir = tempfile::tempdir().map_err(|e| CliError::Failed(e.into()))?;
    let fmu = dir.path().join("vehicle.fmu");
    crate::fmu::export(&s, &fmu)?;
    outln!(
        "vehicle as an FMU against the built-in model: {} ({} steps, {} cars)",
        s.name,
        s.run_steps(),
        s.train.cars
    );
    let run = |nodes: bool, with_fmu: bool| -> Result<f64, CliError> {
        let mut plan = match nodes {
            true => Plan::nodes(s.clone(), Nodes::default()),
            false => Plan::in_process(s.clone()),
        };
        if with_fmu {
            plan.fmus = vec![railcosim_fmu::FmuSpec::new(&fmu)];
        }
        let r = railcosim_launch::supervise(&plan)?.summary;
        Ok(r.wall_time_s / r.steps as f64 * 1e6)
    };
    // The faster of two alternated runs of each.
    let mut best = [f64::INFINITY; 4];
    for _ in 0..2 {
        for (k, (nodes, with_fmu)) in [(false, false), (false, true), (true, false), (true, true)]
            .into_iter()
            .enumerate()
        {
            best[k] = best[k].min(run(nodes, with_fmu)?);
        }
    }
    let row = FmuRow {
        steps: s.run_steps(),
        built_in_step_us: best[0],
        fmu_step_us: best[1],
        fmu_overhead: best[1] / best[0] - 1.0,
        built_in_node_step_us: best[2],
        fmu_node_step_us: best[3],
        fmu_node_overhead: best[3] / best[2] - 1.0,
    };
    outln!(
        "  in process:  built-in {:9.1} µs/step, FMU {:9.1} µs/step: {:+.1} %",
        row.built_in_step_us,
        row.fmu_step_us,
        100.0 * row.fmu_overhead
    );
    outln!(
        "  as a node:   built-in {:9.1} µs/step, FMU {:9.1} µs/step: {:+.1} %",
        row.built_in_node_step_us,
        row.fmu_node_step_us,
        100.0 * row.fmu_node_overhead
    );
    if let Some(p) = &a.json {
        crate::print::write_json(p, &serde_json::json!({ "fmu": row }))?;
    }
    Ok(())
}
