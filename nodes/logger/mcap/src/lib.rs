//! railcosim's MCAP log format (docs/logs.md), and nothing above it: the
//! channel layout, a writer that flushes a chunk every K steps (so a killed
//! logger loses at most K steps and leaves a file that still reads), a
//! reader that checks every record before the MCAP reader sees it and
//! accepts truncated files, recovery, the chain of a resumed run's logs, and
//! what `inspect` reports. No physics in its dependency tree: what a third
//! party links to read our logs (replay, diff and the plot feed are
//! `railcosim-log`, above it).
//!
//! Channels:
//! - one per key expression of the run, topic = the key below
//!   `railcosim/<run>/` (e.g. `vehicle_to_master/cars-1-10/wheels`), the exact
//!   bincode payloads (message encoding [`BINCODE_ENCODING`], a schema per
//!   message type naming the layout and the protocol version);
//! - JSON channels under `plot/` with a JSON Schema, for viewers.
//!
//! Times: `log_time` = simulation time (ns) = step · dt; `sequence` = step;
//! `publish_time` = wall time (ns since the Unix epoch), the only wall-clock value.

use mcap::records::{MessageHeader, Metadata, Record};
use mcap::{Attachment, WriteOptions, Writer};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

mod check;
pub mod inspect;
mod schemas;
pub use schemas::{plot_schema, PLOT_TOPICS};

/// Message encoding of the raw channels.
pub const BINCODE_ENCODING: &str = "railcosim-bincode";
/// Schema encoding of the raw channels: the layout as text (docs/protocol.md).
pub const BINCODE_SCHEMA_ENCODING: &str = "railcosim-bincode-layout";
/// Metadata record names.
pub const META_RUN: &str = "railcosim.run";
pub const META_SCENARIO: &str = "railcosim.scenario";
pub const META_LOGGER: &str = "railcosim.logger";
pub const META_SUMMARY: &str = "railcosim.summary";
/// A resumed run's log: which log and step it continues.
pub const META_RESUME: &str = "railcosim.resume";

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not an MCAP file or unreadable from the start: {detail}")]
    Unreadable { path: String, detail: String },
    #[error("MCAP: {0}")]
    Mcap(String),
    /// The log does not hold what was asked of it (a scenario, a hello, a
    /// well-formed message): the log's fault, not the command's.
    #[error("{0}")]
    Content(String),
    /// A model rebuilt to replay a log failed.
    #[error("{0}")]
    Replay(String),
    #[error("{path}: {reason}")]
    Csv { path: String, reason: String },
}

fn mcap_err(e: mcap::McapError) -> LogError {
    LogError::Mcap(e.to_string())
}

/// The message type on a raw topic, from its last key chunk.
pub fn message_type(topic: &str) -> &'static str {
    match topic.rsplit('/').next().unwrap_or("") {
        "hello" => "Hello",
        "welcome" => "Welcome",
        "advance" => "Advance",
        "wheels" => "Wheels",
        "commit" => "Commit",
        "committed" => "Committed",
        "step" => "Step",
        "end" => "End",
        "track-bridge" if topic.starts_with("checkpoint/") => "Checkpoint",
        _ => "Unknown",
    }
}

fn layout(ty: &str) -> String {
    use railcosim_msgs::master_to_vehicle::{Advance, Commit, Welcome};
    use railcosim_msgs::to_monitor::{End, Step};
    use railcosim_msgs::vehicle_to_master::{Committed, Hello, Wheels};
    use railcosim_msgs::Message;
    let body = match ty {
        "Hello" => Hello::LAYOUT,
        "Welcome" => Welcome::LAYOUT,
        "Advance" => Advance::LAYOUT,
        "Wheels" => Wheels::LAYOUT,
        "Commit" => Commit::LAYOUT,
        "Committed" => Committed::LAYOUT,
        "Step" => Step::LAYOUT,
        "End" => End::LAYOUT,
        "Checkpoint" => railcosim_msgs::master_to_logger::Checkpoint::LAYOUT,
        _ => "opaque bytes",
    };
    format!(
        "railcosim protocol {} (docs/protocol.md), bincode 2 fixed-width little-endian: \
         {ty} {{ {body} }}; {}; \
         Vec = u64 count + items, String = u64 length + UTF-8, Option = u8 tag + value",
        railcosim_msgs::PROTOCOL_VERSION,
        railcosim_msgs::SHARED_LAYOUT
    )
}

