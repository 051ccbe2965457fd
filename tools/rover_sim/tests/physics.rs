//! The simulator's behaviours that issue 3 asks for, each a test.
//!
//! Simulations here are short (a few seconds of wall time each in the dev profile).

use tipguard_profile::RoverConfig;

use tipguard_rover_sim::{
    Drive, SCENARIOS, Scenario, Segment, Start, TerrainSpec, TiltDirection, events, scenario,
    simulate, tilt_table_tip_angle,
};
use tipguard_trials::{AZ, GY, Label, Trial};

fn straight_on_flat(duration_s: f32, speed_mps: f32) -> Scenario {
    Scenario::new(
        "flat_straight",
        "straight drive on flat firm ground",
        TerrainSpec::flat(16.0),
        Start {
            at_m: [-5.0, 0.0],
            heading_rad: 0.0,
        },
        Drive::Script(vec![Segment {
            duration_s,
            speed_mps,
            yaw_rate_radps: 0.0,
        }]),
        duration_s,
    )
}

fn csv_bytes(t: &Trial) -> Vec<u8> {
    let mut v = Vec::new();
    t.write_csv(&mut v).unwrap();
    t.write_sidecar(&mut v).unwrap();
    v
}

#[test]
fn same_seed_gives_identical_bytes_and_another_seed_does_not() {
    let mut s = scenario("crater_rim").unwrap();
    s.duration_s = 4.0;
    let a = csv_bytes(&simulate(&s, 5).unwrap());
    let b = csv_bytes(&simulate(&s, 5).unwrap());
    assert!(a == b, "two runs with seed 5 differ");
    let c = csv_bytes(&simulate(&s, 6).unwrap());
    assert!(a != c, "seeds 5 and 6 gave the same trial");
}

/// DFT amplitudes of `x` (sampled at `rate_hz`) on a grid from `lo` to `hi` Hz in steps of
/// 0.01 Hz (finer than the 1/duration bins, which matters for short records).
fn spectrum(x: &[f32], rate_hz: f64, lo: f64, hi: f64) -> Vec<(f64, f64)> {
    let n = x.len();
    let mean = x.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64;
    let steps = ((hi - lo) / 0.01).round() as usize;
    (0..=steps)
        .map(|k| {
            let f = lo + k as f64 * 0.01;
            let w = std::f64::consts::TAU * f / rate_hz;
            let (mut re, mut im) = (0.0, 0.0);
            for (i, &v) in x.iter().enumerate() {
                let ph = w * i as f64;
                re += (f64::from(v) - mean) * ph.cos();
                im += (f64::from(v) - mean) * ph.sin();
            }
            (f, (re * re + im * im).sqrt())
        })
        .collect()
}

/// Frequency of the largest amplitude.
fn spectral_peak_hz(x: &[f32], rate_hz: f64, lo: f64, hi: f64) -> f64 {
    spectrum(x, rate_hz, lo, hi)
        .into_iter()
        .fold(
            (0.0, 0.0),
            |best, (f, a)| if a > best.1 { (f, a) } else { best },
        )
        .0
}

/// Fundamental of a periodic signal whose harmonics may be as strong as it (the spoke
/// landings at low speed): the lowest local maximum of at least half the largest amplitude.
fn fundamental_hz(x: &[f32], rate_hz: f64, lo: f64, hi: f64) -> f64 {
    let s = spectrum(x, rate_hz, lo, hi);
    let max = s.iter().map(|p| p.1).fold(0.0, f64::max);
    (1..s.len() - 1)
        .find(|&i| s[i].1 >= 0.5 * max && s[i].1 >= s[i - 1].1 && s[i].1 >= s[i + 1].1)
        .map_or(0.0, |i| s[i].0)
}

#[test]
fn flat_ground_undulation_peaks_at_spokes_times_wheel_revolutions() {
    let speed = 0.3;
    let trial = simulate(&straight_on_flat(12.0, speed), 1).unwrap();
    let cfg = RoverConfig::default();
    let wheel_rev_per_s = f64::from(speed / cfg.rolling_radius_m()) / std::f64::consts::TAU;
    let expected = f64::from(cfg.spokes) * wheel_rev_per_s;
    // Skip the first 2 s (starting up).
    for axis in [AZ, GY] {
        let x: Vec<f32> = trial.samples()[200..].iter().map(|s| s[axis]).collect();
        let peak = spectral_peak_hz(&x, 100.0, 0.3, 10.0);
        assert!(
            (peak / expected - 1.0).abs() < 0.10,
            "axis {axis}: peak {peak:.3} Hz, expected {expected:.3} Hz"
        );
    }
}

