//! Template of a vehicle node in Rust: depends only on `railcosim-msgs` (the
//! wire contract), `railcosim-protocol` (the vehicle's protocol loop) and
//! `railcosim-bus` (Zenoh), not on railcosim's own vehicle models. Replace
//! `MyVehicle`'s physics with yours; the rest (handshake, windows of
//! advance/commit, end) is done by `railcosim_protocol::serve_vehicle`.
//!
//! The model here is the simplest there is: constant forces (the static axle
//! loads) moving at the train speed, i.e. the built-in `moving-force`
//! vehicle, so that a test can check the template against it bit for bit.
//!
//!     rust-vehicle --run-id RUN --connect tcp/127.0.0.1:7447 [--cars 1-10]

use anyhow::{anyhow, Context};
use clap::Parser;
use railcosim_bus::{self as bus, BusOptions};
use railcosim_protocol::{
    serve_vehicle, AffineResponse, CarAcceleration, ParticipantError, VehicleIdentity,
    VehicleParticipant, WheelState,
};
use std::time::Duration;

#[derive(Parser)]
#[command(name = "rust-vehicle", about = "railcosim vehicle node template")]
struct Args {
    /// The run to join (the master's --run-id).
    #[arg(long)]
    run_id: String,
    /// The track-bridge node's endpoint, e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    connect: Vec<String>,
    /// A Zenoh configuration file: what `railcosim run --vehicle-cmd` gives
    /// as `{zenoh_config}` (endpoint and the run's credentials).
    #[arg(long)]
    zenoh_config: Option<String>,
    /// The cars this node owns: A-B (1-based) or all.
    #[arg(long, default_value = "all")]
    cars: String,
}

/// Your model's state and parameters. Everything the master needs to know
/// about it goes through the methods of `VehicleParticipant`.
struct MyVehicle {
    /// Where each of this vehicle's wheelsets is at step n: x0 + v·n·dt − offset (m).
    x_front0_m: f64,
    speed_ms: f64,
    dt_s: f64,
    offsets_m: Vec<f64>,
    cars: usize,
    axle_load_n: f64,
    /// Committed step, and the last step of the last prediction.
    committed: u64,
    predicted: Option<u64>,
    /// Steps of the last commit.
    committed_steps: usize,
}

impl MyVehicle {
    fn wheels_at(&self, step: u64) -> Vec<WheelState> {
        self.offsets_m
            .iter()
            .map(|off| WheelState {
                x_m: self.x_front0_m + self.speed_ms * (step as f64 * self.dt_s) - off,
                // A prescribed force: the track applies it whatever the rail does.
                prescribed_force_n: Some(self.axle_load_n),
                assumed_force_n: self.axle_load_n,
                ..WheelState::default()
            })
            .collect()
    }
}

impl VehicleParticipant for MyVehicle {
    fn name(&self) -> String {
        "vehicle moving-force (rust template)".into()
    }
    fn wheel_count(&self) -> usize {
        self.offsets_m.len()
    }
    fn car_count(&self) -> usize {
        self.cars
    }
    fn static_contact_forces(&self) -> Vec<f64> {
        vec![self.axle_load_n; self.wheel_count()]
    }
    fn committed_wheels(&self) -> Vec<WheelState> {
        self.wheels_at(self.committed)
    }
    /// The affine response: a prescribed force does not respond to the
    /// contact forces at all, so the response is exact and has no blocks;
    /// the master then needs one exchange per coupling window. (A linear
    /// spring-mass model would give its Markov parameters here: see
    /// docs/protocol.md, "The affine response".)
    fn response(&self) -> Option<AffineResponse> {
        Some(AffineResponse {
            exact: true,
            lags: 1,
            blocks: Vec::new(),
        })
    }
    /// Predict the window's steps n+1 … n+K under these contact forces (one
    /// vector per step); must not change the committed state (the master may
    /// ask again with other forces).
    fn begin_advance(
        &mut self,
        contact_forces_n: &[Vec<f64>],
    ) -> Result<Option<Vec<Vec<WheelState>>>, ParticipantError> {
        if contact_forces_n
            .iter()
            .any(|f| f.len() != self.wheel_count())
        {
            return Err(ParticipantError::model(self.name(), "wrong force count"));
        }
        let k = contact_forces_n.len() as u64;
        self.predicted = Some(self.committed + k);
        Ok(Some(
            (1..=k)
                .map(|i| self.wheels_at(self.committed + i))
                .collect(),
        ))
    }
    /// Commit the window predicted last (with `final_forces_n` the master
    /// asks for its first steps again under those forces: a moving force
    /// does not care).
    fn begin_commit(
        &mut self,
        final_forces_n: Option<&[Vec<f64>]>,
    ) -> Result<(), ParticipantError> {
        let predicted = self.predicted.take();
        // With forces, the steps they cover, from the committed state (the
        // master may have asked for a prediction beyond them: its lookahead);
        // else the whole last prediction.
        let steps = match (final_forces_n, predicted) {
            (Some(f), _) if !f.is_empty() => f.len() as u64,
            (None, Some(to)) => to - self.committed,
            _ => {
                return Err(ParticipantError::out_of_order(
                    self.name(),
                    "commit without an advance",
                ))
            }
        };
        self.committed_steps = steps as usize;
        self.committed += steps;
        Ok(())
    }
    /// The car-body accelerations of every committed step of the window.
    fn finish_commit(&mut self) -> Result<Vec<Vec<CarAcceleration>>, ParticipantError> {
        Ok(vec![
            vec![CarAcceleration::default(); self.cars];
            self.committed_steps
        ])
    }
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let session = bus::open(&BusOptions {
        config_file: a.zenoh_config.clone(),
        ..BusOptions::plain(&a.run_id, vec![], a.connect.clone(), bus::Role::Vehicle)
    })?;
    // The master's resolved scenario: parameters and derived geometry.
    let reply = bus::fetch_scenario(&session, &a.run_id, Duration::from_secs(30))?;
    let d = &reply.derived;
    let train = d.cars;
    let (first, last) = match a.cars.as_str() {
        "all" => (1, train),
        s => {
            let (x, y) = s.split_once('-').unwrap_or((s, s));
            (x.parse()?, y.parse()?)
        }
    };
    if first == 0 || first > last || last > train {
        return Err(anyhow!("--cars {}: outside the {train}-car train", a.cars));
    }
    let offsets = d
        .axle_offsets_m
        .get(4 * (first - 1)..4 * last)
        .context("scenario reply: fewer axle offsets than wheelsets")?;
    let mut vehicle = MyVehicle {
        x_front0_m: d.front_axle_start_m,
        speed_ms: d.speed_ms,
        dt_s: d.dt_s,
        offsets_m: offsets.to_vec(),
        cars: last + 1 - first,
        axle_load_n: d.static_axle_load_n,
        committed: 0,
        predicted: None,
        committed_steps: 0,
    };
    let id = VehicleIdentity::new(
        railcosim_msgs::keys::vehicle_id(first, last),
        first as u32,
        reply.digest.clone(),
    );
    let steps = serve_vehicle(&session, &a.run_id, &id, &mut vehicle)?;
    eprintln!("rust-vehicle: {steps} steps");
    Ok(())
}
