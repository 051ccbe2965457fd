//! A counting global allocator with a fixed pool for the tick thread.
//!
//! iceoryx2 0.10 boxes a 48-byte shared state for every loaned sample (freed when it is sent)
//! and its WaitSet builds two small vectors per wake-up. On the tick thread, once
//! [`track_this_thread`] was called, such small requests are served from a static pool of
//! [`POOL_BLOCKS`] blocks of [`POOL_BLOCK_BYTES`] (a lock-free bitmap, no system call);
//! everything else goes to the system allocator and is counted as a heap allocation. The
//! supervisor reports both counts; its steady state shows zero heap allocations.
//!
//! Not per message but per connection: when a peer appears or vanishes (an IMU publisher
//! starting, a controller subscribing), iceoryx2 sets the connection up or down on the next
//! send or receive, on the tick thread, and that allocates (names, paths: some heap, some
//! pool). Those are counted too; start the peers before the rover drives.
//!
//! Install it in a binary with `#[global_allocator] static A: TickAllocator = TickAllocator;`.

use core::alloc::{GlobalAlloc, Layout};
use core::cell::{Cell, UnsafeCell};
use core::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::alloc::System;

/// Bytes per pool block (and its alignment).
pub const POOL_BLOCK_BYTES: usize = 64;
/// Words of the pool's free bitmap.
const POOL_WORDS: usize = 16;
/// Blocks in the pool (64 KiB). Per message the tick thread holds one or two at once; the rest
/// absorbs small long-lived allocations iceoryx2 makes when a peer connects.
pub const POOL_BLOCKS: usize = POOL_WORDS * 64;

#[repr(C, align(64))]
struct Pool(UnsafeCell<[[u8; POOL_BLOCK_BYTES]; POOL_BLOCKS]>);

// SAFETY: blocks are handed out exclusively through the atomic bitmap `FREE`; a block is only
// touched by the owner of the allocation it backs.
unsafe impl Sync for Pool {}

static POOL: Pool = Pool(UnsafeCell::new([[0; POOL_BLOCK_BYTES]; POOL_BLOCKS]));
/// Bit `i % 64` of word `i / 64` set: block `i` is free.
static FREE: [AtomicU64; POOL_WORDS] = [const { AtomicU64::new(u64::MAX) }; POOL_WORDS];

/// Print a backtrace of every heap allocation of a tracked thread (a diagnostic).
static TRACE_HEAP: AtomicBool = AtomicBool::new(false);

thread_local! {
    static IN_TRACE: Cell<bool> = const { Cell::new(false) };
    static TRACKED: Cell<bool> = const { Cell::new(false) };
    static HEAP: Cell<u64> = const { Cell::new(0) };
    static POOLED: Cell<u64> = const { Cell::new(0) };
}

/// From now on this thread's small allocations come from the pool and its heap allocations are
/// counted by [`heap_allocations`].
pub fn track_this_thread() {
    TRACKED.with(|t| t.set(true));
}

/// Diagnostic: from now on every heap allocation of a tracked thread prints its backtrace to
/// stderr (the supervisor sets it from `TIPGUARD_TRACE_HEAP=1`). Slow; never in production.
pub fn trace_heap(on: bool) {
    TRACE_HEAP.store(on, Ordering::Relaxed);
}

/// Ends [`track_this_thread`]: later allocations of this thread go to the system allocator
/// uncounted (the supervisor calls it when its loop ends, before tearing down iceoryx2).
pub fn untrack_this_thread() {
    TRACKED.with(|t| t.set(false));
}

/// Heap (system allocator) allocations made by this thread so far.
///
/// # Real-time
/// Does not allocate, lock or block.
pub fn heap_allocations() -> u64 {
    HEAP.with(Cell::get)
}

/// Allocations this thread had served from the pool so far.
///
/// # Real-time
/// Does not allocate, lock or block.
pub fn pool_allocations() -> u64 {
    POOLED.with(Cell::get)
}

fn pool_range() -> (usize, usize) {
    let start = POOL.0.get() as usize;
    (start, start + POOL_BLOCK_BYTES * POOL_BLOCKS)
}

fn pool_take() -> Option<*mut u8> {
    for (w, word) in FREE.iter().enumerate() {
        let mut free = word.load(Ordering::Relaxed);
        while free != 0 {
            let bit = free.trailing_zeros() as usize;
            let taken = free & !(1u64 << bit);
            match word.compare_exchange_weak(free, taken, Ordering::Acquire, Ordering::Relaxed) {
                Ok(_) => {
                    let base = POOL.0.get().cast::<u8>();
                    // SAFETY: w * 64 + bit < POOL_BLOCKS: the offset stays inside the pool.
                    return Some(unsafe { base.add((w * 64 + bit) * POOL_BLOCK_BYTES) });
                }
                Err(now) => free = now,
            }
        }
    }
    None
}

/// The counting allocator; see the module docs.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickAllocator;

// SAFETY: every block comes either from `System` (and returns there) or from the pool, whose
// blocks are handed out once through the atomic bitmap and returned by address range.
unsafe impl GlobalAlloc for TickAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // `try_with`: during thread teardown the thread-locals may be gone.
        let tracked = TRACKED.try_with(Cell::get).unwrap_or(false);
        if tracked {
            if layout.size() <= POOL_BLOCK_BYTES
                && layout.align() <= POOL_BLOCK_BYTES
                && let Some(block) = pool_take()
            {
                let _ = POOLED.try_with(|c| c.set(c.get() + 1));
                return block;
            }
            let _ = HEAP.try_with(|c| c.set(c.get() + 1));
            if TRACE_HEAP.load(Ordering::Relaxed)
                && IN_TRACE.try_with(|t| !t.replace(true)).unwrap_or(false)
            {
                let trace = std::backtrace::Backtrace::force_capture();
                eprintln!(
                    "heap allocation of {} bytes on the tick thread:\n{trace}",
                    layout.size()
                );
                let _ = IN_TRACE.try_with(|t| t.set(false));
            }
        }
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract, passed on unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        let (start, end) = pool_range();
        let address = ptr as usize;
        if (start..end).contains(&address) {
            let index = (address - start) / POOL_BLOCK_BYTES;
            FREE[index / 64].fetch_or(1u64 << (index % 64), Ordering::Release);
            return;
        }
        // SAFETY: not a pool block, so `System` allocated it with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}
