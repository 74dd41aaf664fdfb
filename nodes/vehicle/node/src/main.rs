//! vehicle-node: a railcosim vehicle model on the bus, for the whole train or
//! a contiguous set of its cars (`--cars 6-10`). Says hello (protocol version,
//! scenario digest, its cars, static forces, initial wheels), then answers
//! every `advance` with predicted wheel states and commits on `commit`, until
//! the master ends the run (the loop is `railcosim_protocol::serve_vehicle`).

use anyhow::anyhow;
use clap::{CommandFactory, FromArgMatches, Parser};
use railcosim_args::{failed, BusArgs, CliError, ScenarioArgs};
use railcosim_msgs::keys;
use railcosim_protocol::{serve_vehicle, ProtocolError, VehicleIdentity};
use railcosim_scenario::CarRange;
use std::time::Duration;

#[derive(Parser)]
#[command(name = "vehicle-node", version, about = "railcosim vehicle model node")]
struct Args {
    #[command(flatten)]
    bus: BusArgs,
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Vehicle model: sks300, moving-force or sprung-mass (default: the scenario's).
    #[arg(long)]
    model: Option<String>,
    /// The train's cars this node owns: A-B (1-based, inclusive), A, or all.
    /// (Here `--cars` is this range; the train's size is `--train-cars N`.)
    #[arg(long = "car-range", default_value = "all")]
    car_range: String,
    /// Run this FMI 2.0 co-simulation FMU as the vehicle of these cars
    /// (docs/fmi.md) instead of the built-in model.
    #[arg(long, value_name = "FILE.fmu")]
    fmu: Option<std::path::PathBuf>,
    /// The FMU's mapping file (docs/fmi.md "Mapping files").
    #[arg(long, value_name = "MAP.toml", requires = "fmu")]
    fmu_map: Option<std::path::PathBuf>,
    /// Set this variable of the FMU before initialisation.
    #[arg(long, value_name = "NAME=VALUE", requires = "fmu")]
    fmu_set: Vec<String>,
    /// This participant's id on the bus (one key chunk; default cars-A-B).
    #[arg(long)]
    vehicle_id: Option<String>,
    /// Give up if the master has not welcomed us within this many seconds.
    #[arg(long, default_value_t = 30.0)]
    timeout_s: f64,
    /// For tests of the handshake: announce this protocol version instead of ours.
    #[arg(long, hide = true)]
    announce_protocol: Option<u32>,
    /// For tests of the handshake: claim this first car instead of ours.
    #[arg(long, hide = true)]
    announce_first_car: Option<u32>,
}

fn main() -> std::process::ExitCode {
    railcosim_args::init_logging();
    // `vehicle-node --cars 6-10` names the cars this node owns; the shared
    // scenario flag `--cars N` (the train's size) is `--train-cars N` here.
    let cmd = Args::command()
        .mut_arg("cars", |a| a.long("train-cars"))
        .mut_arg("car_range", |a| a.long("cars").visible_alias("car-range"));
    let args = match cmd
        .try_get_matches()
        .and_then(|m| Args::from_arg_matches(&m))
    {
        Ok(a) => a,
        Err(e) => e.exit(),
    };
    let bus = args.bus.clone();
    railcosim_args::node_exit("vehicle-node", &bus, run(args))
}

fn run(a: Args) -> Result<(), CliError> {
    let mut sa = a.scenario.clone();
    if let Some(m) = &a.model {
        sa.vehicle = Some(m.clone());
    }
    let s = sa.load()?;
    let cars = CarRange::parse(&a.car_range, s.train.cars)
        .map_err(|e| CliError::BadInput(anyhow!("--cars {e}")))?;
    let mut vehicle: Box<dyn railcosim_coupling::VehicleParticipant> = match &a.fmu {
        Some(p) => {
            let fmu = |e: railcosim_fmu::FmuError| match e.is_bad_input() {
                true => CliError::BadInput(e.into()),
                false => failed(e),
            };
            let spec = railcosim_fmu::FmuSpec {
                path: p.clone(),
                map_file: a.fmu_map.clone(),
                set: a
                    .fmu_set
                    .iter()
                    .map(|x| railcosim_fmu::parse_setting(x))
                    .collect::<Result<_, _>>()
                    .map_err(|e| CliError::BadInput(anyhow!("--fmu-set {e}")))?,
                explicit: false,
            };
            Box::new(spec.open().and_then(|f| f.vehicle(&s, cars)).map_err(fmu)?)
        }
        None => railcosim_vehicle::build_cars(&s, cars)
            .map_err(|e| CliError::BadInput(anyhow!("vehicle: {e}")))?,
    };
    let mut id = VehicleIdentity::new(
        a.vehicle_id
            .clone()
            .unwrap_or_else(|| keys::vehicle_id(cars.first, cars.last)),
        a.announce_first_car.unwrap_or(cars.first as u32),
        s.digest(),
    );
    if let Some(p) = a.announce_protocol {
        id.protocol = p;
    }
    id.welcome_timeout = Duration::from_secs_f64(a.timeout_s);
    let bus = a.bus.open("vehicle-node")?;
    match serve_vehicle(&bus, &a.bus.run_id, &id, vehicle.as_mut()) {
        Ok(steps) => {
            tracing::info!(steps, "run ended");
            Ok(())
        }
        Err(e @ ProtocolError::BadId(_)) => Err(CliError::BadInput(e.into())),
        Err(e) => Err(failed(e)),
    }
}
