//! Evaluation throughput: 250,000 samples (the paper's dataset size) through every detector,
//! trials in parallel on 2 threads: `cargo bench -p tipguard-evaluate`.
//!
//! The trials are synthetic (level driving with noise, ten of 25,000 samples); the work per
//! sample does not depend on the signal: one supervisor tick (sample guard, one forecast of
//! the paper-sized model, residual, tilt guard, policy), two more policies replayed on its
//! inputs (tilt guard alone, learned detector alone), five baselines, the forecast R^2
//! accumulation and the scoring. The single-thread run is the baseline beside it.

use criterion::{Criterion, criterion_group, criterion_main};
use tipguard_evaluate::{ScoringConfig, evaluate};
use tipguard_policies::PolicyConfig;
use tipguard_trials::{Trial, TrialMeta};

fn trials() -> Vec<Trial> {
    (0..10)
        .map(|k| {
            let n = 25_000;
            let noise = |i: usize, a: usize| {
                (((i + k * 31) * 7919 + a * 104_729) % 997) as f32 / 997.0 - 0.5
            };
            let stamps = (0..n as u64).map(|i| i * 10_000_000).collect();
            let samples = (0..n)
                .map(|i| {
                    std::array::from_fn(|a| if a == 2 { 9.81 } else { 0.0 } + noise(i, a) * 0.2)
                })
                .collect();
            Trial::new(
                TrialMeta::named(format!("quiet_{k}")),
                stamps,
                samples,
                None,
                None,
            )
            .expect("trial")
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let model = tipguard_lstm_kernel::testing::golden_model();
    let config = PolicyConfig::default();
    let trials = trials();
    let scoring = ScoringConfig::default();
    let mut group = c.benchmark_group("evaluate_250k_samples");
    group.sample_size(10);
    for threads in [2, 1] {
        group.bench_function(format!("{threads}_threads"), |b| {
            b.iter(|| evaluate(&model, &config, &trials, &scoring, threads).expect("evaluation"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
