//! The crate graph the architecture promises (ARCHITECTURE.md), checked on the real one: a
//! forbidden dependency edge, direct or through another crate, fails here.
//!
//! - `tipguard-gate`, the drive gate a motor microcontroller runs, depends on nothing at all
//!   (it is the bottom); `tipguard-wire`, the wire contract, on no tipguard crate but it.
//! - `tipguard-core`, the tick, links no IPC and no process adapter: not the
//!   iceoryx2 runtime, not `tipguard-ipc`, not `tipguard-supervisor`; and it depends directly
//!   on nothing but the wire, the kernel, the policies and thiserror (libc reaches it only
//!   inside faer's CPU detection and fileio's init-time reads).
//! - `tipguard-evaluate` runs the core offline and in closed loop without shared memory: no
//!   iceoryx2 runtime, no `tipguard-ipc`, no `tipguard-supervisor`.
//! - `tipguard-latency` links neither the simulator nor its physics engine (its figure's font
//!   comes from `tipguard-plot`).
//! - `tipguard-blackbox` (the recorder, the reader and the offline check) links no IPC: no
//!   iceoryx2 runtime, no `tipguard-ipc`, no `tipguard-supervisor`.
//! - `tipguard-monitor` (the live view) does not link the supervisor, and the
//!   supervisor links neither its WebSocket server nor tokio.
//! - A plain `cargo build` (the workspace's `default-members`) builds the run-time path: no
//!   tool under tools/, not the `tipguard` command, no rapier, SQLite or tokio.
//!
//! (`tipguard-wire` uses two of iceoryx2's building-block crates for its `ZeroCopySend`
//! marker, not the iceoryx2 runtime: the orphan rule lets only the crate that defines a
//! message implement the trait for it.)

use std::collections::{BTreeSet, HashMap};
use std::process::Command;

use serde_json::Value;

/// Package id -> (dependency id, has a normal edge).
type Nodes = HashMap<String, Vec<(String, bool)>>;
/// Package id -> package name.
type Names = HashMap<String, String>;

/// Every package `root` depends on through normal (non-dev, non-build) edges, by name.
fn closure(nodes: &Nodes, names: &Names, root: &str) -> BTreeSet<String> {
    let id = names
        .iter()
        .find(|(_, n)| n.as_str() == root)
        .map(|(id, _)| id.clone())
        .unwrap_or_else(|| panic!("no package {root} in the workspace"));
    let mut seen = BTreeSet::new();
    let mut stack = vec![id];
    while let Some(id) = stack.pop() {
        for (dep, normal) in &nodes[&id] {
            if *normal && seen.insert(names[dep].clone()) {
                stack.push(dep.clone());
            }
        }
    }
    seen
}

fn host_triple() -> String {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".to_owned());
    let out = Command::new(rustc).arg("-vV").output().expect("rustc runs");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_owned))
        .expect("rustc -vV names the host")
}

