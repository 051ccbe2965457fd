//! Trials to MCAP and back: a labelled trial with ground truth survives the round trip
//! exactly; a black-box recording reads back as the driver's samples, and what a trial cannot
//! hold (another publisher's samples, NaN, duplicates) is counted, not lost silently.

use std::collections::BTreeMap;

use tipguard_blackbox::{Record, Recorder, RecorderConfig, read_imu, read_trial, write_trial};
use tipguard_trials::{GroundTruth, Label, Trial, TrialMeta};
use tipguard_wire::ImuSample;

use super::{TempDir, test_clock};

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
