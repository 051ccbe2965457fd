//! `tipguard blackbox`: a person's view of a black-box file, whole or cut short by a crash.

use std::collections::BTreeMap;
use std::process::Command;

use tipguard_tests::TempDir;

const TIPGUARD: &str = env!("CARGO_BIN_EXE_tipguard");

use tipguard_blackbox::{Record, Recorder, RecorderConfig};
use tipguard_wire::ImuSample;

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(TIPGUARD).args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The test's host clocks: monotonic 0 is 2026-12-24 00:00:00 UTC.
fn test_clock() -> tipguard_blackbox::ClockAnchor {
    tipguard_blackbox::ClockAnchor {
        monotonic_ns: 0,
        realtime_ns: 1_798_070_400_000_000_000,
        synchronised: true,
        max_error_us: 16,
    }
}

#[test]
fn it_says_what_a_file_holds_and_what_a_cut_cost_it() {
    let dir = TempDir::new("blackbox-cli");
    let mut recorder = Recorder::create(
        RecorderConfig::new(dir.path().to_path_buf()),
        7,
        BTreeMap::new(),
        test_clock,
    )
    .unwrap();
    let mut first_chunk_end = 0;
    for i in 0..40u64 {
        let sample = ImuSample::new(i, i * 10_000_000, [0.0, 0.0, 9.81], [0.0; 3]);
        recorder
            .write(&Record::Imu {
                sample,
                received_ns: i * 10_000_000 + 1000,
                foreign: false,
            })
            .unwrap();
        if i == 19 {
            recorder.sync().unwrap();
            first_chunk_end = std::fs::metadata(&recorder.files()[0]).unwrap().len() as usize;
        }
    }
    let file = recorder.finish().unwrap().remove(0);
    let (ok, out, err) = run(&["blackbox", file.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        out.contains(
            "81 messages (/tipguard/clock 1, /tipguard/imu 40, /tipguard/imu/data 40); complete"
        ),
        "{out}"
    );
    // The test's clock: monotonic 0 is 2026-12-24 00:00:00 UTC; samples from 0 to 390 ms.
    assert!(
        out.contains(
            "recorded 2026-12-24 00:00:00.000 to 2026-12-24 00:00:00.390 UTC; the wall clock \
             synchronised at every anchor"
        ),
        "{out}"
    );

    // What a crash inside the second chunk leaves.
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..first_chunk_end + 100]).unwrap();
    let (ok, out, err) = run(&["blackbox", cut.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        out.contains("41 messages (/tipguard/clock 1, /tipguard/imu 20, /tipguard/imu/data 20)"),
        "{out}"
    );
    assert!(out.contains("what follows it is lost"), "{out}");

    let (ok, _, err) = run(&["blackbox", "/nonexistent/run.mcap"]);
    assert!(!ok);
    assert!(err.contains("/nonexistent/run.mcap"), "{err}");
}
