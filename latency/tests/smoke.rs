//! A short run of the whole benchmark with real processes: every sample's command arrives and
//! the histograms fill. Nothing here is timed or compared with a bound (latency belongs in the
//! benchmark itself); the test checks that the pipeline measures.

use std::path::{Path, PathBuf};
use std::process::Command;

const ORCHESTRATOR: &str = env!("CARGO_BIN_EXE_tipguard-latency");

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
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
    // it next to this package's; a lone `cargo test -p tipguard-latency` may not have it.
    let bin_dir = Path::new(ORCHESTRATOR).parent().unwrap();
    let mut transports = vec!["udp"];
    let iceoryx2 = bin_dir.join("tipguard-supervisor").is_file();
    if iceoryx2 {
        transports.push("iceoryx2");
    } else {
        eprintln!(
            "SKIPPED the iceoryx2 run: {} not built (cargo build -p tipguard-supervisor)",
            bin_dir.join("tipguard-supervisor").display()
        );
    }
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
        .args(["--transports", &transports.join(",")])
        // The iceoryx2 run once more with the black box recording.
        .args(["--record", if iceoryx2 { "off,on" } else { "off" }])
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
    assert_eq!(
        rows.len(),
        transports.len() + usize::from(iceoryx2),
        "{csv}"
    );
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
    if iceoryx2 {
        // The recording run beside the same run without, and its black box read back whole.
        let (_, section) = report
            .split_once("The black box's cost")
            .unwrap_or_else(|| panic!("a recording table: {report}"));
        let row = section
            .lines()
            .find(|l| l.starts_with("| event | 100 Hz | idle | 2 |"))
            .unwrap_or_else(|| panic!("a recording row: {report}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let (messages, dropped) = (cells[9], cells[10]);
        assert!(
            messages.parse::<u64>().unwrap() >= 600,
            "every sample, command and status recorded: {row}"
        );
        assert_eq!(dropped, "0", "{row}");
    }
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
        stderr.contains("--rates: \"fast\" is not rates in Hz"),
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
