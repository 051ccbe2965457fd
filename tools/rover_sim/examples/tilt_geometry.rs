//! Simulated tilt-table tests toward each side and what `tipguard geometry` measures in their
//! IMU recordings, beside the physics' own tip angles and the profile's formula.
//!
//! `cargo run --release -p tipguard-rover-sim --example tilt_geometry -- [PROFILE] [SEED]`

use tipguard_profile::measure::{TypedRover, fit_geometry, lift_angle};
use tipguard_profile::{RoverProfile, TipDirection};
use tipguard_rover_sim::{ImuConfig, tilt_test};

fn main() {
    let mut args = std::env::args().skip(1);
    let profile = match args.next() {
        Some(p) => RoverProfile::load(&p).unwrap_or_else(|e| panic!("{e}")),
        None => RoverProfile::asguard(),
    };
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(1);
    let cfg = &profile.rover;
    let imu = ImuConfig::default();
    let mount = tipguard_policies::ImuMount::from_rpy_deg(cfg.imu_rotation_rpy_deg.map(f64::from));
    let formula = cfg.tip_angles();
    let mut lifts = Vec::new();
    println!("side: formula / physics / measured (1 sigma), deg");
    for side in TipDirection::ALL {
        let test = tilt_test(cfg, &imu, side, seed).unwrap_or_else(|e| panic!("{e}"));
        let lift = lift_angle(
            side.name(),
            test.trial.stamps_ns(),
            test.trial.samples(),
            &mount,
            f64::from(imu.accel_turn_on_bias),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        println!(
            "{side}: {:.2} / {:.2} / {:.2} +- {:.2}",
            side.of(&formula).to_degrees(),
            test.true_tip_rad.to_degrees(),
            lift.angle_rad.to_degrees(),
            lift.sigma_rad.to_degrees(),
        );
        lifts.push(lift);
    }
    let fit = fit_geometry(&lifts, &TypedRover::of(&profile), "example".into())
        .unwrap_or_else(|e| panic!("{e}"));
    println!(
        "profile's masses: height {:.4} m, forward {:+.4} m, left {:+.4} m",
        cfg.com_height_m(),
        cfg.com_forward_m(),
        cfg.com_left_m()
    );
    let m = &fit.measured;
    println!(
        "measured: height {:.4} m, forward {:+.4} m, left {:+.4} m, uncertainty {} deg",
        m.com_height_m, m.com_forward_m, m.com_left_m, m.tip_angle_uncertainty_deg
    );
}
