//! Writes the default dataset and prints progress and a summary; until the `tipguard
//! simulate --dataset default` CLI exists, this is how to make it.
//!
//! `cargo run --release -p tipguard-rover-sim --example dataset -- OUT_DIR [THREADS]`

use std::time::Instant;

use tipguard_rover_sim::{default_dataset, write_dataset};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = std::path::PathBuf::from(args.get(1).map_or("dataset", String::as_str));
    let threads: usize = args
        .get(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let entries = default_dataset();
    let t0 = Instant::now();
    let manifest = write_dataset(&entries, &out, threads, |p| {
        eprintln!(
            "[{:2}/{}] {:>7} samples  {:5.1} s  {}",
            p.done,
            p.total,
            p.samples,
            t0.elapsed().as_secs_f64(),
            p.last
        );
    })
    .unwrap_or_else(|e| {
        eprintln!("error: {e}");
        std::process::exit(1)
    });
    let total: usize = manifest.iter().map(|m| m.samples).sum();
    let mut counts = [0usize; 4];
    for m in &manifest {
        for (c, k) in counts.iter_mut().zip(m.label_counts) {
            *c += k;
        }
    }
    println!(
        "{} trials, {total} samples in {:.1} s on {threads} threads; labels normal {} slip {} \
         tip_over_risk {} tipped_over {}; wrote {}",
        manifest.len(),
        t0.elapsed().as_secs_f64(),
        counts[0],
        counts[1],
        counts[2],
        counts[3],
        out.display()
    );
}