#[test]
fn the_gait_frequency_follows_the_speed_from_0_1_to_0_5_mps() {
    let trial = simulate(&scenario("flat_speed_sweep").unwrap(), 1).unwrap();
    let cfg = RoverConfig::default();
    // Segments of 12 s at 0.1 .. 0.5 m/s; skip the first 3 s of each (speeding up).
    for (k, speed) in [0.1f32, 0.3, 0.5].into_iter().enumerate() {
        let seg = [0usize, 2, 4][k];
        let (a, b) = (seg * 1200 + 300, (seg + 1) * 1200);
        let x: Vec<f32> = trial.samples()[a..b].iter().map(|s| s[GY]).collect();
        let expected =
            f64::from(cfg.spokes as f32 * speed / cfg.rolling_radius_m()) / std::f64::consts::TAU;
        let peak = fundamental_hz(&x, 100.0, 0.2, 3.0);
        assert!(
            (peak / expected - 1.0).abs() < 0.10,
            "{speed} m/s: fundamental {peak:.2} Hz, expected {expected:.2} Hz"
        );
    }
}

#[test]
fn rover_at_rest_on_flat_ground_reads_gravity_on_z() {
    let trial = simulate(&straight_on_flat(2.0, 0.0), 3).unwrap();
    let n = trial.len() as f32;
    let mean: Vec<f32> = (0..6)
        .map(|k| trial.samples().iter().map(|s| s[k]).sum::<f32>() / n)
        .collect();
    assert!((mean[AZ] - 9.80665).abs() < 0.1, "{mean:?}");
    for k in [0, 1, 3, 4, 5] {
        assert!(mean[k].abs() < 0.1, "axis {k}: {mean:?}");
    }
    assert!(trial.labels().unwrap().iter().all(|&l| l == Label::Normal));
    let margin = trial.truth().unwrap()[100].stability_margin_rad;
    let side = RoverConfig::default().static_tip_angle_side_rad();
    assert!((margin - side).abs() < 0.01, "{margin} vs {side}");
}

#[test]
fn tilt_table_tip_angles_match_the_static_formulas_within_10_percent() {
    let cfg = RoverConfig::default();
    for (dir, formula) in [
        (TiltDirection::Sideways, cfg.static_tip_angle_side_rad()),
        (TiltDirection::ForeAft, cfg.static_tip_angle_fore_aft_rad()),
    ] {
        let measured = tilt_table_tip_angle(&cfg, dir).expect("tips before 80 deg");
        assert!(
            (measured / formula - 1.0).abs() < 0.10,
            "{dir:?}: measured {:.1} deg, formula {:.1} deg",
            measured.to_degrees(),
            formula.to_degrees()
        );
    }
}

#[test]
fn near_tip_overs_have_a_risk_event_and_recover() {
    for name in ["near_tip_over_descent", "near_tip_over_rock_descent"] {
        let trial = simulate(&scenario(name).unwrap(), 1).unwrap();
        let e = events(&trial);
        assert!(!e.risk_onsets.is_empty(), "{name}: no risk onset");
        assert_eq!(e.point_of_no_return, None, "{name}");
        assert_eq!(e.tipped, None, "{name}");
        assert_eq!(
            trial.labels().unwrap().last(),
            Some(&Label::Normal),
            "{name}"
        );
    }
}

#[test]
fn tip_overs_have_risk_then_point_of_no_return_then_tipped() {
    for name in ["tip_over_cross_slope", "tip_over_rock_descent"] {
        let trial = simulate(&scenario(name).unwrap(), 1).unwrap();
        let e = events(&trial);
        let onset = e.risk_onsets.first().expect("risk onset").stamp_ns;
        let pnr = e.point_of_no_return.expect("point of no return").stamp_ns;
        let tipped = e.tipped.expect("tipped").stamp_ns;
        assert!(
            onset < pnr && pnr <= tipped,
            "{name}: {onset} {pnr} {tipped}"
        );
    }
}

