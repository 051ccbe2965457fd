//! The forecaster allocates nothing after construction: 100,000 ticks on every path, counted
//! by a global allocator, per thread.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use tipguard_lstm_kernel::{Forecaster, KernelPath};

struct Counting;

thread_local! {
    /// Allocations made by this thread (tests run on parallel threads: a global count would
    /// see the others').
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the allocator also runs while a thread's locals are being torn down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: forwards to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_hundred_thousand_ticks_allocate_nothing_on_every_path() {
    let g = common::load("paper");
    let window: Vec<f32> = g.cases[0].window.iter().map(|&x| x as f32).collect();
    for path in KernelPath::ALL.into_iter().filter(|p| p.is_supported()) {
        let mut f = Forecaster::with_path(&g.model, path).unwrap();
        let mut sink = 0.0f32;
        let before = allocations();
        for (n, sample) in window.chunks_exact(6).cycle().take(100_000).enumerate() {
            f.push(sample).unwrap();
            if n >= 24 {
                sink += f.forecast().unwrap()[0];
            }
            if n % 10_000 == 0 {
                sink += f.forecast_window(&window).unwrap()[0];
            }
        }
        let after = allocations();
        assert!(sink.is_finite());
        assert_eq!(
            after - before,
            0,
            "{path}: {} allocations in 100,000 ticks",
            after - before
        );
    }
}

#[test]
fn a_forecaster_built_on_one_thread_runs_allocation_free_on_another() {
    let g = common::load("paper");
    let window: Vec<f32> = g.cases[0].window.iter().map(|&x| x as f32).collect();
    let mut f = Forecaster::new(&g.model).unwrap();
    let allocations = std::thread::spawn(move || {
        // faer's first product on a thread allocates its scratch: warm up, as init would.
        f.warm_up().unwrap();
        let before = allocations();
        let mut sink = 0.0f32;
        for _ in 0..1_000 {
            sink += f.forecast_window(&window).unwrap()[0];
        }
        assert!(sink.is_finite());
        allocations() - before
    })
    .join()
    .unwrap();
    assert_eq!(allocations, 0);
}
