//! Numerical building blocks shared by every stage: polynomial segments (evaluation,
//! derivatives), truncated Taylor jets, 3-vectors and quaternions, the time tolerance. No
//! knowledge of quadrotors here. Every formula lives once: evaluate a polynomial with
//! `poly::horner` or [`poly::eval_derivative`], rotate with `quat::rotate`.

pub(crate) mod dd;
pub(crate) mod deadline;
pub(crate) mod jet;
pub(crate) mod poly;
pub(crate) mod quat;
pub(crate) mod vec3;

pub use poly::{NCOEF, Segment, eval_derivative, locate, sample_times};

/// The tolerance of comparisons of instants on a trajectory that ends at `end` seconds:
/// `1e-9 max(end, 1)` s (relative to the duration, absolute below one second).
#[inline]
pub fn time_tolerance(end: f64) -> f64 {
    1e-9 * end.max(1.0)
}
