//! An in-memory [`Transport`]: every "session" of one [`MemoryBus`] hears
//! every other, as peers on one Zenoh network do, through unbounded
//! channels. For unit tests of the protocol without a network.

use crate::transport::{
    key_matches, ChannelInlet, Inlet, Outlet, Sample, SampleKind, Token, Transport, TransportError,
};
use std::sync::mpsc::{channel, Sender};
use std::sync::{Arc, Mutex};

#[derive(Default)]
struct Hub {
    subs: Vec<(String, Sender<Sample>)>,
    watchers: Vec<(String, Sender<Sample>)>,
    /// Live tokens: (id, key).
    tokens: Vec<(u64, String)>,
    next_token: u64,
}

impl Hub {
    fn send(list: &mut Vec<(String, Sender<Sample>)>, s: &Sample) {
        // A dropped subscription's sender fails: forget it.
        list.retain(|(expr, tx)| !key_matches(expr, &s.key) || tx.send(s.clone()).is_ok());
    }
}

/// One network in memory; `session()` gives each node its own view of it.
#[derive(Clone, Default)]
pub struct MemoryBus {
    hub: Arc<Mutex<Hub>>,
}

impl MemoryBus {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn session(&self) -> MemorySession {
        MemorySession {
            hub: self.hub.clone(),
        }
    }
}

/// A node's [`Transport`] on a [`MemoryBus`].
#[derive(Clone)]
pub struct MemorySession {
    hub: Arc<Mutex<Hub>>,
}

fn lock(hub: &Mutex<Hub>) -> std::sync::MutexGuard<'_, Hub> {
    // A panicking test thread must not poison the others' view.
    hub.lock().unwrap_or_else(|p| p.into_inner())
}

struct MemOutlet {
    key: String,
    hub: Arc<Mutex<Hub>>,
}

impl Outlet for MemOutlet {
    fn put(&self, payload: Vec<u8>) -> Result<(), TransportError> {
        let s = Sample {
            key: self.key.clone(),
            payload,
            kind: SampleKind::Put,
        };
        Hub::send(&mut lock(&self.hub).subs, &s);
        Ok(())
    }
    fn key(&self) -> &str {
        &self.key
    }
}

struct MemToken {
    id: u64,
    hub: Arc<Mutex<Hub>>,
}

impl Token for MemToken {}

impl Drop for MemToken {
    fn drop(&mut self) {
        let mut h = lock(&self.hub);
        if let Some(i) = h.tokens.iter().position(|(id, _)| *id == self.id) {
            let (_, key) = h.tokens.remove(i);
            let s = Sample {
                key,
                payload: Vec::new(),
                kind: SampleKind::Delete,
            };
            Hub::send(&mut h.watchers, &s);
        }
    }
}

impl Transport for MemorySession {
    fn publisher(&self, key: &str) -> Result<Box<dyn Outlet>, TransportError> {
        Ok(Box::new(MemOutlet {
            key: key.to_string(),
            hub: self.hub.clone(),
        }))
    }
    fn subscribe(&self, key_expr: &str) -> Result<Box<dyn Inlet>, TransportError> {
        let (tx, rx) = channel();
        lock(&self.hub).subs.push((key_expr.to_string(), tx));
        Ok(Box::new(ChannelInlet::new(key_expr, rx, None)))
    }
    fn token(&self, key: &str) -> Result<Box<dyn Token>, TransportError> {
        let mut h = lock(&self.hub);
        let id = h.next_token;
        h.next_token += 1;
        h.tokens.push((id, key.to_string()));
        let s = Sample {
            key: key.to_string(),
            payload: Vec::new(),
            kind: SampleKind::Put,
        };
        Hub::send(&mut h.watchers, &s);
        Ok(Box::new(MemToken {
            id,
            hub: self.hub.clone(),
        }))
    }
    fn watch_tokens(&self, key_expr: &str) -> Result<Box<dyn Inlet>, TransportError> {
        let (tx, rx) = channel();
        let mut h = lock(&self.hub);
        for (_, key) in h.tokens.iter().filter(|(_, k)| key_matches(key_expr, k)) {
            let _ = tx.send(Sample {
                key: key.clone(),
                payload: Vec::new(),
                kind: SampleKind::Put,
            });
        }
        h.watchers.push((key_expr.to_string(), tx));
        Ok(Box::new(ChannelInlet::new(
            format!("liveliness {key_expr}"),
            rx,
            None,
        )))
    }
}
