//! Simulates scenarios and prints what happened: duration, speed of simulation, IMU
//! statistics, margin and slip extremes, events.
//!
//! `cargo run --release -p tipguard-rover-sim --example summary -- SCENARIO [SEED] [OUT.csv]`

use std::time::Instant;

use tipguard_rover_sim::{Drive, Scenario, Segment, Start, TerrainSpec, events, simulate};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(String::as_str).unwrap_or("flat");
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let scenario = tipguard_rover_sim::scenario(name).unwrap_or_else(|| {
        eprintln!("unknown scenario {name}; using a flat drive");
        Scenario::new(
            "flat_test",
            "flat",
            TerrainSpec::flat(20.0),
            Start {
                at_m: [-5.0, 0.0],
                heading_rad: 0.0,
            },
            Drive::Script(vec![Segment {
                duration_s: 20.0,
                speed_mps: 0.3,
                yaw_rate_radps: 0.0,
            }]),
            20.0,
        )
    });
    let t0 = Instant::now();
    let trial = simulate(&scenario, seed).expect("simulate");
    let wall = t0.elapsed().as_secs_f64();
    let sim_s = trial.duration_ns() as f64 * 1e-9;
    println!(
        "{}: {} samples, {:.1} s simulated in {:.2} s wall ({:.0}x real time)",
        trial.meta().name,
        trial.len(),
        sim_s,
        wall,
        sim_s / wall
    );
    let n = trial.len() as f64;
    for k in 0..6 {
        let xs: Vec<f64> = trial.samples().iter().map(|s| f64::from(s[k])).collect();
        let mean = xs.iter().sum::<f64>() / n;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        let max = xs.iter().fold(f64::MIN, |a, &b| a.max(b));
        let min = xs.iter().fold(f64::MAX, |a, &b| a.min(b));
        println!(
            "  {}: mean {mean:8.3} sd {sd:7.3} min {min:8.3} max {max:8.3}",
            tipguard_trials::IMU_AXIS_NAMES[k]
        );
    }
    let truth = trial.truth().unwrap();
    let mmin = truth
        .iter()
        .map(|g| g.stability_margin_rad)
        .fold(f32::MAX, f32::min);
    let mmax = truth
        .iter()
        .map(|g| g.stability_margin_rad)
        .fold(f32::MIN, f32::max);
    let smax = truth.iter().map(|g| g.slip_ratio).fold(f32::MIN, f32::max);
    let rmax = truth.iter().map(|g| g.roll_rad.abs()).fold(0.0, f32::max);
    let pmin = truth.iter().map(|g| g.pitch_rad).fold(f32::MAX, f32::min);
    let pmax = truth.iter().map(|g| g.pitch_rad).fold(f32::MIN, f32::max);
    println!(
        "  margin {:.1}..{:.1} deg, |roll| max {:.1} deg, pitch {:.1}..{:.1} deg, slip max {smax:.2}",
        mmin.to_degrees(),
        mmax.to_degrees(),
        rmax.to_degrees(),
        pmin.to_degrees(),
        pmax.to_degrees()
    );
    let e = events(&trial);
    let s = |ns: u64| ns as f64 * 1e-9;
    println!(
        "  risk onsets {:?} s, PNR {:?} s, tipped {:?} s, slip intervals {:?}",
        e.risk_onsets
            .iter()
            .map(|o| s(o.stamp_ns))
            .collect::<Vec<_>>(),
        e.point_of_no_return.map(|o| s(o.stamp_ns)),
        e.tipped.map(|o| s(o.stamp_ns)),
        e.slip_intervals
            .iter()
            .map(|i| (s(i.start_ns), s(i.last_ns)))
            .collect::<Vec<_>>()
    );
    if let Some(out) = args.get(3) {
        trial.write(out).expect("write");
        let png = std::path::Path::new(out).with_extension("png");
        tipguard_rover_sim::plot_trial(&trial, &png, 1600, 1500).expect("plot");
        println!("  wrote {out} and {}", png.display());
    }
}
