//! Stepping Pendulum, Acrobot, MountainCarContinuous and the grid allocates nothing: counted
//! with a global allocator wrapper (a test binary of its own), on the measuring thread only —
//! the test harness's own thread may allocate meanwhile on a loaded machine (seen: 4
//! allocations in a clean-clone CI run beside other jobs), and the simulators use no threads.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use metarl::env::{acrobot, grid_navi, Acrobot, GridNavi, MountainCar, Pendulum};
use rand::SeedableRng;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are counted (a const `Cell`: reading it allocates
    /// nothing).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn count_one() {
    if COUNTED.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTED.with(|c| c.set(true));
    f();
    COUNTED.with(|c| c.set(false));
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn stepping_and_resetting_allocate_nothing() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut pendulum = Pendulum::new(Default::default()).unwrap();
    let mut acrobot = Acrobot::new(Default::default()).unwrap();
    let mut car = MountainCar::new(Default::default()).unwrap();
    let mut grid = GridNavi::new(Default::default()).unwrap();
    let mut sum = 0.0;
    let n = allocations(|| {
        for t in 0..20_000u32 {
            let a = f64::from(t % 7) - 3.0; // beyond the limits too
            let s = pendulum.step(a);
            sum += s.reward;
            if s.truncated {
                pendulum.reset(&mut rng);
            }
            let s = acrobot.step(acrobot::Action::from_index(t as usize % 3).unwrap());
            sum += s.reward;
            if s.terminated || s.truncated {
                acrobot.reset(&mut rng);
            }
            let s = car.step(a / 2.0);
            sum += s.reward;
            if s.terminated || s.truncated {
                car.reset(&mut rng);
            }
            let s = grid.step(grid_navi::Action::from_index(t as usize % 5).unwrap());
            sum += s.reward;
            if s.truncated {
                grid.reset();
            }
        }
    });
    assert!(sum.is_finite());
    assert_eq!(n, 0, "{n} allocations over 80,000 steps");
    // The counter sees this thread's allocations (else the test above could not fail).
    let n = allocations(|| drop(std::hint::black_box(vec![0u8; 64])));
    assert_eq!(n, 1);
}
