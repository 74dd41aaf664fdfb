//! What the protocol needs of a transport, and nothing more: publishers on a
//! key, subscriptions on a key expression, and liveliness tokens. Zenoh
//! implements it in `railcosim-bus`; [`crate::memory`] implements it with
//! in-process channels for tests.
//!
//! Key expressions are Zenoh's: chunks separated by `/`, `*` matches one
//! chunk, `**` any number of chunks (zero included).

use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::sync::Mutex;
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TransportError {
    /// The transport itself failed (Zenoh's message, or a closed channel).
    #[error("transport: {0}")]
    Failed(String),
    /// The other side of a subscription went away: nothing more will come.
    #[error("transport closed while waiting on {0}")]
    Closed(String),
}

/// A put, or (for liveliness) a token that went away.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleKind {
    Put,
    Delete,
}

/// One message as it arrived: its full key and its bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub key: String,
    pub payload: Vec<u8>,
    pub kind: SampleKind,
}

impl Sample {
    /// The last key chunk (`.../wheels` → `wheels`).
    pub fn suffix(&self) -> &str {
        self.key.rsplit('/').next().unwrap_or("")
    }
    /// The chunk before the last (`.../vehicle_to_master/<vid>/hello` → `<vid>`).
    pub fn parent_chunk(&self) -> &str {
        let mut it = self.key.rsplit('/');
        it.next();
        it.next().unwrap_or("")
    }
}

/// Where messages are put on one key. Never drops a message.
pub trait Outlet: Send {
    fn put(&self, payload: Vec<u8>) -> Result<(), TransportError>;
    fn key(&self) -> &str;
}

/// The queue of a subscription, in arrival order (unbounded: a receiver that
/// falls behind never blocks the sender).
pub trait Inlet: Send {
    /// The next sample, or `None` when `timeout` passed without one.
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Sample>, TransportError>;
    /// The next sample if one is waiting.
    fn try_recv(&self) -> Result<Option<Sample>, TransportError>;
}

/// An [`Inlet`] on a channel that a transport's receive side fills (Zenoh's
/// callback thread, the in-memory hub); `keep` is held as long as the inlet
/// (a subscriber whose drop would undeclare it).
pub struct ChannelInlet {
    what: String,
    rx: Mutex<Receiver<Sample>>,
    _keep: Option<Box<dyn Send>>,
}

impl ChannelInlet {
    pub fn new(what: impl Into<String>, rx: Receiver<Sample>, keep: Option<Box<dyn Send>>) -> Self {
        ChannelInlet {
            what: what.into(),
            rx: Mutex::new(rx),
            _keep: keep,
        }
    }

    fn rx(&self) -> std::sync::MutexGuard<'_, Receiver<Sample>> {
        // A panicking reader must not poison the others' view.
        self.rx.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Inlet for ChannelInlet {
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Sample>, TransportError> {
        match self.rx().recv_timeout(timeout) {
            Ok(s) => Ok(Some(s)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(TransportError::Closed(self.what.clone())),
        }
    }
    fn try_recv(&self) -> Result<Option<Sample>, TransportError> {
        match self.rx().try_recv() {
            Ok(s) => Ok(Some(s)),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(TransportError::Closed(self.what.clone())),
        }
    }
}

/// Held while a node is alive; dropping it tells the others it is gone.
pub trait Token: Send {}

/// A node's view of the network.
pub trait Transport {
    fn publisher(&self, key: &str) -> Result<Box<dyn Outlet>, TransportError>;
    fn subscribe(&self, key_expr: &str) -> Result<Box<dyn Inlet>, TransportError>;
    /// Declare a liveliness token on `key`.
    fn token(&self, key: &str) -> Result<Box<dyn Token>, TransportError>;
    /// Liveliness events on `key_expr`: a `Put` for every token alive now
    /// (history) and every one that appears, a `Delete` for every one that goes.
    fn watch_tokens(&self, key_expr: &str) -> Result<Box<dyn Inlet>, TransportError>;
}

/// Does `key` match `expr` (Zenoh's `*` and `**` wildcards)?
pub fn key_matches(expr: &str, key: &str) -> bool {
    fn go(e: &[&str], k: &[&str]) -> bool {
        match (e.first(), k.first()) {
            (None, None) => true,
            (Some(&"**"), _) => go(&e[1..], k) || (!k.is_empty() && go(e, &k[1..])),
            (Some(&"*"), Some(_)) => go(&e[1..], &k[1..]),
            (Some(a), Some(b)) => a == b && go(&e[1..], &k[1..]),
            _ => false,
        }
    }
    let e: Vec<&str> = expr.split('/').collect();
    let k: Vec<&str> = key.split('/').collect();
    go(&e, &k)
}

#[cfg(test)]
mod tests {
    use super::key_matches;

    #[test]
    fn wildcards_match_as_zenoh_does() {
        assert!(key_matches("a/*/c", "a/b/c"));
        assert!(!key_matches("a/*/c", "a/b/x/c"));
        assert!(key_matches("a/**", "a/b/x/c"));
        assert!(key_matches("a/**", "a"));
        assert!(key_matches("a/**/c", "a/c"));
        assert!(!key_matches("a/b", "a/b/c"));
        assert!(!key_matches("a/*", "a"));
    }
}
