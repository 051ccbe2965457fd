//! `tipguard geometry`'s measurement against the physics: simulated tilt-table tests of rovers
//! whose centre of mass is known, their IMU recordings measured as a rover team's would be.

use tipguard_policies::ImuMount;
use tipguard_profile::measure::{LiftAngle, TypedRover, fit_geometry, lift_angle};
use tipguard_profile::{RoverConfig, RoverProfile, TipDirection};
use tipguard_rover_sim::{ImuConfig, tilt_test};

/// The shipped AsguardIV-like rover with its chassis's centre of mass 4 cm ahead and 3 cm
/// right of the hubs' centre (3.0 and 2.25 cm for the whole rover), and the default one.
fn rovers() -> [RoverConfig; 2] {
    let offset = RoverConfig {
        chassis_com_offset_m: [0.04, -0.03],
        ..RoverProfile::asguard().rover
    };
    [offset, RoverProfile::asguard().rover]
}

#[test]
fn the_measured_tip_angles_are_the_physics_within_their_uncertainty_and_never_above_it() {
    let imu = ImuConfig::default();
    for (k, cfg) in rovers().iter().enumerate() {
        let mount = ImuMount::from_rpy_deg(cfg.imu_rotation_rpy_deg.map(f64::from));
        let seed = 1 + k as u64;
        let mut lifts = Vec::new();
        let mut truths = Vec::new();
        for side in TipDirection::ALL {
            let test = tilt_test(cfg, &imu, side, seed).unwrap();
            let lift = lift_angle(
                side.name(),
                test.trial.stamps_ns(),
                test.trial.samples(),
                &mount,
                f64::from(imu.accel_turn_on_bias),
            )
            .unwrap();
            let truth = f64::from(test.true_tip_rad);
            assert_eq!(lift.direction, side, "rover {k}");
            // Never claims more than the physics by more than its stated uncertainty (the unsafe
            // side), and at most 1 deg less (a rover that gives a little before it tips reads
            // early: safe, and bounded).
            let err_deg = (lift.angle_rad - truth).to_degrees();
            let two_sigma = 2.0 * lift.sigma_rad.to_degrees();
            assert!(
                err_deg <= two_sigma && err_deg > -1.0,
                "rover {k}, {side}: measured {:.2} +- {:.2} deg, physics {:.2} deg",
                lift.angle_rad.to_degrees(),
                lift.sigma_rad.to_degrees(),
                truth.to_degrees()
            );
            truths.push(LiftAngle {
                angle_rad: truth,
                ..lift.clone()
            });
            lifts.push(lift);
        }
        let track = f64::from(cfg.track_m);
        let base = f64::from(cfg.wheelbase_m);
        let typed = TypedRover {
            track_m: track,
            wheelbase_m: base,
            com_m: [f64::from(cfg.com_height_m()), 0.0, 0.0],
            imu_rotation_rpy_deg: [0.0; 3],
        };
        let fit = fit_geometry(&lifts, &typed, String::new()).unwrap();
        let physics = fit_geometry(&truths, &typed, String::new()).unwrap();
        let (m, p) = (&fit.measured, &physics.measured);
        // The centre of mass the physics' own tip angles imply, to within 1.5 cm high and
        // 1 cm off centre, and on the right side of the centre.
        assert!(
            (m.com_height_m - p.com_height_m).abs() < 0.015,
            "rover {k}: {m:?} {p:?}"
        );
        assert!(
            (m.com_forward_m - p.com_forward_m).abs() < 0.01,
            "rover {k}: {m:?} {p:?}"
        );
        assert!(
            (m.com_left_m - p.com_left_m).abs() < 0.01,
            "rover {k}: {m:?} {p:?}"
        );
        if k == 0 {
            assert!(m.com_forward_m > 0.015 && m.com_left_m < -0.01, "{m:?}");
        }
        // What the guard judges by is below where the rover truly tips, on every side.
        let judged = m
            .tip_angles(track, base)
            .less(m.tip_angle_uncertainty_deg.to_radians());
        for t in &truths {
            assert!(
                t.direction.of(&judged) < t.angle_rad,
                "rover {k}, {}: judged {:.2} deg, tips at {:.2} deg",
                t.direction,
                t.direction.of(&judged).to_degrees(),
                t.angle_rad.to_degrees()
            );
        }
    }
}
