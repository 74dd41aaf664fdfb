//! The heap allocations of a steady step of the default crossing, counted
//! by a global allocator that counts (issue 30: the goal is none; this
//! holds the count where this code has brought it, so that it only falls).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is passed on to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

/// Allocations a step of the default crossing made over steps 1 000-2 000
/// when this test was written: 94 (with the vehicles' states, the wheels'
/// places and the solvers' vectors reused; ~300 before), and a little room.
/// What is left is mostly the coupling interface's own vectors: the
/// vehicles' answers (`Vec<Vec<WheelState>>`), the track's forces, each
/// step's report (docs/performance.md).
const MOST_A_STEP: u64 = 100;

#[test]
fn a_steady_step_allocates_no_more_than_it_did() {
    let s = railcosim_scenario::Scenario::load(None, &["run.stop_after_steps=2000".to_string()])
        .expect("the embedded scenario");
    let mut marks = Vec::with_capacity(2);
    railcosim_run::run_in_process(
        &s,
        false,
        &mut |step, _| {
            if step == 1000 || step == 2000 {
                marks.push(ALLOCATIONS.load(Ordering::Relaxed));
            }
        },
        &|| 0.0,
    )
    .expect("the crossing runs");
    let [a, b] = marks[..] else {
        panic!("steps 1000 and 2000 not both reported: {marks:?}");
    };
    let per_step = (b - a) / 1000;
    assert!(
        per_step <= MOST_A_STEP,
        "{per_step} allocations a steady step (at most {MOST_A_STEP})"
    );
    // The count is real: a step does allocate today.
    assert!(per_step > 0);
    eprintln!("{per_step} allocations a steady step");
}
