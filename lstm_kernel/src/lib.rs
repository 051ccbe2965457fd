//! The tipguard forecaster: an LSTM autoencoder that forecasts the next IMU samples.
//!
//! An encoder LSTM runs over a window of `input_len` normalised samples; its last hidden
//! state, repeated `output_len` times, drives a decoder LSTM; a dense layer maps each decoder
//! step to one forecast sample (the paper's best: 6 features, 19 units, 25 in, 5 out).
//!
//! - [`ModelFile`]: the versioned JSON model file in PyTorch's layout, validated on load
//!   with errors that name the key ([`ModelError`]).
//! - [`reference::forecast`]: the f64 forward pass written for obvious correctness; it
//!   matches PyTorch to 1e-9 (the golden tests).
//! - [`Forecaster`]: the f32 kernel for the supervisor's tick. Built once, it owns every
//!   buffer; [`Forecaster::push`] caches the new sample's input projection and
//!   [`Forecaster::forecast`] runs the recurrences. Neither allocates, locks or blocks. It
//!   picks AVX-512, AVX2+FMA or scalar code once ([`KernelPath`]); its activations
//!   are within [`TANH_MAX_ABS_ERROR`] of exact.
//! - [`tanh_portable`]: the same fast tanh with the scalar path's arithmetic, which has the
//!   same bits on every CPU: training's activations, so trained weights do not depend on the
//!   CPU.
//! - [`baseline`]: a naive f32 loop with libm activations, the benchmarks' baseline.

mod forecaster;
mod model;
mod simd;

pub mod baseline;
pub mod reference;

pub use forecaster::{
    BuildForecasterError, EncoderSchedule, FixedForecaster, ForecastError, Forecaster,
    SampleLengthError,
};
pub use model::{
    Architecture, DenseWeights, GATES, LoadModelError, LstmWeights, MODEL_FORMAT, MODEL_MAX_BYTES,
    MODEL_VERSION, ModelError, ModelFile, Normalisation, SealError, Thresholds, limits, ranges,
};
pub use simd::{
    KernelPath, MAX_LANES, TANH_MAX_ABS_ERROR, sigmoid_in_place, tanh_in_place, tanh_portable,
};

/// Test support for tests across the workspace (feature `testing`): the golden test model (one
/// loader instead of a copy in each crate's tests) and the counting allocator every
/// allocation-free claim is proven with.
#[cfg(any(test, feature = "testing"))]
pub mod testing {
    use crate::ModelFile;
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    /// A global allocator that forwards to the system's and counts the allocations (and
    /// reallocations) of a thread while [`counted`] runs on it. Install it in a test binary:
    /// `#[global_allocator] static A: CountingAllocator = CountingAllocator;`. Per thread,
    /// because tests run on parallel threads: a global count would see the others'.
    pub struct CountingAllocator;

    thread_local! {
        /// Allocations on this thread while armed (`None`: not counting).
        static COUNT: Cell<Option<u64>> = const { Cell::new(None) };
    }

    fn note_allocation() {
        // `try_with`: the allocator also runs while a thread's locals are being torn down.
        let _ = COUNT.try_with(|count| {
            if let Some(n) = count.get() {
                count.set(Some(n + 1));
            }
        });
    }

    // SAFETY: every call is forwarded unchanged to the system allocator; the counter only
    // reads and writes a const-initialised thread-local `Cell`, which does not allocate.
    unsafe impl GlobalAlloc for CountingAllocator {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            note_allocation();
            // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract, passed on as is.
            unsafe { System.alloc(layout) }
        }

        unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
            note_allocation();
            // SAFETY: as for `alloc`.
            unsafe { System.alloc_zeroed(layout) }
        }

        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            note_allocation();
            // SAFETY: as for `alloc`; `ptr` came from this allocator, i.e. from `System`.
            unsafe { System.realloc(ptr, layout, new_size) }
        }

        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: `ptr` came from this allocator, i.e. from `System`, with this layout.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    /// Run `f` and return its result with the heap allocations it made on this thread, as
    /// counted by [`CountingAllocator`].
    ///
    /// # Panics
    ///
    /// When [`CountingAllocator`] is not the global allocator: a count of 0 from another
    /// allocator would prove nothing.
    pub fn counted<T>(f: impl FnOnce() -> T) -> (T, u64) {
        COUNT.with(|c| c.set(Some(0)));
        drop(std::hint::black_box(Box::new(0u64)));
        assert!(
            COUNT.with(Cell::get).is_some_and(|n| n > 0),
            "CountingAllocator is not this binary's global allocator: nothing would be counted"
        );
        COUNT.with(|c| c.set(Some(0)));
        let result = f();
        let n = COUNT.with(|c| c.replace(None)).unwrap_or(0);
        (result, n)
    }

    /// The golden fixture's model as JSON text: the paper's shape (19 units, 25 in, 5 out)
    /// with random weights, untrained, unsealed.
    pub fn golden_model_json() -> String {
        let text = include_str!("../tests/fixtures/golden_paper.json");
        let doc: serde_json::Value =
            serde_json::from_str(text).expect("the golden fixture is JSON");
        doc["model"].to_string()
    }

    /// The golden fixture's model.
    pub fn golden_model() -> ModelFile {
        ModelFile::from_json_str(&golden_model_json()).expect("the golden fixture's model is valid")
    }
}
