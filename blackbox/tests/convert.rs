//! Trials to MCAP and back: a labelled trial with ground truth survives the round trip
//! exactly; a black-box recording reads back as the driver's samples, and what a trial cannot
//! hold (another publisher's samples, NaN, duplicates) is counted, not lost silently.

use std::collections::BTreeMap;

use tipguard_blackbox::{Record, Recorder, RecorderConfig, read_imu, read_trial, write_trial};
use tipguard_trials::{GroundTruth, Label, Trial, TrialMeta};
use tipguard_wire::ImuSample;

use super::{TempDir, python, test_clock};

fn trial(n: usize, labelled: bool) -> Trial {
    let stamps: Vec<u64> = (0..n as u64).map(|i| 1_000 + i * 10_000_000).collect();
    let samples = (0..n)
        .map(|i| {
            let x = i as f32 * 0.37;
            [
                x.sin(),
                x.cos() * 0.1,
                9.81 - x * 1e-3,
                1e-7 * x,
                -0.3,
                0.1 / (1.0 + x),
            ]
        })
        .collect();
    let labels = labelled.then(|| {
        (0..n)
            .map(|i| {
                if i > n / 2 {
                    Label::TipOverRisk
                } else {
                    Label::Normal
                }
            })
            .collect()
    });
    let truth = labelled.then(|| {
        (0..n)
            .map(|i| GroundTruth {
                roll_rad: i as f32 * 1e-3,
                pitch_rad: -0.2,
                stability_margin_rad: 0.7 - i as f32 * 1e-3,
                slip_ratio: 0.05,
            })
            .collect()
    });
    let mut meta = TrialMeta::named("round-trip");
    meta.seed = Some(7);
    Trial::new(meta, stamps, samples, labels, truth).unwrap()
}

#[test]
fn a_labelled_trial_survives_mcap_and_back_exactly() {
    let dir = TempDir::new("cv-round");
    for labelled in [true, false] {
        let original = trial(300, labelled);
        let path = dir.0.join(format!("trial-{labelled}.mcap"));
        write_trial(&original, &path).unwrap();
        let back = read_trial(&path).unwrap();
        assert_eq!(back.trial, original, "labelled {labelled}");
        assert_eq!(back.describe(), "300 samples");
        // The file exists: converting onto it is refused, not overwritten.
        assert!(write_trial(&original, &path).is_err());
    }
}

#[test]
fn a_recording_reads_back_as_the_drivers_samples_counting_what_a_trial_cannot_hold() {
    let dir = TempDir::new("cv-recording");
    let mut r = Recorder::create(
        RecorderConfig::new(dir.0.clone()),
        9,
        BTreeMap::new(),
        test_clock,
    )
    .unwrap();
    let mut sent = Vec::new();
    for i in 0..100u64 {
        let mut sample = ImuSample::new(i, i * 10_000_000, [0.0, 0.1, 9.8], [0.0; 3]);
        if i == 40 {
            sample.values[3] = f32::NAN;
        }
        let stamp = sample.stamp_ns;
        r.write(&Record::Imu {
            sample,
            received_ns: stamp + 5,
            foreign: i == 60,
        })
        .unwrap();
        if i != 60 {
            sent.push(sample);
        }
        if i == 70 {
            // The driver sent 70 twice.
            r.write(&Record::Imu {
                sample,
                received_ns: stamp + 9,
                foreign: false,
            })
            .unwrap();
            sent.push(sample);
        }
    }
    let file = r.finish().unwrap().remove(0);

    let (imu, foreign) = read_imu(&file).unwrap();
    assert_eq!(foreign, 1);
    assert_eq!(imu.len(), sent.len());
    for (got, want) in imu.iter().zip(&sent) {
        assert_eq!(got.seq, want.seq);
        assert_eq!(got.stamp_ns, want.stamp_ns);
        for (g, w) in got.values.iter().zip(&want.values) {
            assert!(g.to_bits() == w.to_bits() || (g.is_nan() && w.is_nan()));
        }
    }

    let read = read_trial(&file).unwrap();
    assert_eq!(
        read.trial.len(),
        98,
        "100 sent and a duplicate, less the three"
    );
    assert_eq!(
        (read.foreign, read.non_finite, read.out_of_order),
        (1, 1, 1)
    );
    let text = read.describe();
    assert!(
        text.contains("1 left out (from another publisher)") && text.contains("non-finite"),
        "{text}"
    );
    assert!(read.trial.labels().is_none());
}

/// Issue 35: a ROS 2 bag is training data. A bag written by a tool nobody here wrote (rosbags'
/// rosbag2 writer, MCAP storage, ROS 2 Humble's `sensor_msgs/msg/Imu`) reads back as the
/// samples it holds, in tipguard's axis order at the sample's precision, stamped with their
/// header times, and converts to a trial. Needs python3 with `rosbags` (`.ci/run` installs it).
#[test]
fn a_ros_2_bags_imu_topic_reads_back_as_a_trial() {
    let dir = TempDir::new("rosbag");
    let bag = dir.0.join("bag");
    let script = r#"
import sys
import numpy as np
from pathlib import Path
from rosbags.rosbag2 import Writer, StoragePlugin
from rosbags.typesys import Stores, get_typestore
ts = get_typestore(Stores.ROS2_HUMBLE)
T = ts.types
with Writer(Path(sys.argv[1]), version=8, storage_plugin=StoragePlugin.MCAP) as w:
    imu = w.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=ts)
    for i in range(50):
        t = 1_700_000_000_000_000_000 + i * 10_000_000
        v = lambda a, b, c: T["geometry_msgs/msg/Vector3"](x=a, y=b, z=c)
        m = T["sensor_msgs/msg/Imu"](
            header=T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
                frame_id="imu"),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=np.zeros(9),
            angular_velocity=v(0.01 * i, -0.02, 0.5),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=v(0.1, -0.2 * i, 9.81),
            linear_acceleration_covariance=np.zeros(9))
        w.write(imu, t, ts.serialize_cdr(m, "sensor_msgs/msg/Imu"))
"#;
    python(
        script,
        &bag,
        "rosbags (pip install rosbags; .ci/run installs it)",
    );
    let file = bag.join("bag.mcap");
    let (imu, foreign) = read_imu(&file).unwrap();
    assert_eq!((imu.len(), foreign), (50, 0));
    for (i, s) in imu.iter().enumerate() {
        let i64_ = i as u64;
        assert_eq!(s.stamp_ns, 1_700_000_000_000_000_000 + i64_ * 10_000_000);
        let want = [0.1, -0.2 * i as f64, 9.81, 0.01 * i as f64, -0.02, 0.5].map(|v| v as f32);
        assert_eq!(s.values, want, "sample {i}");
    }
    let read = read_trial(&file).unwrap();
    assert_eq!(read.trial.len(), 50, "{}", read.describe());
}
