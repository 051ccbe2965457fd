//! When can a stop still keep a dynamic tip-over upright, and when can the IMU first tell it
//! from its normal-driving twin? For each tip-over run of the closed loop's training set
//! (`closed_loop_train_dataset`), this prints:
//!
//! - the first sample at which its IMU differs from the twin's (same family, same seed, the
//!   hazard at its twin's harmless size): no causal detector can treat the two runs
//!   differently before it;
//! - which latched stops keep it upright: a governor that commands 0 from time T on, for T on
//!   a 0.1 s grid over the 4 s before the tip-over, through the profile's stopping model (actuation delay,
//!   braking), the same rover as `tipguard evaluate --closed-loop`.
//!
//! If every saving stop comes before the IMU differs clearly, a detector that prevents this
//! tip-over must stop its twin too.
//!
//! `cargo run --release -p tipguard-rover-sim --example stop_window [-- FAMILY...]`

use tipguard_profile::RoverProfile;

use tipguard_rover_sim::{
    DatasetEntry, StepAt, Variant, closed_loop_train_dataset, dynamic_variant, events, scenario,
    simulate, simulate_closed_loop,
};

/// A difference on one axis larger than this is clear (m/s^2 or rad/s).
const CLEAR: f32 = 0.2;
/// How long before the open-loop tip-over the scan of stop times starts, s.
const SCAN_S: f64 = 4.0;

type Error = Box<dyn std::error::Error + Send + Sync>;

fn main() -> Result<(), Error> {
    let families: Vec<String> = std::env::args().skip(1).collect();
    let stopping = RoverProfile::asguard().stopping;
    let entries: Vec<DatasetEntry> = closed_loop_train_dataset()
        .into_iter()
        .filter(|e| match dynamic_variant(&e.scenario.name) {
            Some((family, Variant::TipOver)) => {
                families.is_empty() || families.iter().any(|f| f == family)
            }
            _ => false,
        })
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let lines = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(e) = entries.get(k) else { break };
                    let line = window(e, &stopping);
                    lines
                        .lock()
                        .expect("no thread panics holding it")
                        .push((k, line));
                }
            });
        }
    });
    let mut lines = lines.into_inner().expect("no thread panicked holding it");
    lines.sort_by_key(|(k, _)| *k);
    for (_, line) in lines {
        println!("{}", line?);
    }
    Ok(())
}

fn window(e: &DatasetEntry, stopping: &tipguard_profile::StoppingModel) -> Result<String, Error> {
    let (family, _) = dynamic_variant(&e.scenario.name).ok_or("not a dynamic scenario")?;
    let mut twin_scenario = scenario(family).ok_or("a family without a twin")?;
    // The twin on the entry's own terrain variant: only the hazard's size differs.
    twin_scenario.terrain.bumps = e.scenario.terrain.bumps;
    twin_scenario.terrain.random_rocks = e.scenario.terrain.random_rocks;
    let twin = simulate(&twin_scenario, e.seed)?;
    let open = simulate(&e.scenario, e.seed)?;
    let s = |ns: u64| ns as f64 * 1e-9;
    // The first sample that differs at all, and the first that differs clearly: by more than
    // CLEAR on some axis (m/s^2 or rad/s; the simulated IMU's noise is about a tenth of it).
    let differ = |by: f32| {
        open.samples()
            .iter()
            .zip(twin.samples())
            .position(|(a, b)| a.iter().zip(b).any(|(x, y)| (x - y).abs() > by))
            .map(|i| s(open.stamps_ns()[i]))
    };
    let first_diff = differ(0.0);
    let clear_diff = differ(CLEAR);
    let ev = events(&open);
    let Some(tipped) = ev.tipped.map(|o| s(o.stamp_ns)) else {
        return Ok(format!(
            "{} s{}: does not tip open loop",
            e.scenario.name, e.seed
        ));
    };
    let pnr = ev.point_of_no_return.map(|o| s(o.stamp_ns));
    let onset = ev.risk_onsets.first().map(|o| s(o.stamp_ns));
    let mut saving = Vec::new();
    // Latched stops from SCAN_S before the tip-over; earlier ones are not tried.
    let mut t = (tipped - SCAN_S).max(0.5);
    while t < tipped {
        let mut g = StepAt::at_seconds(t, 0.0);
        let run = simulate_closed_loop(&e.scenario, e.seed, &mut g, stopping)?;
        if events(&run.trial).tipped.is_none() {
            saving.push(t);
        }
        t += 0.1;
    }
    let last_saving = saving.last().copied();
    let after_diff = match (clear_diff, last_saving) {
        (Some(d), Some(l)) => l >= d,
        _ => false,
    };
    Ok(format!(
        "{} s{}: IMU differs from the twin's from {} (clearly from {}); risk onset {}; point \
         of no return {}; tips at {tipped:.2} s open loop; latched stops from {:.1} s that keep \
         it up: {} (latest {}); a stop after the clear difference saves it: {}",
        e.scenario.name,
        e.seed,
        first_diff.map_or("never".into(), |d| format!("{d:.2} s")),
        clear_diff.map_or("never".into(), |d| format!("{d:.2} s")),
        onset.map_or("none".into(), |d| format!("{d:.2} s")),
        pnr.map_or("none".into(), |d| format!("{d:.2} s")),
        (tipped - SCAN_S).max(0.5),
        spans(&saving),
        last_saving.map_or("none".into(), |d| format!("{d:.1} s")),
        if after_diff { "yes" } else { "NO" },
    ))
}

/// "0.5-3.2, 4.0" for a sorted grid of times 0.1 s apart.
fn spans(ts: &[f64]) -> String {
    if ts.is_empty() {
        return "none".into();
    }
    let mut out = Vec::new();
    let mut start = ts[0];
    let mut prev = ts[0];
    for &t in &ts[1..] {
        if t - prev > 0.15 {
            out.push(format!("{start:.1}-{prev:.1}"));
            start = t;
        }
        prev = t;
    }
    out.push(format!("{start:.1}-{prev:.1}"));
    out.join(", ")
}
