//! A short run of the whole benchmark with real processes: every sample's command arrives and
//! the histograms fill. Nothing here is timed or compared with a bound (latency belongs in the
//! benchmark itself); the test checks that the pipeline measures.

use std::path::{Path, PathBuf};
use std::process::Command;

const ORCHESTRATOR: &str = env!("CARGO_BIN_EXE_tipguard-latency");

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The rows of `results.csv` as header-keyed maps.
fn rows(csv: &str) -> Vec<std::collections::HashMap<String, String>> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    lines
        .map(|l| {
            header
                .iter()
                .zip(l.split(','))
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

#[test]
fn two_seconds_at_100_hz_give_every_sample_its_command() {
    // `tipguard-supervisor` is another package's binary: `cargo test --workspace` (CI) builds
    // it next to this package's; a lone `cargo test -p tipguard-latency` does not, and then
    // this test fails saying so (it does not skip the iceoryx2 runs and pass).
    let bin_dir = Path::new(ORCHESTRATOR).parent().unwrap();
    let supervisor = bin_dir.join("tipguard-supervisor");
    assert!(
        supervisor.is_file(),
        "{} is not built: run `cargo build -p tipguard-supervisor` first, or `cargo test --workspace`",
        supervisor.display()
    );
    let out = std::env::temp_dir().join(format!("tipguard-latency-smoke-{}", std::process::id()));
    let output = Command::new(ORCHESTRATOR)
        .args([
            "--seconds",
            "2",
            "--rates",
            "100",
            "--hog",
            "off",
            "--wakes",
            "event",
        ])
        .args(["--transports", "udp,iceoryx2"])
        // The iceoryx2 run without and with the black box recording, each without and with
        // the live view and its viewers beside it.
        .args(["--record", "off,on", "--view", "off,on"])
        .arg("--model")
        .arg(root().join("models/paper_sim.json"))
        .arg("--policy")
        .arg(root().join("models/policy_sim.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "stderr:\n{stderr}");
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let rows = rows(&csv);
    assert_eq!(rows.len(), 1 + 4, "{csv}");
    for row in &rows {
        assert_eq!(row["published"], "200", "{csv}");
        assert_eq!(
            row["received"], "200",
            "every sample got its command: {csv}"
        );
        assert_eq!(row["lost"], "0", "{csv}");
        assert!(row["p50_ns"].parse::<u64>().unwrap() > 0, "{csv}");
        assert!(row["ticks_seen"].parse::<u64>().unwrap() > 0, "{csv}");
        assert_eq!(row["heap_allocs_loop"], "0", "{csv}");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("| udp | event | 100 Hz | idle |"),
        "{report}"
    );
    // A row of the table after `title` for the run whose other-CPU cell is `load`.
    let row = |title: &str, load: &str| -> Vec<String> {
        let (_, section) = report
            .split_once(title)
            .unwrap_or_else(|| panic!("a table {title:?}: {report}"));
        let row = section
            .lines()
            .find(|l| l.starts_with(&format!("| event | 100 Hz | {load} | 2 |")))
            .unwrap_or_else(|| panic!("a row {load:?} after {title:?}: {report}"));
        row.split('|').map(|c| c.trim().to_owned()).collect()
    };
    // The recording run beside the same run without, and its black box read back whole.
    let cells = row("The black box's cost", "idle, recording");
    assert!(
        cells[9].parse::<u64>().unwrap() >= 600,
        "every sample, command and status recorded: {cells:?}"
    );
    assert_eq!(cells[10], "0", "{cells:?}");
    // The live-view run beside the same run without: four viewers, each fed the statuses,
    // commands and IMU samples the monitor forwarded.
    let cells = row("The live view's cost", "idle, live view");
    assert_eq!(cells[9], "4", "{cells:?}");
    let forwarded: Vec<u64> = cells[10].split(" / ").map(|n| n.parse().unwrap()).collect();
    assert!(
        forwarded.iter().all(|&n| n >= 180),
        "status, commands and IMU forwarded: {cells:?}"
    );
    assert!(
        cells[11].parse::<u64>().unwrap() >= 540,
        "each viewer received what was served: {cells:?}"
    );
    assert!(out.join("latency.png").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_bad_command_line_is_refused_with_a_message() {
    let output = Command::new(ORCHESTRATOR)
        .args(["--rates", "fast"])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("invalid value 'fast' for '--rates <RATES>': a rate in Hz"),
        "{stderr}"
    );
    let output = Command::new(ORCHESTRATOR)
        .args(["--model", "/nonexistent/model.json"])
        .output()
        .unwrap();
    assert_ne!(output.status.code(), Some(0));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("not found") || stderr.contains("missing"),
        "{stderr}"
    );
}
