//! What a node tells the process that launched it: one JSON object a line
//! on its stdout, when it was started with `--status-lines`
//! (docs/protocol.md "Status lines"). Its stderr is for people; this is
//! for programs — `railcosim run` decides restarts, exit codes and the last
//! line of a failed run from these, never from the wording of a message.

use serde::{Deserialize, Serialize};

/// Longest status line a launcher reads (bytes, newline included): a
/// failure's message is a few hundred bytes; a longer line is refused.
pub const MAX_STATUS_LINE_BYTES: usize = 64 << 10;

/// One event of a node's life, as its launcher sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case", deny_unknown_fields)]
pub enum Status {
    /// The node listens on `endpoint` (a port-0 listener's actual port).
    Listening { node: String, endpoint: String },
    /// The master committed `step` of the run's `steps`.
    Progress { step: u64, steps: u64 },
    /// A resumed run starts again at checkpoint `step`; the log it continues
    /// reached `log_last_step`.
    Resumed { step: u64, log_last_step: u64 },
    /// The run's vehicle was lost (`cause`); the master waits up to
    /// `timeout_s` for a new instance and goes back to checkpoint `step`.
    AwaitingRejoin {
        step: u64,
        timeout_s: f64,
        cause: Failure,
    },
    /// A new vehicle instance joined at checkpoint `step`.
    Rejoined { step: u64 },
    /// The node ends with this failure (its exit code follows from the kind).
    Failed { failure: Failure },
}

/// A failure, typed: what happened, to which participant, at which step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Failure {
    pub kind: FailureKind,
    /// The node binary that reports it (`track-bridge-node`, `vehicle-node`, …).
    pub node: String,
    /// The participant it concerns, as the run names it (e.g. "vehicle
    /// sks300, cars 1-10"), where there is one.
    pub participant: Option<String>,
    /// The step the run was at (the step being computed), where known.
    pub step: Option<u64>,
    /// For people: the whole cause, rendered once.
    pub message: String,
}

impl Failure {
    /// A failure of `kind` that `node` reports, of no participant or step.
    pub fn new(kind: FailureKind, node: &str, message: impl std::fmt::Display) -> Failure {
        Failure {
            kind,
            node: node.to_string(),
            participant: None,
            step: None,
            message: message.to_string(),
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Failure {}

/// What kind of failure ended a node or a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureKind {
    /// A participant's node went away (its liveliness token was deleted).
    Lost,
    /// A participant did not answer a step within the step timeout.
    NoAnswer,
    /// A node or participant the run waits for at start-up did not come.
    Timeout,
    /// Refused at admission (wrong scenario, protocol, cars) or a message refused.
    Refused,
    /// A participant answered, but wrongly (counts, non-finite values).
    WrongAnswer,
    /// A model failed (a diverged solve, an unusable response).
    Model,
    /// The arguments, the scenario or a file given were refused.
    BadInput,
    /// The run was stopped by a signal to it (SIGINT/SIGTERM).
    Interrupted,
    /// The bus failed under the node.
    Transport,
    /// A node exited with a failure code without saying why.
    Exited,
    /// A node was killed by a signal (it died: a crash, the OOM killer, kill -9).
    Killed,
    /// Anything else: a file that could not be written, a bug.
    Other,
}

impl FailureKind {
    /// Every kind, in the order of the enum.
    pub const ALL: [FailureKind; 12] = [
        FailureKind::Lost,
        FailureKind::NoAnswer,
        FailureKind::Timeout,
        FailureKind::Refused,
        FailureKind::WrongAnswer,
        FailureKind::Model,
        FailureKind::BadInput,
        FailureKind::Interrupted,
        FailureKind::Transport,
        FailureKind::Exited,
        FailureKind::Killed,
        FailureKind::Other,
    ];

    /// A node that died or hung: a fresh instance resumed from the latest
    /// checkpoint may finish the run. Every other kind would happen again
    /// (a model's error, a bad input) or was asked for (an interrupt).
    pub fn restartable(self) -> bool {
        matches!(
            self,
            FailureKind::Lost | FailureKind::NoAnswer | FailureKind::Killed
        )
    }

    /// The exit code of a process that ends with it: 2 for what was wrong
    /// with its input, 1 for a failure during the run.
    pub fn exit_code(self) -> u8 {
        match self {
            FailureKind::BadInput => 2,
            _ => 1,
        }
    }

    /// The bus's lease may be the cause (a link silent for longer than it
    /// is dropped): worth a hint naming the lease.
    pub fn lease_may_explain(self) -> bool {
        matches!(
            self,
            FailureKind::Lost | FailureKind::NoAnswer | FailureKind::Timeout
        )
    }
}

impl Status {
    /// The line a node writes (no newline).
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).expect("a status serialises")
    }

    /// Read one line a node wrote: refused when longer than
    /// [`MAX_STATUS_LINE_BYTES`] or not a status.
    pub fn from_line(line: &str) -> Result<Status, String> {
        if line.len() > MAX_STATUS_LINE_BYTES {
            return Err(format!(
                "a status line of {} bytes (at most {MAX_STATUS_LINE_BYTES})",
                line.len()
            ));
        }
        serde_json::from_str(line).map_err(|e| format!("not a status line: {e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_dead_or_silent_node_is_restartable() {
        use FailureKind::*;
        for k in FailureKind::ALL {
            let want = matches!(k, Lost | NoAnswer | Killed);
            assert_eq!(k.restartable(), want, "{k:?}");
            assert_eq!(k.exit_code(), if k == BadInput { 2 } else { 1 }, "{k:?}");
        }
    }

    /// docs/protocol.md's table of kinds has a row for each, restart and
    /// exit code as the type says.
    #[test]
    fn docs_protocol_md_lists_every_kind_as_the_type_decides_it() {
        let page = include_str!("../../docs/protocol.md");
        for k in FailureKind::ALL {
            let name = serde_json::to_value(k).unwrap();
            let name = name.as_str().unwrap();
            let row = page
                .lines()
                .find(|l| l.starts_with(&format!("| `{name}` |")))
                .unwrap_or_else(|| panic!("docs/protocol.md has no row for `{name}`"));
            let cells: Vec<&str> = row.split('|').map(str::trim).collect();
            let restart = if k.restartable() { "yes" } else { "no" };
            assert_eq!(cells[3], restart, "{row}");
            assert_eq!(cells[4], k.exit_code().to_string(), "{row}");
        }
    }

    #[test]
    fn a_status_line_round_trips_and_a_bad_one_is_refused() {
        let s = Status::Failed {
            failure: Failure {
                kind: FailureKind::Lost,
                node: "track-bridge-node".into(),
                participant: Some("vehicle sks300, cars 1-10".into()),
                step: Some(107),
                message: "vehicle sks300, cars 1-10: lost".into(),
            },
        };
        let line = s.to_line();
        assert!(!line.contains('\n'));
        assert!(line.starts_with(r#"{"status":"failed","failure":{"kind":"lost","#));
        assert_eq!(Status::from_line(&line).unwrap(), s);
        assert!(Status::from_line(r#"{"status":"exploded"}"#).is_err());
        assert!(Status::from_line(r#"{"status":"progress","step":1,"steps":2,"x":1}"#).is_err());
        let long = " ".repeat(MAX_STATUS_LINE_BYTES + 1);
        assert!(Status::from_line(&long).unwrap_err().contains("at most"));
    }
}