/// One message of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct LogMessage {
    pub topic: String,
    /// The step (`sequence`).
    pub step: u64,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// Writes a run's log.
pub struct LogWriter {
    w: Writer<BufWriter<File>>,
    path: String,
    schemas: BTreeMap<String, u16>,
    channels: BTreeMap<String, u16>,
    flush_every: u64,
    last_flush_step: u64,
    pub messages: u64,
}

impl LogWriter {
    /// Create `path` (zstd chunks; a chunk is closed and flushed every
    /// `flush_every` steps, and whenever it grows past 4 MiB).
    pub fn create(path: &Path, flush_every: u64) -> Result<Self, LogError> {
        let ps = path.display().to_string();
        if let Some(d) = path.parent() {
            if !d.as_os_str().is_empty() {
                std::fs::create_dir_all(d).map_err(|source| LogError::Io {
                    path: d.display().to_string(),
                    source,
                })?;
            }
        }
        let f = File::create(path).map_err(|source| LogError::Io {
            path: ps.clone(),
            source,
        })?;
        // zstd level 1 in one worker thread: the log is written beside a
        // running co-simulation, whose cores it must not take (level 3 with a
        // worker per core cost the master ~10% on 2 cores; the file is ~10%
        // larger).
        let w = WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .compression_threads(1)
            .chunk_size(Some(4 << 20))
            .profile("railcosim")
            .library(format!("railcosim {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(f))
            .map_err(mcap_err)?;
        Ok(LogWriter {
            w,
            path: ps,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            flush_every: flush_every.max(1),
            last_flush_step: 0,
            messages: 0,
        })
    }

    pub fn path(&self) -> &str {
        &self.path
    }

    fn channel(&mut self, topic: &str) -> Result<u16, LogError> {
        if let Some(c) = self.channels.get(topic) {
            return Ok(*c);
        }
        let (schema_name, schema_enc, schema_data, msg_enc) = match plot_schema(topic) {
            Some((name, enc, js)) => (name, enc, js, "json"),
            None => {
                let ty = message_type(topic);
                (
                    format!("railcosim.{ty}"),
                    BINCODE_SCHEMA_ENCODING,
                    layout(ty),
                    BINCODE_ENCODING,
                )
            }
        };
        let sid = match self.schemas.get(&schema_name) {
            Some(s) => *s,
            None => {
                let s = self
                    .w
                    .add_schema(&schema_name, schema_enc, schema_data.as_bytes())
                    .map_err(mcap_err)?;
                self.schemas.insert(schema_name.clone(), s);
                s
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert(
            "protocol".to_string(),
            railcosim_msgs::PROTOCOL_VERSION.to_string(),
        );
        let c = self
            .w
            .add_channel(sid, topic, msg_enc, &meta)
            .map_err(mcap_err)?;
        self.channels.insert(topic.to_string(), c);
        Ok(c)
    }

    /// Write one message; flushes a chunk once `flush_every` steps have passed.
    pub fn write(&mut self, m: &LogMessage) -> Result<(), LogError> {
        let c = self.channel(&m.topic)?;
        self.w
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: c,
                    // MCAP sequences are u32: 2^32 steps are 20 days at 0.4 ms.
                    sequence: m.step as u32,
                    log_time: m.log_time_ns,
                    publish_time: m.publish_time_ns,
                },
                &m.data,
            )
            .map_err(mcap_err)?;
        self.messages += 1;
        if m.step >= self.last_flush_step + self.flush_every {
            self.flush()?;
            self.last_flush_step = m.step;
        }
        Ok(())
    }

    /// Close the current chunk and push it to the file.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.w.flush().map_err(mcap_err)
    }

    pub fn metadata(&mut self, name: &str, map: BTreeMap<String, String>) -> Result<(), LogError> {
        self.w
            .write_metadata(&Metadata {
                name: name.into(),
                metadata: map,
            })
            .map_err(mcap_err)
    }

    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> Result<(), LogError> {
        self.w
            .attach(&Attachment {
                log_time: 0,
                create_time: 0,
                name: name.into(),
                media_type: media_type.into(),
                data: Cow::Borrowed(data),
            })
            .map_err(mcap_err)
    }

    /// Write the summary section and the footer: the file is complete.
    pub fn finish(mut self) -> Result<(), LogError> {
        self.w.finish().map_err(mcap_err)?;
        Ok(())
    }
}

/// Everything in a log, in file order.
#[derive(Debug, Clone, Default)]
pub struct LogContents {
    pub messages: Vec<LogMessage>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// (name, media type, data)
    pub attachments: Vec<(String, String, Vec<u8>)>,
    /// The file ends with a footer (it was finished).
    pub finished: bool,
    /// Where reading stopped early (a truncated or damaged end), if it did.
    pub truncated: Option<String>,
    /// Reading stopped at a damaged record (a length, a chunk's size or CRC,
    /// a record longer than its chunk), not at a cut-off end.
    pub damaged: bool,
}

impl LogContents {
    /// Messages of one topic.
    pub fn topic<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a LogMessage> + 'a {
        self.messages.iter().filter(move |m| m.topic == topic)
    }

