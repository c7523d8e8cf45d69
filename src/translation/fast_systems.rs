//! The fast path's factorised knot systems, memoised per equality mask (issue 10: a node
//! whose free-fall knots are its parent's, e.g. a child that does not switch, reuses the
//! parent's factorisation instead of rebuilding and refactoring the banded KKT system).
//!
//! A knot system depends only on the durations and on which knot derivatives are fixed
//! (the mask), not on their values: [`FastSystem::new`] is a pure function of the two, so a
//! system taken from the cache is bit for bit the one built afresh, whatever was solved
//! before and on whichever thread.

use crate::translation::minsnap::{KnotEquality, KnotSystem};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// The knot system of one mask, as the fast path uses it.
#[derive(Clone, Debug)]
pub(crate) struct FastSystem {
    /// The factorised system; `None` when it is singular (the fast path cannot answer).
    pub sys: Option<KnotSystem>,
    /// Snap-continuity rows to impose by Schur complement (the plain system's fallback
    /// when the banded snap KKT system is singular); empty otherwise.
    pub snap_rows: Vec<KnotEquality>,
}

impl FastSystem {
    /// Snap continuity is the natural condition at a knot whose jerk is free, but only as
    /// long as no snap equality touches that jerk: a snap row at knot k involves the knot
    /// values of k-1 and k+1. So once some interior jerk is fixed, impose snap continuity
    /// at every interior knot: inside a banded KKT system, or (when that is singular,
    /// e.g. dependent rows) as Schur-complement rows of the plain system.
    pub(crate) fn new(durations: &[f64], mask: &[[bool; 4]]) -> FastSystem {
        let n = durations.len();
        let need_snap = (1..n).any(|k| mask[k][3]);
        if need_snap && let Some(sys) = KnotSystem::with_snap_continuity(durations, mask) {
            return FastSystem {
                sys: Some(sys),
                snap_rows: Vec::new(),
            };
        }
        let Some(sys) = KnotSystem::new(durations, mask) else {
            return FastSystem {
                sys: None,
                snap_rows: Vec::new(),
            };
        };
        let mut snap_rows = Vec::new();
        if need_snap {
            let zeros = vec![[0.0; 4]; n + 1];
            for k in 1..n {
                for a in 0..3 {
                    snap_rows.push(sys.snap_continuity(a, k, &zeros));
                }
            }
        }
        FastSystem {
            sys: Some(sys),
            snap_rows,
        }
    }
}

/// Knots (summed over the entries) the cache keeps at most: a system takes about 2 KB
/// per knot, so at most about 16 MB; beyond it new masks are built and not kept.
const CACHE_KNOTS: usize = 8192;

/// The masks' bits, four per knot, packed in bytes (the cache key).
fn key(mask: &[[bool; 4]]) -> Vec<u8> {
    mask.chunks(2)
        .map(|c| {
            c.iter()
                .flatten()
                .enumerate()
                .fold(0u8, |b, (i, &f)| b | (u8::from(f) << i))
        })
        .collect()
}

/// [`FastSystem`]s of one program's durations keyed by mask, shared between threads.
#[derive(Debug, Default)]
pub(crate) struct FastSystems {
    entries: Mutex<HashMap<Vec<u8>, Arc<FastSystem>>>,
}

impl FastSystems {
    /// The system of `mask` for `durations` (always the same durations for one cache):
    /// from the cache, else built (and kept while the cache has room). A poisoned lock
    /// only disables the cache.
    pub(crate) fn get(&self, durations: &[f64], mask: &[[bool; 4]]) -> Arc<FastSystem> {
        let k = key(mask);
        if let Ok(entries) = self.entries.lock()
            && let Some(v) = entries.get(&k)
        {
            return Arc::clone(v);
        }
        let v = Arc::new(FastSystem::new(durations, mask));
        if let Ok(mut entries) = self.entries.lock()
            && (entries.len() + 1) * mask.len() <= CACHE_KNOTS
        {
            entries.entry(k).or_insert_with(|| Arc::clone(&v));
        }
        v
    }

    /// Masks cached so far.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.entries.lock().map_or(0, |e| e.len())
    }
}