#[test]
fn slip_scenario_slips_above_0_3_for_more_than_a_second() {
    let trial = simulate(&scenario("slip_loose_slope").unwrap(), 1).unwrap();
    let mut run = 0usize;
    let mut longest = 0usize;
    for g in trial.truth().unwrap() {
        run = if g.slip_ratio > 0.3 { run + 1 } else { 0 };
        longest = longest.max(run);
    }
    assert!(
        longest >= 100,
        "longest run of slip ratio > 0.3: {longest} samples"
    );
    assert!(!events(&trial).slip_intervals.is_empty());
}

#[test]
fn every_catalogue_name_resolves_to_its_own_scenario() {
    for &name in SCENARIOS {
        let s = scenario(name).unwrap_or_else(|| panic!("{name} missing"));
        assert_eq!(s.name, name);
        assert!(s.physics_hz >= 400 && s.physics_hz.is_multiple_of(s.imu.rate_hz));
    }
    assert!(scenario("no_such_scenario").is_none());
    let mut names = SCENARIOS.to_vec();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), SCENARIOS.len());
}

#[test]
fn a_simulated_trial_round_trips_through_its_files() {
    let mut s = scenario("flat").unwrap();
    s.duration_s = 2.0;
    let trial = simulate(&s, 9).unwrap();
    let dir = std::env::temp_dir().join(format!("tipguard-rover-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("flat_s9.csv");
    trial.write(&path).unwrap();
    let back = Trial::load(&path).unwrap();
    assert_eq!(back, trial);
    assert_eq!(back.meta().scenario.as_deref(), Some("flat"));
    assert_eq!(back.meta().seed, Some(9));
    let rover = back.meta().rover.as_ref().unwrap();
    assert_eq!(rover["wheel_radius_m"], serde_json::json!(0.2));
    assert!(rover["derived_static_tip_angle_side_rad"].as_f64().unwrap() > 0.69);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_trial_picture_is_a_png() {
    let mut s = scenario("slip_loose_slope").unwrap();
    s.duration_s = 3.0;
    let trial = simulate(&s, 2).unwrap();
    let dir = std::env::temp_dir().join(format!("tipguard-rover-sim-png-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("slip.png");
    tipguard_rover_sim::plot_trial(&trial, &png, 800, 700).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let csv = tipguard_rover_sim::write_trial_files(&trial, &dir.join("out"), true).unwrap();
    assert_eq!(csv, dir.join("out/slip_loose_slope_s2.csv"));
    assert!(csv.with_extension("json").exists() && csv.with_extension("png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Frame conventions (REP 103 body frame, specific force): a rover parked nose-up on a
/// 20 degree slope reads +g sin 20 on ax and has pitch -20 deg (nose down positive); parked
/// across it with its left side downhill, it reads -g sin 20 on ay and has roll -20 deg.
#[test]
fn parked_on_a_slope_the_signs_follow_rep_103() {
    let angle = 20.0f32;
    let mut terrain = TerrainSpec::flat(16.0);
    terrain.ramps.push(tipguard_rover_sim::Ramp {
        angle_deg: angle,
        azimuth_rad: 0.0,
        start_m: -6.0,
        length_m: 12.0,
    });
    let g = 9.80665f32;
    let s = angle.to_radians().sin();
    for (heading_deg, axis, expected_f, check) in
        [(0.0f32, 0usize, g * s, "pitch"), (90.0, 1, -g * s, "roll")]
    {
        let mut sc = Scenario::new(
            "parked",
            "parked on a slope",
            terrain.clone(),
            Start {
                at_m: [0.0, 0.0],
                heading_rad: heading_deg.to_radians(),
            },
            Drive::Script(vec![]),
            2.0,
        );
        sc.start_jitter.position_m = 0.0;
        sc.start_jitter.heading_deg = 0.0;
        let trial = simulate(&sc, 1).unwrap();
        let n = trial.len() as f32;
        let mean_f = trial.samples().iter().map(|v| v[axis]).sum::<f32>() / n;
        assert!(
            (mean_f - expected_f).abs() < 0.2,
            "{check}: f = {mean_f}, expected {expected_f}"
        );
        let truth = trial.truth().unwrap()[150];
        let angle_rad = if check == "pitch" {
            truth.pitch_rad
        } else {
            truth.roll_rad
        };
        assert!(
            (angle_rad.to_degrees() + angle).abs() < 1.0,
            "{check} = {} deg",
            angle_rad.to_degrees()
        );
    }
}