/// The resolved graph for this host: node id -> (dependency id, has a normal edge), and id ->
/// package name.
fn graph() -> (Nodes, Names) {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--filter-platform"])
        .arg(host_triple())
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON");
    let names = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["id"].as_str().unwrap().to_owned(),
                p["name"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    let nodes = meta["resolve"]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| {
            let deps = n["deps"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| {
                    let normal = d["dep_kinds"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .any(|k| k["kind"].is_null());
                    (d["pkg"].as_str().unwrap().to_owned(), normal)
                })
                .collect();
            (n["id"].as_str().unwrap().to_owned(), deps)
        })
        .collect();
    (nodes, names)
}

#[test]
fn no_forbidden_dependency_edge() {
    let (nodes, names) = graph();
    let rules: [(&str, &[&str]); 8] = [
        (
            "tipguard-core",
            &["iceoryx2", "tipguard-ipc", "tipguard-supervisor"],
        ),
        (
            "tipguard-evaluate",
            &["iceoryx2", "tipguard-ipc", "tipguard-supervisor"],
        ),
        ("tipguard-wire", &[]),
        // The latency benchmark draws its figure with the shared font loader, not the
        // simulator's physics.
        ("tipguard-latency", &["tipguard-rover-sim", "rapier3d"]),
        // Reading, checking and converting a black box needs no shared memory: a desk
        // without iceoryx2 replays a field recording through core's loop.
        (
            "tipguard-blackbox",
            &["iceoryx2", "tipguard-ipc", "tipguard-supervisor"],
        ),
        // The live view subscribes; it is no part of the decision or the supervisor.
        ("tipguard-monitor", &["tipguard-supervisor"]),
        // No async runtime, WebSocket server or physics engine in the real-time process: it
        // reads the rover profile from the profile crate, not the simulator.
        (
            "tipguard-supervisor",
            &["tokio", "foxglove", "tipguard-rover-sim", "rapier3d"],
        ),
        // The profile is read by the supervisor: it carries no simulator.
        ("tipguard-profile", &["tipguard-rover-sim", "rapier3d"]),
    ];
    let mut broken = Vec::new();
    for (root, forbidden) in rules {
        let deps = closure(&nodes, &names, root);
        assert!(
            !deps.is_empty() || root == "tipguard-wire",
            "{root} has no dependencies?"
        );
        for f in forbidden {
            if deps.contains(*f) {
                broken.push(format!("{root} -> {f}"));
            }
        }
        if root == "tipguard-wire" {
            broken.extend(
                deps.iter()
                    .filter(|d| d.starts_with("tipguard-") && *d != "tipguard-gate")
                    .map(|d| format!("{root} -> {d}")),
            );
        }
    }
    // The gate builds for a microcontroller: not one dependency, normal or otherwise.
    broken.extend(
        closure(&nodes, &names, "tipguard-gate")
            .into_iter()
            .map(|d| format!("tipguard-gate -> {d}")),
    );
    let core_id = names.iter().find(|(_, n)| *n == "tipguard-core").unwrap().0;
    let direct: BTreeSet<&str> = nodes[core_id]
        .iter()
        .filter(|(_, normal)| *normal)
        .map(|(id, _)| names[id].as_str())
        .collect();
    let allowed = BTreeSet::from([
        "tipguard-wire",
        "tipguard-lstm-kernel",
        "tipguard-policies",
        "thiserror",
    ]);
    broken.extend(
        direct
            .difference(&allowed)
            .map(|d| format!("tipguard-core -> {d} (direct)")),
    );
    assert!(broken.is_empty(), "forbidden dependency edges: {broken:?}");
}

/// The check can fail: the supervisor does link the iceoryx2 runtime and libc.
#[test]
fn the_check_sees_a_real_edge() {
    let (nodes, names) = graph();
    let deps = closure(&nodes, &names, "tipguard-supervisor");
    for must in ["iceoryx2", "libc", "tipguard-core", "tipguard-wire"] {
        assert!(
            deps.contains(must),
            "supervisor -> {must} not seen: {deps:?}"
        );
    }
}

/// A plain `cargo build` builds what runs on the rover (the workspace's `default-members`):
/// none of them is an offline tool or the command that links them, and none links the
/// simulator's physics, the tuner's SQLite or the live view's tokio.
#[test]
fn a_plain_build_builds_the_run_time_path_and_no_tool() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps"])
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success());
    let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON");
    let ids: BTreeSet<&str> = meta["workspace_default_members"]
        .as_array()
        .expect("cargo metadata names the default members")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    let defaults: Vec<String> = meta["packages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| ids.contains(p["id"].as_str().unwrap()))
        .map(|p| p["name"].as_str().unwrap().to_owned())
        .collect();
    assert!(
        defaults.contains(&"tipguard-supervisor".to_owned()),
        "{defaults:?}"
    );
    let (nodes, names) = graph();
    let mut broken = Vec::new();
    for member in &defaults {
        if member == "tipguard-cli" || is_tool(member) {
            broken.push(format!("{member} is a default member"));
        }
        for dep in closure(&nodes, &names, member) {
            if is_tool(&dep) || ["rapier3d", "rusqlite", "tokio"].contains(&dep.as_str()) {
                broken.push(format!("{member} -> {dep}"));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "a plain cargo build builds tools: {broken:?}"
    );
}

/// The crates under tools/.
fn is_tool(name: &str) -> bool {
    [
        "tipguard-plot",
        "tipguard-rover-sim",
        "tipguard-training",
        "tipguard-evaluate",
        "tipguard-latency",
        "tipguard-monitor",
    ]
    .contains(&name)
}
