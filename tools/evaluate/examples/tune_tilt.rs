//! Measures the tilt guard's margins and look-ahead on real tick traces: every candidate
//! `[tilt]` setting re-runs the tilt guard over the samples the shipped tick accepted and
//! replays the whole policy (learned detector included, as shipped) on the recorded inputs,
//! giving false alarms per hour of normal driving per level and the EmergencyStop's
//! detections and lead times on the risk episodes.
//!
//! ```text
//! cargo run --release -p tipguard-evaluate --example tune_tilt -- MODEL.json POLICY.toml DIR...
//! ```
//!
//! DIR: folders of trials (a dataset split). Tune on the training split; report the
//! held-out split with `tipguard evaluate`.

use tipguard_evaluate::{replay_policy, retilt};
use tipguard_policies::{FusionConfig, TiltConfig};
use tipguard_wire::Level;
mod common;
use common::Setup;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let setup = Setup::from_args("tune_tilt")?;
    let base = &setup.base;
    println!(
        "{} trials; the shipped policy with each [tilt] and [fusion] setting (learned detector as configured)",
        setup.trials.len()
    );
    println!(
        "{:>6} {:>5} {:>5} {:>5} {:>9} {:>9} | {:>7} {:>7} {:>7} | {:>6} {:>7} {:>6} | {:>6}",
        "look",
        "W",
        "SD",
        "ES",
        "stop tilt",
        "agree",
        "FA/h W",
        "FA/h SD",
        "FA/h ES",
        "stops",
        "median",
        "min",
        "SD med"
    );
    let levels = [Level::Nominal, Level::Warning, Level::SlowDown];
    for (lookahead_ms, rate_time_constant_ms) in [(0.0, 300.0), (250.0, 600.0)] {
        for warning_margin_deg in [20.0, 15.0] {
            for (slow_down_margin_deg, emergency_stop_margin_deg) in [
                (14.0, 8.0),
                (12.0, 8.0),
                (12.0, 10.0),
                (11.0, 10.0),
                (13.0, 11.0),
            ] {
                for needs_tilt in levels {
                    for agreement in levels {
                        let mut cfg = base.clone();
                        cfg.tilt = TiltConfig {
                            lookahead_ms,
                            rate_time_constant_ms,
                            warning_margin_deg,
                            slow_down_margin_deg,
                            emergency_stop_margin_deg,
                            ..base.tilt.clone()
                        };
                        cfg.fusion = FusionConfig {
                            learned_stop_needs_tilt: needs_tilt,
                            agreement_stop_level: agreement,
                        };
                        let s = setup.summarise(|trial, trace| {
                            let inputs = retilt(&cfg.tilt, trial, &trace.inputs);
                            Ok(replay_policy(&cfg, trace.shape, &inputs)?)
                        })?;
                        let [w, sd, es] = [&s.levels[0], &s.levels[1], &s.levels[2]];
                        let f = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.2}"));
                        println!(
                            "{:>6} {:>5} {:>5} {:>5} {:>9} {:>9} | {:>7.1} {:>7.1} {:>7.1} | {:>3}/{:<2} {:>7} {:>6} | {:>6}",
                            lookahead_ms,
                            warning_margin_deg,
                            slow_down_margin_deg,
                            emergency_stop_margin_deg,
                            needs_tilt.name(),
                            agreement.name(),
                            w.false_alarms_per_hour,
                            sd.false_alarms_per_hour,
                            es.false_alarms_per_hour,
                            es.detected,
                            s.risk_episodes,
                            f(es.median_lead_s),
                            f(es.min_lead_s),
                            f(sd.median_lead_s),
                        );
                    }
                }
            }
        }
    }
    Ok(())
}
