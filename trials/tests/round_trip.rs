//! Writing then loading gives the same trial; writing twice gives the same bytes.

mod common;

use std::path::Path;

use tipguard_trials::{
    Events, GroundTruth, Label, Layout, Trial, TrialMeta, TrialSource, sidecar_path,
};

/// xorshift64*: a fixed pseudo-random sequence, so the test needs no dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Any finite f32, including subnormals, huge and tiny magnitudes and -0.0.
    fn finite_f32(&mut self) -> f32 {
        loop {
            let v = f32::from_bits(self.next() as u32);
            if v.is_finite() {
                return v;
            }
        }
    }
}

fn full_trial(n: usize, seed: u64) -> Trial {
    let mut rng = Rng(seed | 1);
    let mut t = 0u64;
    let mut stamps = Vec::new();
    let mut samples = Vec::new();
    let mut labels = Vec::new();
    let mut truth = Vec::new();
    for i in 0..n {
        t += 1 + rng.next() % 20_000_000; // irregular, down to 1 ns
        stamps.push(t);
        samples.push(std::array::from_fn(|_| rng.finite_f32()));
        labels.push(Label::ALL[i % 4]);
        truth.push(GroundTruth {
            roll_rad: rng.finite_f32(),
            pitch_rad: rng.finite_f32(),
            stability_margin_rad: rng.finite_f32(),
            slip_ratio: rng.finite_f32(),
        });
    }
    let mut meta = TrialMeta::named("round_trip");
    meta.source = TrialSource::Simulated;
    meta.scenario = Some("flat".into());
    meta.seed = Some(seed);
    meta.rover = Some(serde_json::json!({ "mass_kg": 12.0, "track_m": 0.6 }));
    meta.generator = Some("test".into());
    Trial::new(meta, stamps, samples, Some(labels), Some(truth)).unwrap()
}

fn bytes(trial: &Trial) -> Vec<u8> {
    let mut v = Vec::new();
    trial.write_csv(&mut v).unwrap();
    v
}

#[test]
fn write_then_load_is_the_identity_with_truth_and_labels() {
    let dir = common::scratch("identity");
    let trial = full_trial(2000, 42);
    let path = dir.join("trial.csv");
    trial.write(&path).unwrap();
    assert!(sidecar_path(&path).exists());
    let back = Trial::load(&path).unwrap();
    assert_eq!(back, trial);
    assert_eq!(Trial::load_any(&path).unwrap(), trial);
}

#[test]
fn write_then_load_is_the_identity_without_optional_columns() {
    let (meta, stamps, samples, _, _) = full_trial(50, 7).into_parts();
    let trial = Trial::new(meta, stamps, samples, None, None).unwrap();
    let text = bytes(&trial);
    assert!(text.starts_with(b"t,ax,ay,az,gx,gy,gz\n"));
    let back = Trial::read_csv(
        &text[..],
        Path::new("mem.csv"),
        Some(Layout::Tipguard),
        trial.meta().clone(),
    )
    .unwrap();
    assert_eq!(back, trial);
}

#[test]
fn same_trial_gives_same_bytes() {
    let a = bytes(&full_trial(500, 3));
    let b = bytes(&full_trial(500, 3));
    assert_eq!(a, b);
    let dir = common::scratch("bytes");
    let t = full_trial(500, 3);
    t.write(dir.join("a.csv")).unwrap();
    Trial::load(dir.join("a.csv"))
        .unwrap()
        .write(dir.join("b.csv"))
        .unwrap();
    assert_eq!(
        std::fs::read(dir.join("a.csv")).unwrap(),
        std::fs::read(dir.join("b.csv")).unwrap()
    );
}

#[test]
fn columns_are_found_by_name_in_any_order_and_extras_are_ignored() {
    let text = "label, gz ,gy,gx,extra,az,ay,ax,t\r\n\
                normal,6,5,4,x,3,2,1,0.5\r\n\
                slip,-6,-5,-4,y,-3,-2,-1,0.51\r\n";
    let t = Trial::read_csv(
        text.as_bytes(),
        Path::new("m.csv"),
        None,
        TrialMeta::named("m"),
    )
    .unwrap();
    assert_eq!(t.stamps_ns(), &[500_000_000, 510_000_000]);
    assert_eq!(t.samples()[0], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!(t.samples()[1], [-1.0, -2.0, -3.0, -4.0, -5.0, -6.0]);
    assert_eq!(t.labels(), Some(&[Label::Normal, Label::Slip][..]));
    assert!(t.truth().is_none());
}

#[test]
fn a_csv_without_sidecar_is_named_after_its_stem() {
    let dir = common::scratch("no-sidecar");
    let path = dir.join("hand_made.csv");
    std::fs::write(
        &path,
        "t,ax,ay,az,gx,gy,gz\n0,0,0,9.81,0,0,0\n0.01,0,0,9.81,0,0,0\n",
    )
    .unwrap();
    let t = Trial::load(&path).unwrap();
    assert_eq!(t.meta().name, "hand_made");
    assert_eq!(t.meta().source, TrialSource::Unknown);
    assert!((t.sample_rate().hz() - 100.0).abs() < 1e-9);
}

#[test]
fn events_survive_the_round_trip() {
    let (meta, stamps, samples, _, _) = full_trial(6, 9).into_parts();
    use Label::*;
    let labels = vec![Normal, Slip, Normal, TipOverRisk, TippedOver, TippedOver];
    let trial = Trial::new(meta, stamps, samples, Some(labels), None).unwrap();
    let back = Trial::read_csv(
        &bytes(&trial)[..],
        Path::new("m.csv"),
        None,
        TrialMeta::named("m"),
    )
    .unwrap();
    let (a, b) = (
        Events::from_trial(&trial).unwrap(),
        Events::from_trial(&back).unwrap(),
    );
    assert_eq!(a, b);
    assert_eq!(a.risk_onsets.len(), 1);
    assert_eq!(a.point_of_no_return.unwrap().index, 4);
    assert_eq!(a.slip_intervals.len(), 1);
}

#[test]
fn a_folder_of_trials_loads_in_path_order() {
    let dir = common::scratch("folder");
    full_trial(10, 2).write(dir.join("b.csv")).unwrap();
    full_trial(10, 1).write(dir.join("a.csv")).unwrap();
    std::fs::write(dir.join("notes.txt"), "not a trial").unwrap();
    let all = Trial::load_folder(&dir).unwrap();
    assert_eq!(all, vec![full_trial(10, 1), full_trial(10, 2)]);
    let e = Trial::load_folder(dir.join("missing")).unwrap_err();
    assert!(
        matches!(e, tipguard_trials::LoadError::ReadDir { .. }),
        "{e}"
    );
}
