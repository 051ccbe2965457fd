//! The forecaster allocates nothing after construction: 100,000 ticks on every path, counted
//! by a global allocator, per thread.

mod common;

use tipguard_lstm_kernel::testing::{CountingAllocator, counted};
use tipguard_lstm_kernel::{EncoderSchedule, Forecaster, KernelPath};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn a_hundred_thousand_ticks_allocate_nothing_on_every_path() {
    let g = common::load("paper");
    let window: Vec<f32> = g.cases[0].window.iter().map(|&x| x as f32).collect();
    for path in KernelPath::ALL.into_iter().filter(|p| p.is_supported()) {
        let mut f = Forecaster::with_path(&g.model, path).unwrap();
        let (sink, allocations) = counted(|| {
            let mut sink = 0.0f32;
            for (n, sample) in window.chunks_exact(6).cycle().take(100_000).enumerate() {
                f.push(sample).unwrap();
                if n >= 24 {
                    sink += f.forecast().unwrap()[0];
                }
                if n % 10_000 == 0 {
                    sink += f.forecast_window(&window).unwrap()[0];
                }
            }
            sink
        });
        assert!(sink.is_finite());
        assert_eq!(
            allocations, 0,
            "{path}: {allocations} allocations in 100,000 ticks"
        );
    }
}

/// The heap allocations of `ticks` on `f`, run on a new thread after `f`'s warm-up there, as
/// init would (faer's first product on a thread allocates its scratch); `ticks` returns a
/// sum of forecasts, which must be finite.
fn allocations_on_a_new_thread(
    mut f: Forecaster,
    ticks: impl FnOnce(&mut Forecaster) -> f32 + Send + 'static,
) -> u64 {
    std::thread::spawn(move || {
        f.warm_up().unwrap();
        let (sink, allocations) = counted(|| ticks(&mut f));
        assert!(sink.is_finite());
        allocations
    })
    .join()
    .unwrap()
}

/// Every window in flight (the large fixture's schedule) allocates nothing either, on every
/// path, built on one thread and run on another (faer's product of the flight included).
#[test]
fn every_window_in_flight_allocates_nothing_on_every_path() {
    let g = common::load("large");
    let window: Vec<f32> = g.cases[0].window.iter().map(|&x| x as f32).collect();
    let input_len = g.model.architecture.input_len;
    for path in KernelPath::ALL.into_iter().filter(|p| p.is_supported()) {
        let f = Forecaster::with_schedule(&g.model, path, EncoderSchedule::InFlight).unwrap();
        let window = window.clone();
        let allocations = allocations_on_a_new_thread(f, move |f| {
            let mut sink = 0.0f32;
            for (n, sample) in window.chunks_exact(6).cycle().take(3_000).enumerate() {
                f.push(sample).unwrap();
                if n + 1 >= input_len {
                    sink += f.forecast().unwrap()[0];
                }
                if n % 1_000 == 0 {
                    sink += f.forecast_window(&window).unwrap()[0];
                }
            }
            sink
        });
        assert_eq!(allocations, 0, "{path}: {allocations} allocations");
    }
}

#[test]
fn a_forecaster_built_on_one_thread_runs_allocation_free_on_another() {
    let g = common::load("paper");
    let window: Vec<f32> = g.cases[0].window.iter().map(|&x| x as f32).collect();
    let f = Forecaster::new(&g.model).unwrap();
    let allocations = allocations_on_a_new_thread(f, move |f| {
        (0..1_000)
            .map(|_| f.forecast_window(&window).unwrap()[0])
            .sum()
    });
    assert_eq!(allocations, 0);
}