    /// Raw (bincode) topics, sorted.
    pub fn raw_topics(&self) -> Vec<String> {
        let mut t: Vec<String> = self
            .messages
            .iter()
            .filter(|m| !m.topic.starts_with("plot/"))
            .map(|m| m.topic.clone())
            .collect();
        t.sort();
        t.dedup();
        t
    }

    /// The logger wrote its last record: a finished file whose logger
    /// metadata says every step was written.
    pub fn complete(&self) -> bool {
        self.finished
            && self.truncated.is_none()
            && self
                .metadata
                .get(META_LOGGER)
                .and_then(|m| m.get("complete"))
                .map(|v| v == "true")
                .unwrap_or(false)
    }

    /// Last step with a committed `to_monitor/step` message.
    pub fn last_step(&self) -> u64 {
        self.topic("to_monitor/step")
            .map(|m| m.step)
            .max()
            .unwrap_or(0)
    }
}

/// Read a log, complete or truncated: records are read in order until the
/// end, or until the first record that is cut off or damaged.
pub fn read(path: &Path) -> Result<LogContents, LogError> {
    read_part(path, false)
}

/// The records a log starts with, before its first chunk: the metadata (the
/// scenario, the run, what a resumed run continues) and the attachments,
/// without the messages (nothing is decompressed).
pub fn read_head(path: &Path) -> Result<LogContents, LogError> {
    read_part(path, true)
}

fn read_part(path: &Path, head_only: bool) -> Result<LogContents, LogError> {
    let ps = path.display().to_string();
    let buf = std::fs::read(path).map_err(|source| LogError::Io {
        path: ps.clone(),
        source,
    })?;
    if buf.len() < 8 || &buf[..8] != mcap::MAGIC {
        return Err(LogError::Unreadable {
            path: ps,
            detail: "no MCAP magic at the start".into(),
        });
    }
    // Only the records that pass the checks reach the MCAP reader.
    let (sound, damage) = if head_only {
        (check::head_len(&buf), None)
    } else {
        check::sound_prefix(&buf)
    };
    let buf = &buf[..sound];
    let mut out = LogContents::default();
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let opts = mcap::read::Options::IgnoreEndMagic.into();
    let reader = mcap::read::ChunkFlattener::new_with_options(buf, opts).map_err(|e| {
        LogError::Unreadable {
            path: ps.clone(),
            detail: e.to_string(),
        }
    })?;
    for r in reader {
        match r {
            Ok(Record::Channel(c)) => {
                topics.insert(c.id, c.topic.clone());
            }
            Ok(Record::Message { header, data }) => {
                let topic = topics
                    .get(&header.channel_id)
                    .cloned()
                    .unwrap_or_else(|| format!("unknown-channel-{}", header.channel_id));
                out.messages.push(LogMessage {
                    topic,
                    step: header.sequence as u64,
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    data: data.into_owned(),
                });
            }
            Ok(Record::Metadata(m)) => {
                out.metadata.insert(m.name, m.metadata);
            }
            Ok(Record::Attachment { header, data, .. }) => {
                out.attachments
                    .push((header.name, header.media_type, data.into_owned()));
            }
            Ok(Record::Footer(_)) => out.finished = true,
            Ok(_) => {}
            Err(e) => {
                out.truncated = Some(e.to_string());
                break;
            }
        }
    }
    if let Some(d) = damage {
        out.finished = false;
        out.damaged = true;
        out.truncated = Some(format!("{d} (the records before it are read)"));
    }
    if !out.finished && out.truncated.is_none() {
        out.truncated = Some("no footer: the file ends before the logger finished".into());
    }
    Ok(out)
}

