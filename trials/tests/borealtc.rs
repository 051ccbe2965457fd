//! Every real BorealTC file in ../shared/data/borealtc loads, at 100 Hz, with gravity on z.

use std::path::PathBuf;

use tipguard_trials::{AZ, GX, Layout, Trial, TrialSource, borealtc_files};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/borealtc")
}

#[test]
fn every_borealtc_file_loads() {
    let files = borealtc_files(root()).expect("BorealTC data in ../shared/data/borealtc");
    assert_eq!(files.len(), 29, "files found: {files:?}");
    let mut samples = 0;
    for f in &files {
        let t = Trial::load_borealtc(f).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.meta().source, TrialSource::Recorded);
        assert!(t.meta().name.contains('/'), "{}", t.meta().name);
        let rate = t.sample_rate();
        assert!(
            (rate.hz() - 100.0).abs() < 0.01,
            "{}: {} Hz",
            f.display(),
            rate.hz()
        );
        assert_eq!(rate.gaps, 0, "{}", f.display());
        // Specific force on z averages about +9.8 (the rover drives on near-level ground).
        let mean_az: f64 =
            t.samples().iter().map(|s| f64::from(s[AZ])).sum::<f64>() / t.len() as f64;
        assert!(
            (9.0..10.6).contains(&mean_az),
            "{}: mean az {mean_az}",
            f.display()
        );
        assert!(t.labels().is_none() && t.truth().is_none());
        samples += t.len();
    }
    // The README's line count minus one header per file.
    assert_eq!(samples, 233_611 - 29, "total samples");
}

#[test]
fn borealtc_columns_are_reordered_into_imu_order() {
    // First data row of ASPHALT/imu_00.csv: time,wx,wy,wz,ax,ay,az.
    let t = Trial::load_borealtc(root().join("ASPHALT/imu_00.csv")).unwrap();
    let s = t.samples()[0];
    let f = |text: &str| text.parse::<f32>().unwrap();
    assert_eq!(s[0], f("-0.1941973505496104"));
    assert_eq!(s[AZ], f("9.62311360722984"));
    assert_eq!(s[GX], f("-0.0050359424049568"));
    assert_eq!(t.stamps_ns()[1], 10_000_000);
    assert_eq!(t.meta().name, "ASPHALT/imu_00");
}

#[test]
fn load_any_detects_the_borealtc_layout() {
    let path = root().join("SANDY_LOAM/imu_00.csv");
    let a = Trial::load_any(&path).unwrap();
    let b = Trial::load_borealtc(&path).unwrap();
    assert_eq!(a, b);
    let header = std::fs::read_to_string(&path).unwrap();
    let first = header.lines().next().unwrap();
    assert_eq!(Layout::detect(first.split(',')), Some(Layout::BorealTc));
}
