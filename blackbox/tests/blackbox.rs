//! The black box on real files: what goes in reads back, a file cut anywhere (what a crash
//! leaves) reads back up to its last whole chunk, files rotate and the oldest go.

// The offline check and the conversions, in this one test binary (Cargo.toml: autotests off).
#[path = "convert.rs"]
mod convert;
#[path = "reproduce.rs"]
mod reproduce;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use tipguard_blackbox::{
    ClockAnchor, Record, Recorder, RecorderConfig, TOPICS, recover, schema_of,
};

/// The tests' host clocks: monotonic 0 is 2026-12-24 00:00:00 UTC, a synchronised wall clock.
pub fn test_clock() -> ClockAnchor {
    ClockAnchor {
        monotonic_ns: 0,
        realtime_ns: TEST_EPOCH_NS,
        synchronised: true,
        max_error_us: 16,
    }
}

/// 2026-12-24 00:00:00 UTC, ns since the Unix epoch.
pub const TEST_EPOCH_NS: u64 = 1_798_070_400_000_000_000;

/// Runs the Python `script` on `arg` and returns what it printed; fails the test with its
/// error and what it `needs` (the packages `.ci/run` installs) when it does not succeed.
pub fn python(script: &str, arg: &Path, needs: &str) -> String {
    let out = std::process::Command::new("python3")
        .args(["-c", script, arg.to_str().unwrap()])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{needs}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}
use tipguard_wire::{Cause, CommandKind, ImuSample, ResetRequest, SafetyCommand, SupervisorStatus};

