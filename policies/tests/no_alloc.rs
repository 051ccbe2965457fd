//! Zero heap allocations per tick, counted: a counting global allocator wraps the system one,
//! and every per-tick call of the policies (sample guard, residual scorer, tilt guard, policy
//! step, deadline check, reset, and their error paths) runs with the counter armed.

use tipguard_lstm_kernel::testing::{CountingAllocator, counted};
use tipguard_policies::*;
use tipguard_wire::{AXES, ImuSample, Level};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const PERIOD_NS: u64 = 10_000_000;

#[test]
fn the_policies_tick_does_not_allocate() {
    // Everything is built (and allocates) here, before the loop.
    // A latching stale stop, so the reset path runs too (the default stale stop is
    // protective and clears by itself).
    let mut config = PolicyConfig::default();
    config.sample_guard.stale_latches = true;
    let shape = ForecastShape::PAPER;
    let mut guard = SampleGuard::new(&config.sample_guard);
    let mut scorer = ResidualScorer::from_config(&config.detector, shape.output_len).unwrap();
    let mut tilt = TiltGuard::new(&config.tilt);
    let mut policy = Policy::new(&config, shape).unwrap();
    let mut forecast = vec![0.0f32; shape.output_len * AXES];
    let short_forecast = vec![0.0f32; 3];

    let (total, allocations) = counted(|| {
        let mut decisions = 0u64;
        for seq in 0..5_000u64 {
            let wobble = (seq % 11) as f32 * 1.0e-3;
            let mut raw = ImuSample {
                seq,
                stamp_ns: seq * PERIOD_NS,
                values: [
                    wobble,
                    -wobble,
                    9.81 + wobble,
                    wobble,
                    0.5 * wobble,
                    -wobble,
                ],
            };
            // Exercise every path: a gap, NaNs, a duplicate, a loud forecast, a stale spell,
            // refused and accepted resets, and a forecast of the wrong length.
            if (1000..1003).contains(&seq) {
                raw.values[1] = f32::NAN;
            }
            if seq == 2000 {
                raw.seq += 5;
            }
            if seq == 3000 {
                raw.stamp_ns -= PERIOD_NS;
            }
            let verdict = guard.check(&raw, raw.stamp_ns);
            if verdict.reset_window {
                scorer.reset();
                tilt.reset();
            }
            let (mut residual, mut reading) = (None, None);
            if verdict.accepted {
                let mut x = raw.values;
                x[2] -= 9.81;
                let loud = (4000..4010).contains(&seq);
                for (i, value) in forecast.iter_mut().enumerate() {
                    *value = if loud { 2.0 } else { x[i % AXES] };
                }
                residual = scorer.push(raw.seq, &x, Some(&forecast)).unwrap();
                assert!(scorer.push(raw.seq, &x, Some(&short_forecast)).is_err());
                reading = Some(tilt.update(raw.stamp_ns, raw.accel_mps2(), raw.gyro_radps()));
            }
            let decision = policy.step(&PolicyInput {
                now_ns: raw.stamp_ns,
                seq: raw.seq,
                verdict,
                residual,
                tilt: reading,
                stability: None,
                motion: None,
                overruns: u32::from(seq % 100 == 0),
            });
            if seq % 500 == 0 {
                let late = policy.check_deadline(raw.stamp_ns + 80_000_000);
                assert_eq!(late.level, Level::EmergencyStop);
                assert!(policy.reset(raw.stamp_ns + 80_000_000).is_err());
                assert!(policy.reset(raw.stamp_ns + 1).is_ok());
            }
            if decision.level == Level::EmergencyStop {
                decisions += 1;
                let _ = policy.reset(raw.stamp_ns);
            }
        }
        decisions
    });
    assert_eq!(allocations, 0, "allocations in the tick loop");
    assert!(total > 0, "the loop reached EmergencyStop at least once");
}

#[test]
fn the_counter_sees_an_allocation() {
    // Guards the test above against passing vacuously.
    let (v, n) = counted(|| vec![1u8; 64]);
    assert_eq!(v.len(), 64);
    assert!(n >= 1);
    let (_, n) = counted(|| PolicyConfig::default().to_toml_string());
    assert!(n >= 1);
}
