//! The architecture as a test: physics and format packages never depend on
//! Zenoh (only `railcosim-bus` and the binaries that glue it to a library
//! may), and `cli/` stays thin. Read from `cargo metadata`, so a new package
//! is checked without being listed here.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The packages that may reach Zenoh: the bus itself, the flags crate that
/// opens it for the binaries, the run session that starts the nodes (and
/// the studies, which run their sweeps through it), and the binaries.
const MAY_USE_ZENOH: &[&str] = &[
    "railcosim-bus",
    "railcosim-args",
    "railcosim-launch",
    "railcosim-studies",
    "railcosim-cli",
    "railcosim-vehicle-node",
    "railcosim-track-bridge-node",
    "railcosim-comfort-monitor",
    "railcosim-mcap-logger",
    "railcosim-example-rust-vehicle",
];

fn workspace_root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap()
}

/// (workspace members by name, normal dependencies by package id, names by id).
type Graph = (
    BTreeMap<String, String>,
    BTreeMap<String, Vec<String>>,
    BTreeMap<String, String>,
);

/// This machine's target triple (`rustc -vV`): the resolve is filtered to
/// it, so `cargo metadata` needs no other platform's crates (and no network).
fn host() -> String {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let out = std::process::Command::new(rustc)
        .arg("-vV")
        .output()
        .expect("rustc -vV runs");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_string))
        .expect("rustc -vV names the host")
}

fn metadata() -> Graph {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--offline"])
        .args(["--filter-platform", &host()])
        .current_dir(workspace_root())
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: BTreeMap<String, String> = v["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["id"].as_str().unwrap().to_string(),
                p["name"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let members: BTreeMap<String, String> = v["workspace_members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|id| {
            let id = id.as_str().unwrap().to_string();
            (names[&id].clone(), id)
        })
        .collect();
    let mut deps = BTreeMap::new();
    for n in v["resolve"]["nodes"].as_array().unwrap() {
        let normal: Vec<String> = n["deps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|k| k["kind"].is_null())
            })
            .map(|d| d["pkg"].as_str().unwrap().to_string())
            .collect();
        deps.insert(n["id"].as_str().unwrap().to_string(), normal);
    }
    (members, deps, names)
}

/// The chain of packages from `from` to a package named `target`, if any.
fn path_to(
    from: &str,
    target: &str,
    deps: &BTreeMap<String, Vec<String>>,
    names: &BTreeMap<String, String>,
) -> Option<Vec<String>> {
    let mut seen = BTreeSet::new();
    let mut stack = vec![vec![from.to_string()]];
    while let Some(path) = stack.pop() {
        let last = path.last().unwrap().clone();
        if names[&last] == target {
            return Some(path.iter().map(|id| names[id].clone()).collect());
        }
        if !seen.insert(last.clone()) {
            continue;
        }
        for d in deps.get(&last).into_iter().flatten() {
            let mut p = path.clone();
            p.push(d.clone());
            stack.push(p);
        }
    }
    None
}

#[test]
fn physics_and_format_packages_never_depend_on_zenoh() {
    let (members, deps, names) = metadata();
    assert!(members.contains_key("railcosim-protocol"), "{members:?}");
    let mut offenders = Vec::new();
    for (name, id) in &members {
        if MAY_USE_ZENOH.contains(&name.as_str()) {
            continue;
        }
        if let Some(chain) = path_to(id, "zenoh", &deps, &names) {
            offenders.push(chain.join(" -> "));
        }
    }
    assert!(
        offenders.is_empty(),
        "packages that must not depend on Zenoh do: {offenders:#?}"
    );
    // And the bus is the only package that names Zenoh itself.
    for (name, id) in &members {
        let direct = deps[id].iter().any(|d| names[d] == "zenoh");
        assert!(
            !direct || name == "railcosim-bus",
            "{name} depends on zenoh directly; go through railcosim-bus"
        );
    }
}