/// A directory of its own per test, removed at the end (shared by the modules).
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("tipguard-bb-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const MS: u64 = 1_000_000;

/// Tick `i` of a run: the sample, its command and status, as the supervisor hands them over.
fn tick(i: u64) -> [Record; 3] {
    let at = 5_000 * MS + i * 10 * MS;
    let sample = ImuSample::new(i, at - MS, [0.1, -0.2, 9.81], [0.01 * i as f32, 0.0, 0.0]);
    let mut command = SafetyCommand::stop(i, at + 20_000, i, CommandKind::Sample, Cause::TILT);
    command.received_ns = at;
    let status = SupervisorStatus {
        seq: i,
        stamp_ns: at + 30_000,
        sample_seq: i,
        ticks: i + 1,
        ..SupervisorStatus::default()
    };
    [
        Record::Imu {
            sample,
            received_ns: at,
            foreign: false,
        },
        Record::Command(command),
        Record::Status(status),
    ]
}

fn recorder(dir: &Path) -> Recorder {
    let mut meta = BTreeMap::new();
    meta.insert("model".to_owned(), "models/paper_sim.json".to_owned());
    Recorder::create(
        RecorderConfig::new(dir.to_path_buf()),
        0xfeed,
        meta,
        test_clock,
    )
    .unwrap()
}

#[test]
fn what_is_recorded_reads_back_complete_with_the_wire_fields() {
    let dir = TempDir::new("roundtrip");
    let mut r = recorder(&dir.0);
    for i in 0..50 {
        for record in tick(i) {
            r.write(&record).unwrap();
        }
    }
    let request = ResetRequest::new(7, 0xfeed, 1, 6_000 * MS);
    r.write(&Record::Reset {
        request,
        received_ns: 6_000 * MS + 5,
        forged: false,
    })
    .unwrap();
    r.note_dropped(3, 6_001 * MS).unwrap();
    let files = r.finish().unwrap();
    assert_eq!(files.len(), 1);

    let got = recover(&files[0]).unwrap();
    assert!(got.complete && got.stopped.is_none(), "{}", got.describe());
    assert_eq!(got.messages["/tipguard/imu"], 50);
    assert_eq!(got.messages["/tipguard/command"], 50);
    assert_eq!(got.messages["/tipguard/status"], 50);
    assert_eq!(got.messages["/tipguard/reset"], 1);
    assert_eq!(got.messages["/tipguard/blackbox"], 1);
    let imu: serde_json::Value = serde_json::from_str(&got.payloads["/tipguard/imu"][7]).unwrap();
    assert_eq!(imu["seq"], 7);
    assert_eq!(imu["received_ns"], 5_000 * MS + 70 * MS);
    assert_eq!(imu["values"].as_array().unwrap().len(), 6);
    let reset: serde_json::Value =
        serde_json::from_str(&got.payloads["/tipguard/reset"][0]).unwrap();
    assert_eq!(
        (reset["request_id"].as_u64(), reset["stop_id"].as_u64()),
        (Some(7), Some(1))
    );
    let command: serde_json::Value =
        serde_json::from_str(&got.payloads["/tipguard/command"][0]).unwrap();
    assert_eq!(command["cause"], Cause::TILT.bits());
    assert!(got.describe().contains("complete"), "{}", got.describe());
}

#[test]
fn every_payload_has_exactly_the_fields_its_schema_declares() {
    let dir = TempDir::new("schema");
    let mut r = recorder(&dir.0);
    for record in tick(3) {
        r.write(&record).unwrap();
    }
    let files = r.finish().unwrap();
    let got = recover(&files[0]).unwrap();
    for (topic, title, example) in [
        ("/tipguard/imu", "imu", &got.payloads["/tipguard/imu"][0]),
        (
            "/tipguard/command",
            "command",
            &got.payloads["/tipguard/command"][0],
        ),
        (
            "/tipguard/status",
            "status",
            &got.payloads["/tipguard/status"][0],
        ),
    ] {
        let value: serde_json::Value = serde_json::from_str(example).unwrap();
        let schema = schema_of(title, &value);
        let declared: Vec<&String> = schema["properties"].as_object().unwrap().keys().collect();
        let present: Vec<&String> = value.as_object().unwrap().keys().collect();
        assert_eq!(declared, present, "{topic}");
        assert!(TOPICS.contains(&topic));
    }
}

/// A file cut at any byte (a crash mid-write) reads back every message of every chunk that
/// was synced whole before the cut, and never panics or invents messages.
#[test]
fn a_file_cut_anywhere_reads_back_every_whole_chunk_before_the_cut() {
    let dir = TempDir::new("cut");
    let mut r = recorder(&dir.0);
    // (file length after a sync, messages written by then): chunk boundaries.
    let mut synced = vec![];
    for i in 0..120 {
        for record in tick(i) {
            r.write(&record).unwrap();
        }
        if i % 10 == 9 {
            r.sync().unwrap();
            let path = r.files()[0].clone();
            synced.push((std::fs::metadata(&path).unwrap().len(), r.written()));
        }
    }
    let files = r.finish().unwrap();
    let bytes = std::fs::read(&files[0]).unwrap();
    let whole = recover(&files[0]).unwrap().total();
    // 360 records, each IMU sample again for ROS 2 (120), and the file's clock anchor.
    assert_eq!(whole, 481);

    let cut_path = dir.0.join("cut.mcap");
    // Deterministic cut points over the whole file, and right at and around each boundary.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut cuts: Vec<usize> = (0..150)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % bytes.len() as u64) as usize
        })
        .collect();
    for &(len, _) in &synced {
        cuts.extend([len as usize - 1, len as usize, len as usize + 1]);
    }
    cuts.sort_unstable();
    let mut previous = 0;
    for cut in cuts {
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let got = recover(&cut_path).unwrap();
        let must = synced
            .iter()
            .filter(|(len, _)| *len as usize <= cut)
            .map(|(_, n)| *n)
            .max()
            .unwrap_or(0);
        assert!(
            got.total() >= must && got.total() <= whole,
            "cut at {cut}: {} (every chunk synced before it holds {must})",
            got.describe()
        );
        assert!(
            got.total() >= previous,
            "a longer prefix never reads back less"
        );
        previous = got.total();
        assert!(
            !got.complete || cut == bytes.len(),
            "cut at {cut} read as complete"
        );
    }
}

#[test]
fn files_rotate_by_size_and_only_the_newest_are_kept() {
    let dir = TempDir::new("rotate");
    let mut config = RecorderConfig::new(dir.0.clone());
    config.max_file_bytes = 16 * 1024;
    config.keep_files = 3;
    let mut r = Recorder::create(config, 0xbeef, BTreeMap::new(), test_clock).unwrap();
    for i in 0..400 {
        for record in tick(i) {
            r.write(&record).unwrap();
        }
        if i % 20 == 19 {
            r.sync().unwrap();
        }
    }
    let files = r.finish().unwrap();
    assert!(files.len() > 3, "rotated into {} files", files.len());
    let left: Vec<PathBuf> = std::fs::read_dir(&dir.0)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(left.len(), 3, "{left:?}");
    // The three kept are the newest, each a finished, readable file.
    for path in &files[files.len() - 3..] {
        assert!(left.contains(path), "{} was deleted", path.display());
        let got = recover(path).unwrap();
        assert!(got.complete, "{}", got.describe());
    }
}

