//! The baseline detectors on hand-made inputs.

use tipguard_evaluate::{
    Detector, DetectorInput, ErrorKind, FixedThresholds, Telemanom, TiltLimit, dynamic_threshold,
};
use tipguard_policies::{Residual, TiltReading};
use tipguard_wire::Level;

const MS: u64 = 1_000_000;

fn tilt(roll_deg: f32, pitch_deg: f32) -> TiltReading {
    TiltReading {
        roll_rad: roll_deg.to_radians(),
        pitch_rad: pitch_deg.to_radians(),
        margin_rad: 0.5,
        margin_rate_radps: 0.0,
        level: Level::Nominal,
    }
}

fn residual(mse: f32, mae: f32) -> Residual {
    Residual {
        issued_seq: 0,
        completed_seq: 5,
        mse: [mse; 6],
        mae: [mae; 6],
        mse_ratio: [0.0; 6],
        mae_ratio: [0.0; 6],
    }
}

fn run_tilt(d: &mut TiltLimit, angles: &[(u64, f32)]) -> Vec<Level> {
    angles
        .iter()
        .map(|&(t_ms, roll)| {
            let reading = tilt(roll, 0.0);
            d.step(&DetectorInput {
                stamp_ns: t_ms * MS,
                residual: None,
                tilt: Some(&reading),
            })
        })
        .collect()
}

#[test]
fn the_px4_style_limit_needs_the_angle_held_for_300_ms_then_latches() {
    use Level::{EmergencyStop as E, Nominal as O};
    let mut d = TiltLimit::px4(30f32.to_radians());
    // Over at 100 ms, back under at 300 ms (200 ms held): no stop. Over again from 400 ms:
    // 300 ms later, at 700 ms, the stop latches and stays after the angle recovers.
    let angles = [
        (0, 10.0),
        (100, 31.0),
        (200, 35.0),
        (300, 20.0),
        (400, 31.0),
        (500, 32.0),
        (600, 33.0),
        (700, 34.0),
        (800, 5.0),
    ];
    assert_eq!(run_tilt(&mut d, &angles), [O, O, O, O, O, O, O, E, E]);
}

#[test]
fn the_ardurover_style_limit_stops_at_once_on_roll_or_pitch() {
    let mut d = TiltLimit::ardurover(30f32.to_radians());
    let reading = tilt(0.0, -31.0);
    let level = d.step(&DetectorInput {
        stamp_ns: 0,
        residual: None,
        tilt: Some(&reading),
    });
    assert_eq!(level, Level::EmergencyStop);
}

#[test]
fn the_paper_thresholds_flag_while_any_axis_is_over_and_release_after() {
    let mut d = FixedThresholds::paper(ErrorKind::Mse);
    let step = |d: &mut FixedThresholds, r: Option<&Residual>| {
        d.step(&DetectorInput {
            stamp_ns: 0,
            residual: r,
            tilt: None,
        })
    };
    assert_eq!(step(&mut d, Some(&residual(0.01, 0.1))), Level::Nominal);
    // 0.03 is over gyro x's 0.02 only.
    let mut r = residual(0.01, 0.1);
    r.mse[3] = 0.03;
    assert_eq!(step(&mut d, Some(&r)), Level::EmergencyStop);
    // Held until the next completed forecast.
    assert_eq!(step(&mut d, None), Level::EmergencyStop);
    assert_eq!(step(&mut d, Some(&residual(0.01, 0.1))), Level::Nominal);
    // A NaN error is over.
    assert_eq!(
        step(&mut d, Some(&residual(f32::NAN, 0.1))),
        Level::EmergencyStop
    );
    let mut mae = FixedThresholds::paper(ErrorKind::Mae);
    assert_eq!(step(&mut mae, Some(&residual(1.0, 0.24))), Level::Nominal);
    assert_eq!(
        step(&mut mae, Some(&residual(0.0, 0.26))),
        Level::EmergencyStop
    );
}

#[test]
fn the_dynamic_threshold_separates_a_burst_from_steady_noise() {
    // Steady errors around 0.1 with a small ripple, then a burst of 1.0: the chosen epsilon
    // lies between the ripple and the burst.
    let mut errors: Vec<f32> = (0..500)
        .map(|i| 0.1 + 0.01 * ((i % 7) as f32 - 3.0))
        .collect();
    errors.extend([1.0; 5]);
    errors.extend((0..100).map(|i| 0.1 + 0.01 * ((i % 5) as f32 - 2.0)));
    let epsilon = dynamic_threshold(&errors);
    assert!(epsilon > 0.13 && epsilon < 1.0, "{epsilon}");
    // Too little history: no threshold yet.
    assert_eq!(dynamic_threshold(&errors[..5]), f32::INFINITY);
}

#[test]
fn telemanom_stays_quiet_on_steady_errors_and_stops_on_a_burst() {
    let mut d = Telemanom::with(0.5, 400, 50);
    let mut levels = Vec::new();
    for i in 0..600u64 {
        let e = if (500..520).contains(&i) {
            2.0
        } else {
            0.1 + 0.01 * ((i % 7) as f32 - 3.0)
        };
        let r = residual(e * e, e);
        levels.push(d.step(&DetectorInput {
            stamp_ns: i * 10 * MS,
            residual: Some(&r),
            tilt: None,
        }));
    }
    assert!(
        levels[..500].iter().all(|&l| l == Level::Nominal),
        "false alarm before the burst"
    );
    assert!(
        levels[500..530].contains(&Level::EmergencyStop),
        "the burst was missed"
    );
}

/// Telemanom's threshold written as the paper states it, one pass per candidate.
fn dynamic_threshold_direct(errors: &[f32]) -> f32 {
    let stats = |v: &[f64]| {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        (
            m,
            (v.iter().map(|x| x * x).sum::<f64>() / n - m * m)
                .max(0.0)
                .sqrt(),
        )
    };
    let e: Vec<f64> = errors.iter().map(|&x| x as f64).collect();
    let (mean, std) = stats(&e);
    let mut best = (f64::NEG_INFINITY, mean + 2.5 * std);
    for z in Telemanom::Z_CANDIDATES {
        let eps = mean + z as f64 * std;
        let below: Vec<f64> = e.iter().copied().filter(|&x| x < eps).collect();
        let above = e.len() - below.len();
        if above == 0 {
            continue;
        }
        let (mb, sb) = if below.is_empty() {
            (0.0, 0.0)
        } else {
            stats(&below)
        };
        let seqs = (0..e.len())
            .filter(|&i| e[i] >= eps && (i == 0 || e[i - 1] < eps))
            .count();
        let score = ((mean - mb) / mean + (std - sb) / std) / (above + seqs * seqs) as f64;
        if score > best.0 {
            best = (score, eps);
        }
    }
    best.1 as f32
}

#[test]
fn the_one_pass_threshold_equals_the_direct_form() {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    for case in 0..200 {
        let n = 20 + case * 7;
        let errors: Vec<f32> = (0..n)
            .map(|i| {
                let base = 0.1 + 0.05 * next();
                if (i / 13) % 9 == 0 && case % 3 != 0 {
                    base + 2.0 * next()
                } else {
                    base
                }
            })
            .collect();
        let (fast, direct) = (
            dynamic_threshold(&errors),
            dynamic_threshold_direct(&errors),
        );
        assert!(
            (fast - direct).abs() <= 1e-5 * direct.abs().max(1.0),
            "case {case}: {fast} vs {direct}"
        );
    }
}