/// Issue 29: the MCAP format is what a third party links to read our logs:
/// no physics, no coupling, no bus in its dependency tree.
#[test]
fn the_mcap_format_crate_holds_no_physics() {
    let (members, deps, names) = metadata();
    let id = &members["railcosim-mcap"];
    for banned in [
        "railcosim-dynamics",
        "railcosim-vehicle",
        "railcosim-track-bridge",
        "railcosim-comfort",
        "railcosim-coupling",
        "railcosim-run",
        "railcosim-scenario",
        "railcosim-protocol",
        "railcosim-bus",
        "nalgebra",
        "rustfft",
        "zenoh",
    ] {
        assert!(
            members.contains_key(banned) || !banned.starts_with("railcosim"),
            "{banned} is not a member any more: update this list"
        );
        if let Some(chain) = path_to(id, banned, &deps, &names) {
            panic!("railcosim-mcap reaches {banned}: {}", chain.join(" -> "));
        }
    }
}

fn rust_lines(dir: &Path) -> usize {
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            if p.file_name().is_some_and(|f| f == "target") {
                continue;
            }
            n += rust_lines(&p);
        } else if p.extension().is_some_and(|x| x == "rs") {
            n += std::fs::read_to_string(&p).unwrap().lines().count();
        }
    }
    n
}

#[test]
fn the_cli_only_parses_dispatches_and_prints() {
    let root = workspace_root();
    let cli = rust_lines(&root.join("cli"));
    let all = cli + rust_lines(&root.join("nodes")) + rust_lines(&root.join("msgs"));
    let share = cli as f64 / all as f64;
    // Issue 29: starting, watching and resuming a run is a library
    // (railcosim-launch); what is left in cli/ parses and prints.
    assert!(
        share < 0.10,
        "cli/ holds {cli} of {all} lines ({:.0}%): move the logic to a library",
        100.0 * share
    );
}

/// Issue 29: files with one job. A source file past 700 lines holds
/// several; split it where its jobs part.
#[test]
fn no_source_file_is_over_700_lines() {
    fn walk(dir: &Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_dir() && !["target", "vendor", ".git"].contains(&name.as_str()) {
                walk(&p, out);
            } else if name.ends_with(".rs") {
                let n = std::fs::read_to_string(&p).unwrap().lines().count();
                if n > 700 {
                    out.push(format!("{} ({n} lines)", p.display()));
                }
            }
        }
    }
    let mut long = Vec::new();
    for top in ["cli", "nodes", "msgs", "examples", "tests"] {
        walk(&workspace_root().join(top), &mut long);
    }
    long.sort();
    assert!(long.is_empty(), "files over 700 lines: {long:#?}");
}

/// The Rust sources of the workspace's libraries and binaries, test code
/// left out (files named tests.rs or *_tests.rs, and what follows a
/// `#[cfg(test)]`).
fn product_sources() -> Vec<(std::path::PathBuf, String)> {
    fn walk(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_dir() && name != "target" && name != "tests" && name != "vendor" {
                walk(&p, out);
            } else if name.ends_with(".rs") && name != "tests.rs" && !name.ends_with("_tests.rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    for top in ["cli", "nodes", "msgs", "examples"] {
        walk(&workspace_root().join(top), &mut files);
    }
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            let product = text.split("#[cfg(test)]").next().unwrap().to_string();
            (p, product)
        })
        .collect()
}

/// Issue 29: a failure is a type. What a run does after a failure (restart,
/// exit code, its last line) is decided by matching variants; no product
/// code looks for words in a message. A `.contains("…")` on a string is
/// how text matching starts: none is allowed outside test code.
#[test]
fn no_error_is_matched_by_its_text() {
    let mut found = Vec::new();
    for (p, text) in product_sources() {
        for (i, line) in text.lines().enumerate() {
            let l = line.trim_start();
            if l.starts_with("//") {
                continue;
            }
            if l.contains(".contains(\"")
                || l.contains(".starts_with(\"error")
                || l.contains(".strip_prefix(\"error")
            {
                found.push(format!("{}:{}: {}", p.display(), i + 1, l));
            }
        }
    }
    assert!(
        found.is_empty(),
        "text matched in product code (match a typed error instead):\n{}",
        found.join("\n")
    );
}
