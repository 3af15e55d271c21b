//! A counting global allocator: the aid for tests that check code runs without allocating.
//!
//! A test binary installs it once,
//!
//! ```ignore
//! use stance_runtime::alloc_count::{self, CountingAllocator};
//!
//! #[global_allocator]
//! static A: CountingAllocator = CountingAllocator::new();
//!
//! let n = alloc_count::allocations_during(|| {
//!     integrator.integrate(/* ... */).unwrap();
//! });
//! assert_eq!(n, 0);
//! ```
//!
//! and reads the count with [`allocations`] or [`allocations_during`]. Allocations and
//! reallocations are counted per thread, so the test harness's other threads do not
//! count; deallocations are not counted. Without the `#[global_allocator]` line the
//! count stays 0: a test should also check that the counter sees an allocation.
//! (The runtime's own unit tests install it in this module.)

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

/// The system allocator, counting the current thread's allocations and reallocations.
#[derive(Debug, Default)]
pub struct CountingAllocator {
    _private: (),
}

impl CountingAllocator {
    pub const fn new() -> CountingAllocator {
        CountingAllocator { _private: () }
    }
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        System.alloc(layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        System.realloc(ptr, layout, size)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
}

/// Allocations and reallocations of the current thread since it started or since the
/// last [`reset`].
pub fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

/// Sets the current thread's count to zero.
pub fn reset() {
    ALLOCATIONS.with(|a| a.set(0));
}

/// The allocations and reallocations that the current thread makes while running `f`.
pub fn allocations_during(f: impl FnOnce()) -> usize {
    let before = allocations();
    f();
    allocations() - before
}

#[cfg(test)]
#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator::new();

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_counter_sees_allocations_and_resets() {
        assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 64]))) >= 1);
        reset();
        assert_eq!(allocations(), 0);
        assert_eq!(
            allocations_during(|| assert_eq!(std::hint::black_box(1) + 1, 2)),
            0
        );
    }
}
