//! Explores a dynamic family: simulates its tip-over file (`scenarios/tip_over_FAMILY.toml`)
//! at several severities and seeds and prints each outcome (tipped or not, the smallest
//! margin, the risk onsets and point of no return).
//!
//! `cargo run -p tipguard-rover-sim --example sweep -- FAMILY SPEED SEV[,SEV..] SEED[,SEED..]`

use tipguard_rover_sim::{Drive, Scenario, events, scenario, simulate};

/// The family's scenario at `severity` and `speed_mps`: its feature's size set in the
/// tip-over's file (what each family's severity means is in its files' descriptions).
fn at_severity(family: &str, severity: f32, speed_mps: f32) -> Scenario {
    let mut s = scenario(&format!("tip_over_{family}")).expect("a dynamic family");
    let t = &mut s.terrain;
    match family {
        "boulder_cross_slope" | "rock_strike_descent" => t.rocks[0].protrusion_m = severity,
        "crater_rim_drop" => t.craters[0].depth_m = severity,
        // Ramps add their gradients: the second turns the 15 degree rise into the descent.
        "ridge_crest" => {
            t.ramps[1].angle_deg = -(15f32.to_radians().tan() + severity.to_radians().tan())
                .atan()
                .to_degrees()
        }
        "slip_cross_slope" if severity == 0.0 => t.rocks.clear(),
        "slip_cross_slope" => t.rocks.iter_mut().for_each(|r| r.protrusion_m = severity),
        other => panic!("no severity for family {other}"),
    }
    if let Drive::Script(segments) = &mut s.drive {
        segments.iter_mut().for_each(|g| g.speed_mps = speed_mps);
    }
    s
}

fn list<T: std::str::FromStr>(s: Option<&String>, what: &str) -> Vec<T> {
    s.map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
        .filter(|v: &Vec<T>| !v.is_empty())
        .unwrap_or_else(|| panic!("give {what}"))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let family = args.get(1).expect("give a family").clone();
    let speed: f32 = args
        .get(2)
        .and_then(|s| s.parse().ok())
        .expect("give a speed");
    let severities: Vec<f32> = list(args.get(3), "severities");
    let seeds: Vec<u64> = list(args.get(4), "seeds");
    let jobs: Vec<(f32, u64)> = severities
        .iter()
        .flat_map(|&v| seeds.iter().map(move |&s| (v, s)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&(sev, seed)) = jobs.get(k) else { break };
                    let scenario = at_severity(&family, sev, speed);
                    let trial = simulate(&scenario, seed).expect("simulate");
                    let truth = trial.truth().unwrap();
                    let (i_min, m_min) = truth
                        .iter()
                        .map(|g| g.stability_margin_rad)
                        .enumerate()
                        .fold((0, f32::MAX), |a, (i, m)| if m < a.1 { (i, m) } else { a });
                    let e = events(&trial);
                    let s = |ns: u64| ns as f64 * 1e-9;
                    let slip = truth.iter().map(|g| g.slip_ratio.abs()).fold(0.0, f32::max);
                    println!(
                        "{family} sev {sev} seed {seed}: tipped {:?} pnr {:?} min margin {:.1} deg at {:.2} s, onsets {:?}, slip max {slip:.2}",
                        e.tipped.map(|o| s(o.stamp_ns)),
                        e.point_of_no_return.map(|o| s(o.stamp_ns)),
                        m_min.to_degrees(),
                        i_min as f64 * 0.01,
                        e.risk_onsets.iter().map(|o| s(o.stamp_ns)).collect::<Vec<_>>(),
                    );
                }
            });
        }
    });
}
