//! Which nodes of a run are alive, from their liveliness tokens.

use crate::transport::{Inlet, SampleKind, Transport, TransportError};
use crate::ProtocolError;
use railcosim_msgs::keys;
use std::time::{Duration, Instant};

pub struct Presence {
    events: Box<dyn Inlet>,
    alive: Vec<String>,
}

impl Presence {
    pub fn new(t: &dyn Transport, run_id: &str) -> Result<Self, TransportError> {
        Ok(Presence {
            events: t.watch_tokens(&keys::alive_all(run_id))?,
            alive: Vec::new(),
        })
    }

    /// Take pending events; returns the nodes that went away.
    pub fn poll(&mut self) -> Vec<String> {
        let mut gone = Vec::new();
        while let Ok(Some(s)) = self.events.try_recv() {
            let node = s.suffix().to_string();
            match s.kind {
                SampleKind::Put => {
                    if !self.alive.contains(&node) {
                        self.alive.push(node);
                    }
                }
                SampleKind::Delete => {
                    self.alive.retain(|n| n != &node);
                    gone.push(node);
                }
            }
        }
        gone
    }

    pub fn is_alive(&mut self, node: &str) -> bool {
        self.poll();
        self.alive.iter().any(|n| n == node)
    }

    /// Wait until `node` has a token.
    pub fn wait_for(&mut self, node: &str, timeout: Duration) -> Result<(), ProtocolError> {
        let t0 = Instant::now();
        while !self.is_alive(node) {
            let left = timeout.saturating_sub(t0.elapsed());
            if left.is_zero() {
                return Err(ProtocolError::Timeout {
                    what: format!("the {node} node to join"),
                    seconds: timeout.as_secs_f64(),
                });
            }
            // Block on the next event rather than spin.
            if let Some(s) = self
                .events
                .recv_timeout(left.min(Duration::from_millis(50)))?
            {
                let node = s.suffix().to_string();
                match s.kind {
                    SampleKind::Put if !self.alive.contains(&node) => self.alive.push(node),
                    SampleKind::Delete => self.alive.retain(|n| n != &node),
                    _ => {}
                }
            }
        }
        Ok(())
    }
}