/// Write `c` as a complete log (what `recover` does with a truncated one).
pub fn rewrite(
    c: &LogContents,
    path: &Path,
    logger: BTreeMap<String, String>,
) -> Result<(), LogError> {
    let mut w = LogWriter::create(path, u64::MAX)?;
    for (name, map) in &c.metadata {
        if name != META_LOGGER {
            w.metadata(name, map.clone())?;
        }
    }
    for (name, media, data) in &c.attachments {
        w.attach(name, media, data)?;
    }
    for m in &c.messages {
        w.write(m)?;
    }
    w.metadata(META_LOGGER, logger)?;
    w.finish()
}

/// Rewrite a truncated log as a finished file at `out`, marked recovered;
/// returns the last step it holds. `None` when it is finished already.
pub fn recover(c: &LogContents, out: &Path) -> Result<Option<u64>, LogError> {
    if c.finished && c.truncated.is_none() {
        return Ok(None);
    }
    let last = c.last_step();
    let logger: BTreeMap<String, String> = [
        ("complete".to_string(), "false".to_string()),
        ("recovered".to_string(), "true".to_string()),
        ("steps".to_string(), last.to_string()),
        (
            "truncated".to_string(),
            c.truncated.clone().unwrap_or_default(),
        ),
    ]
    .into();
    rewrite(c, out, logger)?;
    Ok(Some(last))
}

/// Most logs a chain of resumed runs may have (a loop of logs that name
/// each other ends here, named).
pub const MAX_CHAIN: usize = 64;

/// The run of the log at `path`: the log itself, and when it continues
/// another (a resumed run: metadata `railcosim.resume`), that log's messages
/// up to the checkpoint it resumed from before its own, and so on back to
/// the run's first log. Metadata, attachments and the end are the last
/// log's. `diff`, `replay`, `export` and `resume` read a run this way.
pub fn read_run(path: &Path) -> Result<LogContents, LogError> {
    let mut c = read(path)?;
    let mut at = path.to_path_buf();
    let mut parts: Vec<Vec<LogMessage>> = Vec::new();
    let mut resume = c.metadata.get(META_RESUME).cloned();
    while let Some(r) = resume {
        if parts.len() >= MAX_CHAIN {
            return Err(LogError::Content(format!(
                "{}: more than {MAX_CHAIN} logs continue each other",
                path.display()
            )));
        }
        let (Some(log), Some(step)) = (
            r.get("log"),
            r.get("step").and_then(|x| x.parse::<u64>().ok()),
        ) else {
            return Err(LogError::Content(format!(
                "{}: its railcosim.resume metadata has no log or step",
                at.display()
            )));
        };
        let older = read(Path::new(log)).map_err(|e| {
            LogError::Content(format!(
                "{} continues {log} from step {step}, which cannot be read: {e}",
                at.display()
            ))
        })?;
        let end = older
            .messages
            .iter()
            .position(|m| m.topic == railcosim_msgs::master_to_logger::CHECKPOINT_TOPIC && m.step == step)
            .ok_or_else(|| {
                LogError::Content(format!(
                    "{} continues {log} from its checkpoint at step {step}, which that log does not hold",
                    at.display()
                ))
            })?;
        parts.push(older.messages[..=end].to_vec());
        resume = older.metadata.get(META_RESUME).cloned();
        at = PathBuf::from(log);
    }
    if !parts.is_empty() {
        let own = std::mem::take(&mut c.messages);
        c.messages = parts.into_iter().rev().flatten().chain(own).collect();
    }
    Ok(c)
}

#[cfg(test)]
mod tests;
