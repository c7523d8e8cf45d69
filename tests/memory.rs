//! Peak heap use of a fixed-posture plan against the number of waypoints (issue 11: linear
//! memory). A separate test binary: it installs a counting global allocator, which would
//! count every other test's allocations too in the shared binary.

use flipsnap::model::{Modes, Timing, Waypoint};
use flipsnap::{PlanOptions, Posture, Problem, Status, plan};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Counts live bytes and their peak.
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// The tests run one at a time (the counters are global).
static SERIAL: Mutex<()> = Mutex::new(());

/// A tour of `n` waypoints 3 m apart at 2 m/s, upright throughout; `yaw` at every waypoint
/// when given.
fn tour(n: usize, yaw: Option<f64>) -> Problem {
    let wps: Vec<Waypoint> = (0..n)
        .map(|k| {
            let k = k as f64;
            let mut w = Waypoint::at([3.0 * k, 2.0 * (0.7 * k).sin(), 2.0 + (0.4 * k).cos()]);
            w.yaw = yaw;
            w
        })
        .collect();
    let mut p = Problem::new("memory", wps, Timing::NominalSpeed(2.0));
    p.modes = Modes::Fixed(vec![Posture::Plus; n - 1]);
    p
}

/// Peak live heap bytes of planning `p` above what was live before; the plan must be
/// optimal.
fn peak_bytes(p: &Problem) -> usize {
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let r = plan(p, &PlanOptions::default()).unwrap();
    assert_eq!(r.status, Status::Optimal, "{}", r.message);
    drop(r);
    PEAK.load(Ordering::Relaxed) - before
}

/// Peak memory at 2,000 waypoints is at most 2.5 times that at 1,000 (linear growth with
/// room for allocator rounding; a quadratic part would give 4 times) and below 1 GB. With a
/// yaw value at every waypoint the yaw pass takes its banded path, so this covers the
/// translation, charts, yaw and checks without the dense yaw fallback.
#[test]
fn fixed_plan_memory_is_linear_in_waypoints() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let small = peak_bytes(&tour(1000, Some(0.0)));
    let large = peak_bytes(&tour(2000, Some(0.0)));
    println!("peak heap: {small} bytes at 1000 waypoints, {large} at 2000");
    assert!(large < 1 << 30, "{large} bytes at 2000 waypoints");
    assert!(
        (large as f64) < 2.5 * small as f64,
        "{small} bytes at 1000 waypoints, {large} at 2000"
    );
}

/// Three waypoints over `seconds`, upright.
fn long(seconds: f64) -> Problem {
    let wps = vec![
        Waypoint::at([0.0, 0.0, 1.0]),
        Waypoint::at([10.0, 2.0, 1.5]),
        Waypoint::at([20.0, 0.0, 1.0]),
    ];
    let mut p = Problem::new("long", wps, Timing::Durations(vec![seconds / 2.0; 2]));
    p.modes = Modes::Fixed(vec![Posture::Plus; 2]);
    p
}

/// The flyability check walks its 1 kHz grid without storing it: a trajectory of three
/// waypoints lasting 2,000 s (2 million grid instants, 16 MB as a list of times) plans in
/// about the peak heap of one lasting 20 s (20,000 instants).
#[test]
fn check_memory_does_not_grow_with_the_grid() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let short = peak_bytes(&long(20.0));
    let grid = peak_bytes(&long(2000.0));
    println!("peak heap: {short} bytes over 20 s, {grid} over 2000 s");
    assert!(
        grid < short + (1 << 20),
        "{short} bytes over 20 s, {grid} over 2000 s (the grid's list would be 16 MB)"
    );
}

/// The same without yaw values: the yaw pass today falls back to a dense solve of
/// `(4 n)^2` entries (512 MB at 2,000 waypoints, minutes of LU), so this is ignored until
/// the banded yaw pass (issue 9, the yaw helper's work) is merged; then remove the ignore.
#[test]
#[ignore]
fn fixed_plan_memory_is_linear_without_yaw_values() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let small = peak_bytes(&tour(1000, None));
    let large = peak_bytes(&tour(2000, None));
    assert!(large < 1 << 30, "{large} bytes at 2000 waypoints");
    assert!(
        (large as f64) < 2.5 * small as f64,
        "{small} bytes at 1000 waypoints, {large} at 2000"
    );
}

/// Peak live heap bytes of streaming the JSON of `plan` at 100 Hz into a sink, keeping the
/// states of at most `kept` samples, above what was live before.
fn write_peak_bytes(plan: &flipsnap::Plan, kept: usize) -> usize {
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    flipsnap::files::write_trajectory_json_keeping(plan, 100.0, kept, &mut || Ok(std::io::sink()))
        .unwrap();
    PEAK.load(Ordering::Relaxed) - before
}

/// A streamed JSON past `KEPT_SAMPLES` evaluates its states again for every column instead
/// of keeping them: writing 100,001 samples (1,000 s at 100 Hz) peaks at about the heap of
/// writing 2,001 (20 s), where keeping them costs about 300 bytes a sample (29 MB here).
#[test]
fn streamed_samples_memory_does_not_grow_with_the_samples() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let plan_of = |seconds: f64| {
        let r = plan(&long(seconds), &PlanOptions::default()).unwrap();
        assert_eq!(r.status, Status::Optimal, "{}", r.message);
        r
    };
    let (short, long) = (plan_of(20.0), plan_of(1000.0));
    let streamed_short = write_peak_bytes(&short, 0);
    let streamed_long = write_peak_bytes(&long, 0);
    let kept_long = write_peak_bytes(&long, usize::MAX);
    println!(
        "peak heap of the writer: {streamed_short} bytes at 2,001 samples, {streamed_long} at \
         100,001 ({kept_long} keeping the states)"
    );
    assert!(
        streamed_long < streamed_short + (1 << 20),
        "{streamed_short} bytes at 2,001 samples, {streamed_long} at 100,001"
    );
    // The measurement sees the states when they are kept.
    assert!(
        kept_long > streamed_long + 20_000_000,
        "{kept_long} vs {streamed_long}"
    );
}
