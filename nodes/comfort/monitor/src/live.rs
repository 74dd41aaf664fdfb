//! The live view: while the run goes on, the plot channels of its log (the
//! same JSON messages and JSON Schemas, from `railcosim_log::PlotFeed`)
//! served over the Foxglove WebSocket protocol, so that Foxglove's Plot
//! panel (or any client of the protocol) shows the run as it happens.

use anyhow::{anyhow, Context as _};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};
use railcosim_log::{plot_schema, PlotFeed, PLOT_TOPICS};
use railcosim_msgs::to_monitor::{End, Step};
use std::collections::{BTreeMap, HashSet};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// How the live view is served (the monitor's --live-* flags).
pub struct LiveOptions {
    /// HOST:PORT to listen on (port 0: any free port).
    pub addr: String,
    /// Messages kept per client when it reads slower than the run goes: a
    /// slower client loses the oldest (it is a view; the log has them all).
    pub backlog: usize,
    /// Wait for this many clients to subscribe before the run may start.
    pub wait_clients: usize,
    pub wait_timeout: Duration,
    /// After the end, serve connected clients until they leave, or this long.
    pub linger: Duration,
}

/// The server's clients: those that subscribed to at least one channel,
/// and how many are connected; every change is signalled.
#[derive(Default)]
struct Clients {
    subscribed: HashSet<foxglove::websocket::ClientId>,
    connected: usize,
}

#[derive(Default)]
struct Subscribers {
    clients: Mutex<Clients>,
    changed: Condvar,
}

impl Subscribers {
    fn update(&self, f: impl FnOnce(&mut Clients)) {
        if let Ok(mut c) = self.clients.lock() {
            f(&mut c);
        }
        self.changed.notify_all();
    }

    /// Wait until `done` holds or `timeout` passes; whether it holds.
    fn wait(&self, timeout: Duration, done: impl Fn(&Clients) -> bool) -> anyhow::Result<bool> {
        let c = self.clients.lock().map_err(poisoned)?;
        let (c, _) = self
            .changed
            .wait_timeout_while(c, timeout, |c| !done(c))
            .map_err(poisoned)?;
        Ok(done(&c))
    }
}

fn poisoned<T>(_: T) -> anyhow::Error {
    anyhow!("the live view's state was poisoned")
}

impl ServerListener for Subscribers {
    fn on_subscribe(&self, client: Client, _channel: ChannelView) {
        self.update(|c| {
            c.subscribed.insert(client.id());
        });
    }
    fn on_client_connect(&self) {
        self.update(|c| c.connected += 1);
    }
    fn on_client_disconnect(&self) {
        self.update(|c| c.connected = c.connected.saturating_sub(1));
    }
}

pub struct Live {
    server: Option<WebSocketServerHandle>,
    /// The SDK's context: the server and the channels hold it weakly.
    _context: Arc<Context>,
    channels: BTreeMap<&'static str, Arc<RawChannel>>,
    feed: PlotFeed,
    subscribers: Arc<Subscribers>,
    linger: Duration,
}

impl Live {
    /// Listen, advertise the plot channels; returns the URL a client opens.
    pub fn start(o: &LiveOptions, dt_s: f64) -> anyhow::Result<(Live, String)> {
        let (host, port) = o
            .addr
            .rsplit_once(':')
            .and_then(|(h, p)| Some((h.trim_matches(['[', ']']), p.parse::<u16>().ok()?)))
            .ok_or_else(|| anyhow!("--live `{}`: expected HOST:PORT", o.addr))?;
        let ctx = Context::new();
        let mut channels = BTreeMap::new();
        for (topic, _) in PLOT_TOPICS {
            let (name, encoding, text) =
                plot_schema(topic).ok_or_else(|| anyhow!("no schema for {topic}"))?;
            let mut meta = BTreeMap::new();
            meta.insert(
                "protocol".to_string(),
                railcosim_msgs::PROTOCOL_VERSION.to_string(),
            );
            let ch = ChannelBuilder::new(*topic)
                .context(&ctx)
                .message_encoding("json")
                .schema(Schema::new(name, encoding, text.into_bytes()))
                .metadata(meta)
                .build_raw()
                .with_context(|| format!("the live view's channel {topic}"))?;
            channels.insert(*topic, ch);
        }
        let subscribers = Arc::new(Subscribers::default());
        let server = WebSocketServer::new()
            .name("railcosim comfort-monitor")
            .bind(host, port)
            .context(&ctx)
            .listener(subscribers.clone())
            .message_backlog_size(o.backlog.max(1))
            .start_blocking()
            .map_err(|e| anyhow!("the live view on {}: {e}", o.addr))?;
        let url = format!("ws://{host}:{}", server.port());
        Ok((
            Live {
                server: Some(server),
                _context: ctx,
                channels,
                feed: PlotFeed::new(dt_s),
                subscribers,
                linger: o.linger,
            },
            url,
        ))
    }

    /// Wait until `n` clients have subscribed (the run waits for us).
    pub fn wait_for_clients(&self, n: usize, timeout: Duration) -> anyhow::Result<()> {
        if self
            .subscribers
            .wait(timeout, |c| c.subscribed.len() >= n)?
        {
            return Ok(());
        }
        let did = self
            .subscribers
            .clients
            .lock()
            .map(|c| c.subscribed.len())
            .unwrap_or(0);
        Err(anyhow!(
            "timed out after {} s waiting for {n} live-view client(s) to subscribe ({did} did)",
            timeout.as_secs_f64()
        ))
    }

    fn send(&self, m: &railcosim_log::LogMessage) {
        if let Some(ch) = self.channels.get(m.topic.as_str()) {
            ch.log_with_meta(&m.data, PartialMetadata::with_log_time(m.log_time_ns));
        }
    }

    /// One committed step, already taken by the monitor's `comfort`: its
    /// plot messages, as the log writes them.
    pub fn step(&self, s: &Step, comfort: &railcosim_comfort::Monitor) {
        for m in self.feed.step(s, 0, comfort) {
            self.send(&m);
        }
    }

    /// The end: the final comfort message, then serve the clients still
    /// connected until they leave or the linger time is up.
    pub fn end(&self, e: &End) {
        match self.feed.end(e, 0) {
            Ok(Some(m)) => self.send(&m),
            Ok(None) => {}
            Err(x) => eprintln!("comfort-monitor: live view: {x}"),
        }
        if let Err(x) = self.subscribers.wait(self.linger, |c| c.connected == 0) {
            eprintln!("comfort-monitor: live view: {x}");
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            s.stop().detach_all();
        }
    }
}
