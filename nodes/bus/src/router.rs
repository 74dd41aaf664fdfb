//! `railcosim router`: Zenoh's own router, run in this process (a Zenoh
//! session in router mode), so a multi-host run needs one known endpoint and
//! nothing else to install. Under TLS it admits only certificates of the
//! run's CA and applies the role ACL to every client.

use crate::{config, BusError, BusOptions, Mode, Role};
use zenoh::{Session, Wait};

/// A running router; it routes until dropped.
pub struct Router {
    #[allow(dead_code)]
    session: Session,
}

/// Start a router listening on `o.listen` (and connecting to `o.connect`,
/// other routers); the run id of `o` is not used: a router serves any run.
pub fn open_router(o: &BusOptions) -> Result<Router, BusError> {
    let o = BusOptions {
        mode: Some(Mode::Router),
        role: Role::Router,
        ..o.clone()
    };
    if o.listen.is_empty() {
        return Err(BusError::Endpoint(
            "(none): a router needs --listen tcp/HOST:PORT".into(),
        ));
    }
    let session = zenoh::open(config(&o)?)
        .wait()
        .map_err(|e| BusError::Zenoh(e.to_string()))?;
    Ok(Router { session })
}
