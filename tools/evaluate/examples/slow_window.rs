//! Issue 31 items 5 and 6: what a SlowDown alone could do for the runs that tip without a
//! supervisor, on the closed loop's training split only (nothing held out is looked at).
//!
//! Item 6 lets a new learned source raise Warnings and SlowDowns but not stop the rover
//! without a physical guard. A SlowDown on a near miss or a twin is no false stop; only plain
//! normal driving bounds it (at most 1 SlowDown an hour). So the question a learned SlowDown
//! source must answer first is whether slowing down saves anything, and from when.
//!
//! For each tipping run: its frozen stop window (`stop_window`: when it opens, the saving
//! ranges of a latched stop), then, on the same 0.1 s grid from the opening to the open-loop
//! tip-over, a governor that drives at full speed and from `t` on at `scale` of it, to the
//! end, never stopping (a SlowDown held: the most a SlowDown source can do, the ceiling of
//! any such source). The drive reaches a lower limit at the profile's braking deceleration
//! after its actuation delay, as every closed-loop run.
//!
//! `cargo run --release -p tipguard-evaluate --example slow_window -- [THREADS] [SCALE,..]`

use tipguard_evaluate::{StopWindow, parallel_map, stop_window, upright_from};
use tipguard_profile::RoverProfile;
use tipguard_rover_sim::closed_loop_train_dataset;

fn main() {
    let mut args = std::env::args().skip(1);
    let threads: usize = args
        .next()
        .map_or(2, |t| t.parse().expect("THREADS is a number"));
    let scales: Vec<f32> = args.next().map_or(vec![0.5, 0.25], |l| {
        l.split(',')
            .map(|s| s.parse().expect("SCALE,.. are numbers"))
            .collect()
    });
    let start = std::time::Instant::now();
    let stopping = RoverProfile::asguard().stopping;
    let entries = closed_loop_train_dataset();
    let windows: Vec<StopWindow> = parallel_map(&entries, threads, |e| {
        stop_window(e, &stopping).expect("stop window")
    });
    let tipping: Vec<usize> = (0..entries.len())
        .filter(|&i| windows[i].tips_unsupervised)
        .collect();
    println!(
        "{} training runs, {} tip without a supervisor; SlowDown held from t at {scales:?} \
         of the scenario's speed; {threads} threads",
        entries.len(),
        tipping.len()
    );
    // Per tipping run and scale: the grid times from the opening and whether each saves.
    let jobs: Vec<(usize, f32)> = tipping
        .iter()
        .flat_map(|&i| scales.iter().map(move |&s| (i, s)))
        .collect();
    let scans: Vec<Vec<(f64, bool)>> = parallel_map(&jobs, threads, |&(i, scale)| {
        windows[i]
            .grid_s()
            .into_iter()
            .map(|t| {
                let upright = upright_from(&entries[i], t, scale, &stopping).expect("closed loop");
                (t, upright)
            })
            .collect()
    });
    println!(
        "\n| run | family | opens | tips | latched stop saves | stoppable | {} |",
        scales
            .iter()
            .map(|s| format!("SlowDown to {s} saves from t in"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    println!("|---|---|---|---|---|---|{}", "---|".repeat(scales.len()));
    let ranges = |scan: &[(f64, bool)]| -> String {
        let mut out = Vec::new();
        let mut i = 0;
        while i < scan.len() {
            if !scan[i].1 {
                i += 1;
                continue;
            }
            let mut j = i;
            while j + 1 < scan.len() && scan[j + 1].1 {
                j += 1;
            }
            out.push(format!("{:.1}-{:.1}", scan[i].0, scan[j].0));
            i = j + 1;
        }
        if out.is_empty() {
            "none".into()
        } else {
            out.join(", ")
        }
    };
    // Counts per scale: saved by some SlowDown in the window; by one at the opening itself.
    let mut some = vec![0usize; scales.len()];
    let mut at_open = vec![0usize; scales.len()];
    let mut beyond_stop = vec![0usize; scales.len()];
    for (n, &i) in tipping.iter().enumerate() {
        let w = &windows[i];
        let f = |x: Option<f32>| x.map_or("-".into(), |v| format!("{v:.2}"));
        let stops = if w.saving_s.is_empty() {
            "none".to_owned()
        } else {
            w.saving_s
                .iter()
                .map(|r| format!("{:.2}-{:.2}", r[0], r[1]))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut cells = Vec::new();
        for (k, _) in scales.iter().enumerate() {
            let scan = &scans[n * scales.len() + k];
            if scan.iter().any(|s| s.1) {
                some[k] += 1;
                if !w.stoppable {
                    beyond_stop[k] += 1;
                }
            }
            if scan.first().is_some_and(|s| s.1) {
                at_open[k] += 1;
            }
            cells.push(ranges(scan));
        }
        println!(
            "| {}_s{} | {} | {} | {} | {} | {} | {} |",
            w.scenario,
            w.seed,
            w.family.as_deref().unwrap_or("catalogue"),
            f(w.opens_at_s),
            f(w.tips_at_s),
            stops,
            if w.stoppable { "yes" } else { "no" },
            cells.join(" | ")
        );
    }
    let stoppable = tipping.iter().filter(|&&i| windows[i].stoppable).count();
    println!(
        "\nof {} tipping runs, {stoppable} stoppable by a latched stop in the window",
        tipping.len()
    );
    for (k, s) in scales.iter().enumerate() {
        println!(
            "SlowDown to {s}: saved by one at some time in the window {} (of them not stoppable: \
             {}); by one at the window's opening {}",
            some[k], beyond_stop[k], at_open[k]
        );
    }
    println!("({:.0} s)", start.elapsed().as_secs_f64());
}
