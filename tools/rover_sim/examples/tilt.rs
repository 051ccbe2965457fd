//! Prints the tilt-table tip angles of the default rover beside the formulas.
//!
//! `cargo run --release -p tipguard-rover-sim --example tilt`

use tipguard_profile::RoverConfig;

use tipguard_rover_sim::{TiltDirection, tilt_table_tip_angle};

fn main() {
    let cfg = RoverConfig::default();
    println!(
        "h = {:.3} m, T = {:.2} m, wheelbase = {:.2} m",
        cfg.com_height_m(),
        cfg.track_m,
        cfg.wheelbase_m
    );
    for (dir, formula) in [
        (TiltDirection::Sideways, cfg.static_tip_angle_side_rad()),
        (TiltDirection::ForeAft, cfg.static_tip_angle_fore_aft_rad()),
    ] {
        let t = std::time::Instant::now();
        let measured = tilt_table_tip_angle(&cfg, dir);
        println!(
            "{dir:?}: formula {:.1} deg, tilt table {:?} deg ({:.2} s wall)",
            formula.to_degrees(),
            measured.map(f32::to_degrees),
            t.elapsed().as_secs_f64()
        );
    }
}