#[test]
fn rotation_by_age_starts_a_new_file() {
    let dir = TempDir::new("age");
    let mut config = RecorderConfig::new(dir.0.clone());
    config.max_file_age = Duration::from_millis(1);
    let mut r = Recorder::create(config, 0xabc, BTreeMap::new(), test_clock).unwrap();
    for record in tick(0) {
        r.write(&record).unwrap();
    }
    std::thread::sleep(Duration::from_millis(5));
    r.sync().unwrap();
    for record in tick(1) {
        r.write(&record).unwrap();
    }
    let files = r.finish().unwrap();
    assert_eq!(files.len(), 2);
    // Three records, the sample again for ROS 2, and each file's own clock anchor.
    assert_eq!(recover(&files[0]).unwrap().total(), 5);
    assert_eq!(recover(&files[1]).unwrap().total(), 5);
}

#[test]
fn a_directory_that_cannot_be_created_is_an_error_naming_it() {
    let error = Recorder::create(
        RecorderConfig::new(PathBuf::from("/proc/tipguard-no/such")),
        1,
        BTreeMap::new(),
        test_clock,
    )
    .err()
    .expect("refused");
    assert!(
        error.to_string().contains("/proc/tipguard-no/such"),
        "{error}"
    );
}

/// The fsync cadence: once [`SYNC_INTERVAL`] has passed, `sync_if_due` (which the logger
/// thread calls every 20 ms) has written the open chunk, so a reader of the still-open file
/// (what a crash leaves) finds it.
#[test]
fn sync_if_due_writes_the_open_chunk_once_the_interval_has_passed() {
    let dir = TempDir::new("cadence");
    let mut r = recorder(&dir.0);
    let path = r.files()[0].clone();
    for record in tick(0) {
        r.write(&record).unwrap();
    }
    std::thread::sleep(tipguard_blackbox::SYNC_INTERVAL);
    r.sync_if_due().unwrap();
    let open = recover(&path).unwrap();
    assert_eq!(open.total(), 5, "{}", open.describe());
    assert!(!open.complete, "the file is still open: no footer yet");
    drop(r);
}

/// What a kill -9 can lose: `flush` (which the logger thread calls at every 20 ms drain)
/// writes the open chunk out without waiting for the sync interval, so the still-open file
/// reads it back; a flush with nothing new written adds no chunk.
#[test]
fn flush_writes_the_open_chunk_out_at_once_and_only_when_there_is_something_new() {
    let dir = TempDir::new("flush");
    let mut r = recorder(&dir.0);
    let path = r.files()[0].clone();
    for record in tick(0) {
        r.write(&record).unwrap();
    }
    assert_eq!(
        recover(&path).unwrap().total(),
        1,
        "only the clock anchor, written with the file's start; the rest is in the open chunk"
    );
    r.flush().unwrap();
    let open = recover(&path).unwrap();
    assert_eq!(open.total(), 5, "{}", open.describe());
    assert!(!open.complete, "the file is still open: no footer yet");
    let len = std::fs::metadata(&path).unwrap().len();
    r.flush().unwrap();
    assert_eq!(
        std::fs::metadata(&path).unwrap().len(),
        len,
        "no empty chunk"
    );
    drop(r);
}

/// The step the stepping clock below applies once armed (an NTP or GPS correction): +1 h.
const STEP_NS: u64 = 3_600_000_000_000;
static STEPPED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// A host whose wall clock reads the test's epoch at monotonic 0, one hour later once
/// [`STEPPED`] is set.
fn stepping_clock() -> ClockAnchor {
    let step = if STEPPED.load(std::sync::atomic::Ordering::SeqCst) {
        STEP_NS
    } else {
        0
    };
    ClockAnchor {
        realtime_ns: TEST_EPOCH_NS + step,
        ..test_clock()
    }
}

