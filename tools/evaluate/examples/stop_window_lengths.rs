//! Issue 31: how much time the frozen stop window leaves a detector on the runs that tip
//! without a supervisor, on the closed loop's training split only (nothing held out is looked
//! at). For each such run: when the window opens (the IMU first differs clearly from its
//! twin's, or the risk onset of a catalogue scenario), the saving ranges of a latched stop,
//! and when it tips open loop. The time a detector has is from the opening to the last saving
//! stop; whatever it needs to see, debounce and command must fit in it.
//!
//! `cargo run --release -p tipguard-evaluate --example stop_window_lengths -- [THREADS]`

use tipguard_evaluate::{parallel_map, stop_window};
use tipguard_profile::RoverProfile;
use tipguard_rover_sim::closed_loop_train_dataset;

fn main() {
    let threads = std::env::args()
        .nth(1)
        .and_then(|t| t.parse().ok())
        .unwrap_or(2);
    let start = std::time::Instant::now();
    let stopping = RoverProfile::asguard().stopping;
    let entries = closed_loop_train_dataset();
    let windows = parallel_map(&entries, threads, |e| {
        stop_window(e, &stopping).expect("stop window")
    });
    println!(
        "| run | family | opens | first saving stop | last saving stop | tips | time a detector has (s) | last saving stop before the tip (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    for w in windows.iter().filter(|w| w.tips_unsupervised) {
        let opens = w.opens_at_s.map(f64::from);
        let first = w.saving_s.first().map(|r| f64::from(r[0]));
        let last = w.saving_s.last().map(|r| f64::from(r[1]));
        let tips = w.tips_at_s.map(f64::from);
        let has = opens.zip(last).map(|(o, l)| l - o);
        let spare = last.zip(tips).map(|(l, t)| t - l);
        let f = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.2}"));
        println!(
            "| {}_s{} | {} | {} | {} | {} | {} | {} | {} |",
            w.scenario,
            w.seed,
            w.family.as_deref().unwrap_or("catalogue"),
            f(opens),
            f(first),
            f(last),
            f(tips),
            f(has),
            f(spare)
        );
        rows.push((w.family.clone(), has));
    }
    let mut families: Vec<Option<String>> = rows.iter().map(|r| r.0.clone()).collect();
    families.sort();
    families.dedup();
    println!("\n| family | runs | time a detector has, median (min to max) s |");
    println!("|---|---|---|");
    for fam in families {
        let mut t: Vec<f64> = rows
            .iter()
            .filter(|r| r.0 == fam)
            .filter_map(|r| r.1)
            .collect();
        t.sort_by(f64::total_cmp);
        let n = rows.iter().filter(|r| r.0 == fam).count();
        let summary = if t.is_empty() {
            "never stoppable".to_owned()
        } else {
            format!(
                "{:.2} ({:.2} to {:.2}), {} stoppable",
                t[t.len() / 2],
                t[0],
                t[t.len() - 1],
                t.len()
            )
        };
        println!(
            "| {} | {n} | {summary} |",
            fam.as_deref().unwrap_or("catalogue")
        );
    }
    println!(
        "\n{} runs, {:.0} s",
        windows.len(),
        start.elapsed().as_secs_f64()
    );
}
