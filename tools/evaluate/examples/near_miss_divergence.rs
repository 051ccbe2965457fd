//! Issue 31, the targets against each other: how long does a dynamic tip-over read like its
//! own near miss?
//!
//! The frozen stop window opens where a tip-over's IMU first differs clearly from its twin's
//! (the harmless variant of the family). But each family also has a near miss: the same
//! feature met on the same seed and terrain, a size smaller, whose margin dips and recovers.
//! Until a tip-over's IMU first differs clearly from its near miss's (the window's own
//! `CLEAR_DIFFERENCE`, sample by sample), no causal detector can stop the one and drive on
//! through the other: a stop before that moment stops both. So where that moment falls after
//! the tip-over's last saving stop, keeping the tip-over upright and sparing its near miss are
//! not both possible, for any source.
//!
//! For every dynamic tip-over of the closed loop's training set that tips without a
//! supervisor: its window (opening, saving ranges), the moment its IMU first differs from its
//! near miss's on the same seed, terrain variant and rover, and which comes first.
//!
//! `cargo run --release -p tipguard-evaluate --example near_miss_divergence -- [THREADS]`
//!
//! No held-out run is looked at: this chooses nothing.

use tipguard_evaluate::{first_clear_difference, parallel_map, stop_window};
use tipguard_profile::RoverProfile;
use tipguard_rover_sim::{DYNAMIC_FAMILIES, closed_loop_train_dataset, scenario, simulate};

fn main() {
    let threads: usize = std::env::args()
        .nth(1)
        .map_or(2, |t| t.parse().expect("THREADS is a number"));
    let profile = RoverProfile::asguard().stopping;
    let entries: Vec<_> = closed_loop_train_dataset()
        .into_iter()
        .filter(|e| {
            DYNAMIC_FAMILIES
                .iter()
                .any(|f| e.scenario.name == format!("tip_over_{f}"))
        })
        .collect();
    let rows = parallel_map(&entries, threads, |e| {
        let s = &e.scenario;
        let window = stop_window(e, &profile).expect("stop window");
        let family = s
            .family
            .as_deref()
            .expect("a dynamic tip-over has a family");
        let mut near = scenario(&format!("near_tip_over_{family}")).expect("its near miss");
        // The near miss on the run's own terrain variant and rover, as the window's twin.
        near.terrain.bumps = s.terrain.bumps;
        near.terrain.random_rocks = s.terrain.random_rocks;
        near.rover = s.rover.clone();
        near.imu = s.imu.clone();
        let near = simulate(&near, e.seed).expect("simulate the near miss");
        let own = simulate(s, e.seed).expect("simulate");
        let differs = first_clear_difference(&own, &near).map(|i| own.stamps_ns()[i] as f64 * 1e-9);
        (format!("{} seed {}", s.name, e.seed), window, differs)
    });
    let (mut tipping, mut separable, mut not_separable, mut unstoppable) = (0, 0, 0, 0);
    for (name, w, differs) in &rows {
        if !w.tips_unsupervised {
            continue;
        }
        tipping += 1;
        let last = w.saving_s.last().map(|r| f64::from(r[1]));
        let fmt = |t: Option<f64>| t.map_or("never".to_owned(), |t| format!("{t:.2} s"));
        let verdict = match (w.stoppable, last, differs) {
            (false, _, _) | (_, None, _) => {
                unstoppable += 1;
                "not stoppable"
            }
            (true, Some(last), Some(d)) if *d <= last => {
                separable += 1;
                "differs from its near miss in time"
            }
            _ => {
                not_separable += 1;
                "reads as its near miss through its last saving stop"
            }
        };
        println!(
            "{name}: window opens {}, saving {:?}, differs from its near miss {}, tips {}: {verdict}",
            fmt(w.opens_at_s.map(f64::from)),
            w.saving_s,
            fmt(*differs),
            fmt(w.tips_at_s.map(f64::from)),
        );
    }
    println!(
        "{tipping} dynamic tip-overs tip without a supervisor: {separable} differ from their near \
         miss by their last saving stop, {not_separable} do not, {unstoppable} are not stoppable"
    );
}
