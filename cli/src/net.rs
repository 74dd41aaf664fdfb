//! `railcosim certs` and `railcosim router`: what a secured or routed
//! multi-host run needs besides the nodes.

use crate::CliError;
use anyhow::anyhow;
use clap::Args;
use signal_hook::consts::{SIGINT, SIGTERM};
use signal_hook::iterator::Signals;
use std::path::PathBuf;

#[derive(Args)]
pub struct CertsArgs {
    /// Directory for ca.pem, ca.key and <role>.pem, <role>.key per node role
    /// (track-bridge, vehicle, comfort-monitor, mcap-logger, router).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn certs(a: CertsArgs) -> Result<(), CliError> {
    let files = railcosim_bus::make_certs(&a.out).map_err(|e| CliError::BadInput(e.into()))?;
    for f in files {
        outln!("{}", f.display());
    }
    outln!(
        "give each host its role's .pem and .key with ca.pem (keep ca.key off the hosts); \
         start every node with --tls DIR"
    );
    Ok(())
}

#[derive(Args)]
pub struct RouterArgs {
    /// Endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447 (tls/… under
    /// --tls); port 0 takes a free port and prints it.
    #[arg(long, required = true)]
    pub listen: Vec<String>,
    /// Other routers to connect to (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// TLS with mutual authentication: admit only certificates of this
    /// directory's CA, and each client only for its role's keys.
    #[arg(long, value_name = "DIR")]
    pub tls: Option<PathBuf>,
    /// Link lease (ms).
    #[arg(long, default_value_t = 1000)]
    pub lease_ms: u64,
}

/// Route until SIGINT or SIGTERM.
pub fn router(a: RouterArgs) -> Result<(), CliError> {
    let o = railcosim_bus::BusOptions {
        lease_ms: a.lease_ms,
        tls: a.tls.clone(),
        ..railcosim_bus::BusOptions::plain(
            "router",
            a.listen.clone(),
            a.connect.clone(),
            railcosim_bus::Role::Router,
        )
    };
    // Blocks on the signals themselves: nothing to poll.
    let mut signals = Signals::new([SIGINT, SIGTERM])
        .map_err(|e| CliError::Failed(anyhow!("installing a signal handler: {e}")))?;
    let _router = railcosim_bus::open_router(&o).map_err(|e| CliError::BadInput(e.into()))?;
    for e in railcosim_bus::listening(&o).map_err(|e| CliError::Failed(e.into()))? {
        eprintln!("router: listening on {e}");
    }
    signals.forever().next();
    eprintln!("router: stopped");
    Ok(())
}