/// Issue 35, the black box in wall-clock time: the official mcap Python reader (PyPI `mcap`,
/// which nobody here wrote) reads every message's log time as the host's wall clock, the file
/// starts with its clock anchor, and a step of the wall clock (an NTP or GPS correction) is
/// written as a new anchor, the log times after it moved by the step while the payloads keep
/// their monotonic stamps. Needs python3 with `mcap` (`.ci/run` installs it); without it the
/// test fails naming it.
#[test]
fn the_official_mcap_reader_reads_wall_clock_log_times_and_the_anchors() {
    let dir = TempDir::new("wallclock");
    let mut r = Recorder::create(
        RecorderConfig::new(dir.0.clone()),
        0xc10c,
        BTreeMap::new(),
        stepping_clock,
    )
    .unwrap();
    for record in tick(0) {
        r.write(&record).unwrap();
    }
    STEPPED.store(true, std::sync::atomic::Ordering::SeqCst);
    r.sync().unwrap();
    for record in tick(1) {
        r.write(&record).unwrap();
    }
    let files = r.finish().unwrap();
    let script = r#"
import json, sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
        if channel.message_encoding != "json":
            continue  # the ROS 2 IMU channel (CDR): its own test
        payload = json.loads(message.data)
        if channel.topic in ("/tipguard/imu", "/tipguard/reset"):
            stamp = payload["received_ns"]  # what came in: its receipt
        else:
            stamp = payload.get("stamp_ns", payload.get("monotonic_ns"))
        print(channel.topic, message.log_time, message.publish_time, stamp,
              payload.get("realtime_ns", "-"))
"#;
    let lines: Vec<Vec<String>> = python(
        script,
        &files[0],
        "the mcap reader (pip install mcap; .ci/run installs it)",
    )
    .lines()
    .map(|l| l.split_whitespace().map(str::to_owned).collect())
    .collect();
    // The anchor first, then tick 0's three records, the step's anchor, tick 1's three.
    let topics: Vec<&str> = lines.iter().map(|l| l[0].as_str()).collect();
    assert_eq!(topics[0], "/tipguard/clock", "{topics:?}");
    assert_eq!(topics[4], "/tipguard/clock", "{topics:?}");
    assert_eq!(lines.len(), 8, "{topics:?}");
    let num = |l: &Vec<String>, i: usize| l[i].parse::<u64>().unwrap();
    for (k, line) in lines.iter().enumerate() {
        assert_eq!(
            num(line, 1),
            num(line, 2),
            "publish time is the log time: {line:?}"
        );
        let step = if k >= 4 { STEP_NS } else { 0 };
        let monotonic = num(line, 3);
        assert_eq!(
            num(line, 1),
            TEST_EPOCH_NS + step + monotonic,
            "log time = the anchor's wall clock at the payload's monotonic stamp: {line:?}"
        );
    }
    assert_eq!(
        num(&lines[4], 4),
        TEST_EPOCH_NS + STEP_NS,
        "the step's anchor"
    );
}

/// Issue 35, the IMU for ROS 2: every recorded sample is also a `sensor_msgs/msg/Imu` on
/// `/tipguard/imu/data` (CDR, `ros2msg` schema), and a reader nobody here wrote, the rosbags
/// package (PyPI), deserialises every one of them with ROS 2 Humble's own type: the values are
/// the JSON channel's, the stamp its sensor time on the wall clock. Needs python3 with `mcap`
/// and `rosbags` (`.ci/run` installs both); without them the test fails naming them.
#[test]
fn rosbags_reads_every_imu_sample_as_a_ros_2_imu_message() {
    let dir = TempDir::new("ros2imu");
    let mut r = Recorder::create(
        RecorderConfig::new(dir.0.clone()),
        0x2052,
        BTreeMap::new(),
        test_clock,
    )
    .unwrap();
    for i in 0..25 {
        for record in tick(i) {
            r.write(&record).unwrap();
        }
    }
    let files = r.finish().unwrap();
    let script = r#"
import json, sys
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore
store = get_typestore(Stores.ROS2_HUMBLE)
json_imu, ros_imu = [], []
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
        if channel.topic == "/tipguard/imu":
            json_imu.append(json.loads(message.data))
        elif channel.topic == "/tipguard/imu/data":
            assert channel.message_encoding == "cdr", channel.message_encoding
            assert schema.encoding == "ros2msg" and schema.name == "sensor_msgs/msg/Imu"
            m = store.deserialize_cdr(message.data, "sensor_msgs/msg/Imu")
            ros_imu.append((m, message.log_time))
assert len(ros_imu) == len(json_imu) == 25, (len(ros_imu), len(json_imu))
import struct
f32 = lambda x: struct.unpack("<f", struct.pack("<f", x))[0]  # the sample's own precision
for j, (m, log_time) in zip(json_imu, ros_imu):
    v = [f32(x) for x in j["values"]]
    a, g = m.linear_acceleration, m.angular_velocity
    assert [a.x, a.y, a.z] == v[:3], (m, v)  # widened exactly from the sample's f32
    assert [g.x, g.y, g.z] == v[3:], (m, v)
    assert m.header.frame_id == "imu_link"
    assert m.orientation_covariance[0] == -1.0
    stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
    print(stamp, j["stamp_ns"], log_time, j["received_ns"])
"#;
    let lines = python(
        script,
        &files[0],
        "rosbags and the mcap reader (pip install mcap rosbags; .ci/run installs them)",
    );
    assert_eq!(lines.lines().count(), 25);
    for line in lines.lines() {
        let n: Vec<u64> = line
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        assert_eq!(
            n[0],
            TEST_EPOCH_NS + n[1],
            "header stamp: the sensor stamp, wall clock"
        );
        assert_eq!(
            n[2],
            TEST_EPOCH_NS + n[3],
            "log time: the receipt, wall clock"
        );
    }
}
