//! The search core, generic over a *leaf oracle*: `relax(partial)` returns a lower bound (and
//! a payload) for every completion of a partial posture sequence, or `None` when no
//! completion is feasible; `accept(sequence, payload)` says whether a feasible complete
//! sequence is acceptable (flyable). [`exhaustive`] is the reference; [`branch_and_bound`]
//! returns the same sequence and cost (see `docs/search.md` for the argument).

use super::incumbent::{self, MilpModel};
use super::sequences::{Dive, SearchSpace};
use super::{Method, PlanOptions, SearchStats, Status};
use crate::model::error::PlanError;
use crate::model::mode::Posture;
use rayon::prelude::*;
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::time::Instant;

/// Two costs are equal when they differ by at most this, relative (the lead's tie rule).
pub(crate) const TIE_REL: f64 = 1e-9;
/// Relative slack of bound pruning: a node is pruned only when its bound exceeds the
/// incumbent by more than this (covers the convex solver's accuracy and the tie band).
pub(crate) const BOUND_REL: f64 = 1e-6;
/// Absolute slack of bound pruning (costs near zero).
pub(crate) const BOUND_ABS: f64 = 1e-9;
/// Open nodes expanded together (their children's relaxations are solved in parallel). Fixed,
/// so the search does not depend on the thread count.
pub(crate) const BATCH: usize = 4;
/// Most leaves checked for acceptance together.
pub(crate) const LEAF_BATCH: usize = 8;
/// Sequences solved together by [`exhaustive`] (and between two looks at the clock).
pub(crate) const EXHAUSTIVE_CHUNK: usize = 256;
/// Payloads kept by [`exhaustive`] for the acceptance checks (the cheapest ones); others are
/// solved again when needed (counted in `qp_solves`).
pub(crate) const EXHAUSTIVE_KEEP: usize = 1024;

/// The relaxation oracle: lower bound and payload for the completions of a partial sequence,
/// `None` when none is feasible.
pub(crate) type Relax<'a, P> =
    dyn Fn(&[Option<Posture>]) -> Result<Option<(f64, P)>, PlanError> + Sync + 'a;
/// The acceptance oracle (flyability) of a feasible complete sequence: `Some(r)` when
/// accepted.
pub(crate) type Accept<'a, P, R> =
    dyn Fn(&[Posture], &P) -> Result<Option<R>, PlanError> + Sync + 'a;

/// `|a - b| <= TIE_REL max(|a|, |b|)`.
pub(crate) fn costs_equal(a: f64, b: f64) -> bool {
    (a - b).abs() <= TIE_REL * a.abs().max(b.abs())
}

/// The tie rule shared by both methods: among `candidates` (sequence, cost), with `c*` the
/// least cost, the lexicographically smallest sequence whose cost equals `c*` (see
/// [`costs_equal`]). Returns its index.
pub(crate) fn pick_winner(candidates: &[(&[Posture], f64)]) -> Option<usize> {
    let cstar = candidates
        .iter()
        .map(|c| c.1)
        .min_by(|a, b| a.total_cmp(b))?;
    candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| costs_equal(c.1, cstar))
        .min_by(|a, b| a.1.0.cmp(b.1.0))
        .map(|(i, _)| i)
}

/// `bound` cannot hold a sequence that ties with or beats `incumbent`.
pub(crate) fn prunable(bound: f64, incumbent: f64) -> bool {
    bound > (incumbent + BOUND_ABS) * (1.0 + BOUND_REL)
}

/// The winner of a core search.
#[derive(Clone, Debug)]
pub(crate) struct CoreBest<P, R> {
    /// Posture per segment.
    pub postures: Vec<Posture>,
    /// Its cost (read by the unit tests).
    #[cfg_attr(not(test), allow(dead_code))]
    pub cost: f64,
    /// Its relaxation payload.
    pub payload: P,
    /// Its acceptance record.
    pub accepted: R,
}

/// Result of a core search.
#[derive(Clone, Debug)]
pub(crate) struct CoreResult<P, R> {
    /// Status.
    pub status: Status,
    /// Best accepted sequence.
    pub best: Option<CoreBest<P, R>>,
    /// Statistics (`sequences` is the size of the searched space).
    pub stats: SearchStats,
    /// Complete sequences whose relaxation or acceptance check failed (solver error), with
    /// the best lower bound available for them (see [`LeafFailure`]).
    pub failures: Vec<LeafFailure>,
}

/// A complete sequence the search could not evaluate: its relaxation (or the re-solve or
/// acceptance check of a feasible leaf) ended in [`PlanError::Solver`]. The answer stays
/// certified when `bound` is `prunable` against the incumbent (the sequence can neither
/// beat nor tie it); otherwise the search reports `LimitReached` with the gap.
#[derive(Clone, Debug, PartialEq)]
pub struct LeafFailure {
    /// The sequence.
    pub sequence: Vec<Posture>,
    /// A proven lower bound on its cost: its own cost when only the acceptance check failed,
    /// else the largest of its inherited bound (the parent node's, branch-and-bound) and the
    /// relaxations of the sequence with one segment unfixed, else the deepest solvable
    /// prefix relaxation; `-inf` when none could be solved.
    pub bound: f64,
    /// The solver's message.
    pub message: String,
}

/// What the engine knows of one partial sequence.
#[derive(Clone, Debug)]
enum Relaxed<P> {
    /// Lower bound (exact cost for a leaf) and payload.
    Solved(f64, P),
    /// No completion is feasible.
    Infeasible,
    /// The solver failed or was interrupted by the time limit ([`PlanError::Solver`],
    /// [`PlanError::Interrupted`]): no bound of its own.
    Failed(PlanError),
}

impl<P> Relaxed<P> {
    /// The same knowledge without the payload (what the cache keeps).
    fn bound_only(&self) -> Relaxed<()> {
        match self {
            Relaxed::Solved(c, _) => Relaxed::Solved(*c, ()),
            Relaxed::Infeasible => Relaxed::Infeasible,
            Relaxed::Failed(m) => Relaxed::Failed(m.clone()),
        }
    }
}

impl Relaxed<()> {
    /// A cache hit: the bound, no payload.
    fn hit<P>(&self) -> Relaxed<Option<P>> {
        match self {
            Relaxed::Solved(c, ()) => Relaxed::Solved(*c, None),
            Relaxed::Infeasible => Relaxed::Infeasible,
            Relaxed::Failed(m) => Relaxed::Failed(m.clone()),
        }
    }
}

/// The message a [`LeafFailure`] keeps of a node failure (the solver's own words).
fn failure_message(failure: &PlanError) -> String {
    match failure {
        PlanError::Solver(m) => m.clone(),
        other => other.to_string(),
    }
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> Result<T, PlanError> {
    if threads == 0 {
        return Ok(f());
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| PlanError::Solver(format!("cannot start {threads} worker threads: {e}")))?;
    Ok(pool.install(f))
}

struct Candidate<P, R> {
    seq: Vec<Posture>,
    cost: f64,
    payload: P,
    accepted: R,
}

struct Engine<'a, P, R> {
    relax: &'a Relax<'a, P>,
    accept: &'a Accept<'a, P, R>,
    cache: HashMap<Vec<Option<Posture>>, Relaxed<()>>,
    checked: HashMap<Vec<Posture>, bool>,
    candidates: Vec<Candidate<P, R>>,
    failures: Vec<LeafFailure>,
    stats: SearchStats,
}

impl<'a, P: Clone + Send + Sync, R: Send> Engine<'a, P, R> {
    fn new(relax: &'a Relax<'a, P>, accept: &'a Accept<'a, P, R>, method: Method) -> Self {
        Engine {
            relax,
            accept,
            cache: HashMap::new(),
            checked: HashMap::new(),
            candidates: Vec::new(),
            failures: Vec::new(),
            stats: SearchStats {
                method,
                ..SearchStats::default()
            },
        }
    }

    /// Relaxations of `assigns`, in order: cache misses are solved in parallel and carry
    /// their payload; cache hits (and repeats inside `assigns`) carry only the bound (the
    /// cache keeps no payload, so memory does not grow with the payloads of every node). A
    /// [`PlanError::Solver`] failure is recorded (`failed`) and returned as
    /// [`Relaxed::Failed`]; any other error aborts the search.
    fn solve_batch(
        &mut self,
        assigns: &[Vec<Option<Posture>>],
    ) -> Result<Vec<Relaxed<Option<P>>>, PlanError> {
        let mut out: Vec<Option<Relaxed<Option<P>>>> = assigns
            .iter()
            .map(|a| self.cache.get(a).map(Relaxed::hit))
            .collect();
        let mut seen = std::collections::HashSet::new();
        let misses: Vec<usize> = (0..assigns.len())
            .filter(|&i| out[i].is_none() && seen.insert(&assigns[i]))
            .collect();
        let relax = self.relax;
        let solved: Vec<Result<Option<(f64, P)>, PlanError>> =
            misses.par_iter().map(|&i| relax(&assigns[i])).collect();
        for (&i, r) in misses.iter().zip(solved) {
            self.stats.qp_solves += 1;
            let r = match r {
                Ok(Some((c, p))) => Relaxed::Solved(c, Some(p)),
                Ok(None) => Relaxed::Infeasible,
                Err(e @ (PlanError::Solver(_) | PlanError::Interrupted)) => {
                    self.stats.failed += 1;
                    Relaxed::Failed(e)
                }
                Err(e) => return Err(e),
            };
            self.cache.insert(assigns[i].clone(), r.bound_only());
            out[i] = Some(r);
        }
        Ok(out
            .into_iter()
            .zip(assigns)
            .map(|(r, a)| r.unwrap_or_else(|| self.cache[a].hit()))
            .collect())
    }

    /// The payload of a feasible leaf of cost `cost`: `have`, else a new solve (counted). A
    /// solver failure there makes the leaf a [`LeafFailure`] bounded by its cost (`None`).
    fn leaf_payload(
        &mut self,
        seq: &[Posture],
        cost: f64,
        have: Option<P>,
    ) -> Result<Option<P>, PlanError> {
        if have.is_some() {
            return Ok(have);
        }
        self.stats.qp_solves += 1;
        match (self.relax)(&full(seq)) {
            Ok(Some((_, p))) => Ok(Some(p)),
            Ok(None) => Err(PlanError::Solver(
                "a feasible sequence became infeasible on re-solve".into(),
            )),
            Err(e @ (PlanError::Solver(_) | PlanError::Interrupted)) => {
                self.stats.failed += 1;
                self.failures.push(LeafFailure {
                    sequence: seq.to_vec(),
                    bound: cost,
                    message: failure_message(&e),
                });
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    /// Acceptance checks of feasible leaves (each sequence checked once). A solver failure
    /// inside the check makes the leaf a [`LeafFailure`] bounded by its own cost.
    fn accept_batch(&mut self, leaves: Vec<(Vec<Posture>, f64, P)>) -> Result<(), PlanError> {
        let leaves: Vec<_> = leaves
            .into_iter()
            .filter(|l| !self.checked.contains_key(&l.0))
            .collect();
        let accept = self.accept;
        let results: Vec<Result<Option<R>, PlanError>> =
            leaves.par_iter().map(|l| accept(&l.0, &l.2)).collect();
        for (l, r) in leaves.into_iter().zip(results) {
            match r {
                Ok(Some(acc)) => {
                    self.checked.insert(l.0.clone(), true);
                    self.candidates.push(Candidate {
                        seq: l.0,
                        cost: l.1,
                        payload: l.2,
                        accepted: acc,
                    });
                }
                Ok(None) => {
                    self.checked.insert(l.0, false);
                    self.stats.rejected += 1;
                }
                Err(e @ (PlanError::Solver(_) | PlanError::Interrupted)) => {
                    self.checked.insert(l.0.clone(), false);
                    self.stats.failed += 1;
                    self.failures.push(LeafFailure {
                        sequence: l.0,
                        bound: l.1,
                        message: failure_message(&e),
                    });
                }
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// A complete sequence whose relaxation failed: records it with the best bound available
    /// (`inherited`, the relaxations with one segment unfixed, else the deepest solvable
    /// prefix), or counts it as infeasible when one of these relaxations is infeasible
    /// (every completion of an infeasible relaxation is infeasible). A leaf interrupted by
    /// the time limit keeps `inherited` (no fallback solve).
    fn fail_leaf(
        &mut self,
        seq: Vec<Posture>,
        inherited: f64,
        failure: PlanError,
    ) -> Result<(), PlanError> {
        let n = seq.len();
        let message = failure_message(&failure);
        if failure == PlanError::Interrupted {
            // Past the time limit every fallback would be interrupted too (and the `n`
            // one-unfixed assignments alone take O(n^2) memory): the inherited bound.
            self.failures.push(LeafFailure {
                sequence: seq,
                bound: inherited,
                message,
            });
            return Ok(());
        }
        let one_unfixed: Vec<Vec<Option<Posture>>> = (0..n)
            .rev()
            .map(|j| {
                let mut a = full(&seq);
                a[j] = None;
                a
            })
            .collect();
        let mut bound = inherited;
        let mut any = false;
        for r in self.solve_batch(&one_unfixed)? {
            match r {
                Relaxed::Infeasible => {
                    self.stats.infeasible += 1;
                    return Ok(());
                }
                Relaxed::Solved(c, _) => {
                    any = true;
                    bound = bound.max(c);
                }
                Relaxed::Failed(_) => {}
            }
        }
        // Prefix relaxations, deepest first (the one with n - 1 fixed was tried above).
        let mut k = n.saturating_sub(1);
        while !any && k > 0 {
            k -= 1;
            let a: Vec<Option<Posture>> = (0..n).map(|j| (j < k).then(|| seq[j])).collect();
            match self.solve_batch(std::slice::from_ref(&a))?.pop() {
                Some(Relaxed::Infeasible) => {
                    self.stats.infeasible += 1;
                    return Ok(());
                }
                Some(Relaxed::Solved(c, _)) => {
                    any = true;
                    bound = bound.max(c);
                }
                _ => {}
            }
        }
        self.failures.push(LeafFailure {
            sequence: seq,
            bound,
            message,
        });
        Ok(())
    }

    /// The least bound of the failed leaves that could still beat or tie the incumbent
    /// (`None`: every failure is harmless and the answer stays certified).
    fn unresolved_bound(&self) -> Option<f64> {
        let inc = self.incumbent();
        self.failures
            .iter()
            .filter(|f| !inc.is_some_and(|c| prunable(f.bound, c)))
            .map(|f| f.bound)
            .min_by(|a, b| a.total_cmp(b))
    }

    fn incumbent(&self) -> Option<f64> {
        self.candidates
            .iter()
            .map(|c| c.cost)
            .min_by(|a, b| a.total_cmp(b))
    }

    fn winner(&mut self) -> Option<CoreBest<P, R>> {
        let view: Vec<(&[Posture], f64)> = self
            .candidates
            .iter()
            .map(|c| (c.seq.as_slice(), c.cost))
            .collect();
        let i = pick_winner(&view)?;
        let c = self.candidates.swap_remove(i);
        Some(CoreBest {
            postures: c.seq,
            cost: c.cost,
            payload: c.payload,
            accepted: c.accepted,
        })
    }
}

fn full(seq: &[Posture]) -> Vec<Option<Posture>> {
    seq.iter().copied().map(Some).collect()
}

fn as_complete(a: &[Option<Posture>]) -> Option<Vec<Posture>> {
    a.iter().copied().collect()
}

/// Exhaustive enumeration: solves every sequence of `space` (in lexicographic order), then
/// checks acceptance in (cost, sequence) order until the least accepted cost `c*` is known
/// and every sequence tying with it has been checked; the tie rule [`pick_winner`] decides.
/// `node_limit` is ignored; a time limit stops the enumeration between chunks
/// (`LimitReached` with an infinite gap: unsolved sequences have no bound).
pub(crate) fn exhaustive<P: Clone + Send + Sync, R: Send>(
    space: &SearchSpace,
    relax: &Relax<'_, P>,
    accept: &Accept<'_, P, R>,
    options: &PlanOptions,
) -> Result<CoreResult<P, R>, PlanError> {
    let start = Instant::now();
    in_pool(options.threads, || {
        let mut result = exhaustive_inner(space, relax, accept, options, start)?;
        result.stats.seconds = start.elapsed().as_secs_f64();
        Ok(result)
    })?
}

/// What the enumeration pass of [`exhaustive`] learnt.
struct Enumerated<P> {
    /// Cost of every sequence (`None`: infeasible or failed), in enumeration order.
    costs: Vec<Option<f64>>,
    /// The cheapest [`EXHAUSTIVE_KEEP`] payloads: (cost, index, payload).
    kept: Vec<(f64, usize, P)>,
    /// Failed sequences (index, failure).
    failed: Vec<(usize, PlanError)>,
    /// The time limit stopped the pass.
    limited: bool,
}

fn exhaustive_inner<P: Clone + Send + Sync, R: Send>(
    space: &SearchSpace,
    relax: &Relax<'_, P>,
    accept: &Accept<'_, P, R>,
    options: &PlanOptions,
    start: Instant,
) -> Result<CoreResult<P, R>, PlanError> {
    let mut eng = Engine::new(relax, accept, Method::Exhaustive);
    let seqs = space.enumerate();
    eng.stats.sequences = seqs.len() as u128;
    let pass = solve_every(&mut eng, &seqs, options, start)?;
    // Failed sequences: no cost of their own; bound them by relaxations (one segment
    // unfixed, else prefixes), in lexicographic order.
    for (idx, m) in pass.failed {
        if pass.limited {
            // Out of time: no fallback solves (the gap is infinite anyway).
            eng.failures.push(LeafFailure {
                sequence: seqs[idx].clone(),
                bound: f64::NEG_INFINITY,
                message: failure_message(&m),
            });
        } else {
            eng.fail_leaf(seqs[idx].clone(), f64::NEG_INFINITY, m)?;
        }
    }
    let feasible = accept_in_order(&mut eng, &seqs, &pass.costs, pass.kept)?;
    Ok(exhaustive_result(eng, pass.limited, feasible))
}

/// The enumeration pass of [`exhaustive`]: every sequence solved, in chunks of
/// [`EXHAUSTIVE_CHUNK`] (the time limit is looked at between chunks).
fn solve_every<P: Clone + Send + Sync, R: Send>(
    eng: &mut Engine<'_, P, R>,
    seqs: &[Vec<Posture>],
    options: &PlanOptions,
    start: Instant,
) -> Result<Enumerated<P>, PlanError> {
    let mut pass = Enumerated {
        costs: Vec::with_capacity(seqs.len()),
        kept: Vec::new(),
        failed: Vec::new(),
        limited: false,
    };
    let relax = eng.relax;
    for chunk in seqs.chunks(EXHAUSTIVE_CHUNK) {
        if options
            .time_limit
            .is_some_and(|t| start.elapsed().as_secs_f64() >= t)
        {
            pass.limited = true;
            break;
        }
        let base = pass.costs.len();
        let solved: Vec<Result<Option<(f64, P)>, PlanError>> =
            chunk.par_iter().map(|s| relax(&full(s))).collect();
        for (k, r) in solved.into_iter().enumerate() {
            eng.stats.qp_solves += 1;
            eng.stats.nodes += 1;
            match r {
                Ok(Some((c, p))) => {
                    pass.costs.push(Some(c));
                    pass.kept.push((c, base + k, p));
                }
                Ok(None) => {
                    eng.stats.infeasible += 1;
                    pass.costs.push(None);
                }
                Err(e @ (PlanError::Solver(_) | PlanError::Interrupted)) => {
                    eng.stats.failed += 1;
                    pass.failed.push((base + k, e));
                    pass.costs.push(None);
                }
                Err(e) => return Err(e),
            }
        }
        pass.kept
            .sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        pass.kept.truncate(EXHAUSTIVE_KEEP);
    }
    Ok(pass)
}

/// Acceptance checks of the feasible sequences in (cost, sequence) order until past the tie
/// band of the least accepted cost; returns whether any sequence was feasible.
fn accept_in_order<P: Clone + Send + Sync, R: Send>(
    eng: &mut Engine<'_, P, R>,
    seqs: &[Vec<Posture>],
    costs: &[Option<f64>],
    mut kept: Vec<(f64, usize, P)>,
) -> Result<bool, PlanError> {
    // Sequence index order is lexicographic.
    let mut order: Vec<(f64, usize)> = costs
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.map(|c| (c, i)))
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut i = 0;
    while i < order.len() {
        // Past the tie band of the least accepted cost (a NaN cost also stops).
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if eng
            .incumbent()
            .is_some_and(|cstar| !(order[i].0 - cstar <= TIE_REL * order[i].0))
        {
            break;
        }
        let mut j = i + 1;
        while j < order.len()
            && j - i < LEAF_BATCH
            && order[j].0 - order[i].0 <= TIE_REL * order[j].0
        {
            j += 1;
        }
        let mut leaves = Vec::new();
        for &(c, idx) in &order[i..j] {
            let have = kept
                .iter()
                .position(|k| k.1 == idx)
                .map(|k| kept.swap_remove(k).2);
            if let Some(payload) = eng.leaf_payload(&seqs[idx], c, have)? {
                leaves.push((seqs[idx].clone(), c, payload));
            }
        }
        eng.accept_batch(leaves)?;
        i = j;
    }
    Ok(!order.is_empty())
}

/// Status, lower bound and gap of an exhaustive run.
fn exhaustive_result<P: Clone + Send + Sync, R: Send>(
    mut eng: Engine<'_, P, R>,
    limited: bool,
    feasible: bool,
) -> CoreResult<P, R> {
    let inc = eng.incumbent();
    let unresolved = eng.unresolved_bound();
    let best = eng.winner();
    let status = if limited {
        eng.stats.lower_bound = None;
        eng.stats.gap = Some(f64::INFINITY);
        Status::LimitReached
    } else if let Some(fb) = unresolved {
        // A failed sequence might beat or tie the incumbent: not certified.
        let lb = inc.map_or(fb, |c| c.min(fb));
        eng.stats.lower_bound = Some(lb).filter(|l| l.is_finite());
        eng.stats.gap = Some(inc.map_or(f64::INFINITY, |c| (c - lb).max(0.0)));
        Status::LimitReached
    } else if best.is_some() {
        eng.stats.lower_bound = inc;
        Status::Optimal
    } else if feasible || eng.stats.rejected > 0 {
        Status::NotFlyable
    } else {
        Status::Infeasible
    };
    finish(eng, status, best)
}

/// The [`CoreResult`] of a finished search (`gap` 0 when optimal; a limit set it).
fn finish<P, R>(
    mut eng: Engine<'_, P, R>,
    status: Status,
    best: Option<CoreBest<P, R>>,
) -> CoreResult<P, R> {
    if status == Status::Optimal {
        eng.stats.gap = Some(0.0);
    }
    CoreResult {
        status,
        best,
        stats: eng.stats,
        failures: eng.failures,
    }
}

/// The overhead allowance of branch-and-bound: how many relaxations of internal nodes it may
/// have solved beyond the sequences their pruning saved (see [`Tree::may_relax`]). Leaf
/// solves are work exhaustive enumeration does too; only internal relaxations are overhead,
/// and an internal (or deferred) node dropped as pruned or infeasible saves every sequence
/// below it. A relaxation is solved only while (relaxations so far) - (sequences saved) stays
/// within this constant, so the tree never solves more than exhaustive plus `BNB_OVERHEAD`
/// QPs (the fallback relaxations of failed leaves and the incumbent program's solves aside,
/// `docs/search.md`). 32, measured: with 16 the long tour's dives first meet non-flyable
/// leaves and it takes 86 solves instead of 67; with 64 the 16-segment zig-zag of
/// `benches/search.rs` takes 78 instead of 50.
pub(crate) const BNB_OVERHEAD: u128 = 32;

/// A child whose subtree holds at most this many sequences is not relaxed: its sequences are
/// solved directly (a relaxation costs one solve and cannot save more than it costs).
pub(crate) const DIRECT_LEAVES: u128 = 2;

/// What an open node knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// A complete sequence, solved: the bound is its exact cost.
    Leaf,
    /// An internal node whose relaxation was solved (or failed: the parent's bound).
    Relaxed,
    /// Not solved (a dive's sibling, see [`Tree::dive`]): the bound is the parent's.
    Deferred,
}

/// An open node: a partial sequence with its bound, its number of completions in the space,
/// what it knows, and (for a leaf) the payload of its solve.
struct Node<P> {
    bound: f64,
    assign: Vec<Option<Posture>>,
    count: u128,
    kind: Kind,
    payload: Option<P>,
}

impl<P> Node<P> {
    fn is_leaf(&self) -> bool {
        self.kind == Kind::Leaf
    }
    fn branch_position(&self) -> Option<usize> {
        self.assign.iter().position(|a| a.is_none())
    }
}

impl<P> PartialEq for Node<P> {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl<P> Eq for Node<P> {}
impl<P> PartialOrd for Node<P> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl<P> Ord for Node<P> {
    /// Max-heap order: the smallest bound first, ties by the smaller assignment.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .bound
            .total_cmp(&self.bound)
            .then_with(|| other.assign.cmp(&self.assign))
    }
}

/// Certified best-first branch-and-bound over the sequences of `space`.
///
/// A node fixes the postures of a prefix of the segments (plus every posture the space
/// forces, [`SearchSpace::propagate`]); its bound is `relax` of that partial sequence. Nodes
/// are expanded best-first (bound, then assignment) in batches of [`BATCH`]; a child takes
/// its next posture from the mode graph's posture successors
/// ([`ModeGraph::posture_successors`](crate::model::graph::ModeGraph::posture_successors)).
/// A child with at most [`DIRECT_LEAVES`] completions is not
/// relaxed: its complete sequences are solved directly; nor is a child when the overhead
/// allowance [`BNB_OVERHEAD`] is spent: the search dives to one of its leaves instead
/// ([`Tree::dive`]). Nodes whose bound is [`prunable`] against the least accepted cost are
/// pruned; infeasible nodes are dropped; leaves are checked for acceptance when they reach
/// the head of the queue (at once while there is no incumbent) and only accepted leaves
/// become incumbents. With `milp_incumbent`, the program of [`incumbent`] proposes a first
/// leaf (its solves are `heuristic_solves`, outside the allowance).
pub(crate) fn branch_and_bound<P: Clone + Send + Sync, R: Send>(
    space: &SearchSpace,
    relax: &Relax<'_, P>,
    accept: &Accept<'_, P, R>,
    options: &PlanOptions,
) -> Result<CoreResult<P, R>, PlanError> {
    branch_and_bound_capped(space, relax, accept, options, MILP_MAX_ESTIMATES)
}

/// [`branch_and_bound`] with the incumbent program's estimate cap `max_estimates` in place
/// of [`MILP_MAX_ESTIMATES`] (tests lower it to observe the rule at a small size).
pub(crate) fn branch_and_bound_capped<P: Clone + Send + Sync, R: Send>(
    space: &SearchSpace,
    relax: &Relax<'_, P>,
    accept: &Accept<'_, P, R>,
    options: &PlanOptions,
    max_estimates: usize,
) -> Result<CoreResult<P, R>, PlanError> {
    let start = Instant::now();
    in_pool(options.threads, || {
        let budget = MilpBudget {
            on: options.milp_incumbent_on(),
            max_estimates,
            time_limit: options.time_limit,
            threads: rayon::current_num_threads(),
        };
        let mut result = bnb_inner(space, relax, accept, options, &budget, start)?;
        result.stats.seconds = start.elapsed().as_secs_f64();
        Ok(result)
    })?
}

/// A child to solve: its parent's bound, its assignment and its completion count.
struct Child {
    parent_bound: f64,
    assign: Vec<Option<Posture>>,
    count: u128,
    /// The leaf of a [`Tree::dive`] (checked at once while there is no incumbent).
    dive: bool,
}

/// The state of a branch-and-bound run.
struct Tree<'s, 'a, P, R> {
    eng: Engine<'a, P, R>,
    space: &'s SearchSpace,
    graph: crate::model::graph::ModeGraph,
    heap: BinaryHeap<Node<P>>,
    /// Relaxations of internal nodes solved so far (the root's included).
    relaxed: u128,
    /// Sequences that will never be solved: the completions of the internal and deferred
    /// nodes dropped as pruned or infeasible.
    saved: u128,
    /// The time limit as an instant (a dive stops there, [`Tree::dive`]).
    deadline: Option<Instant>,
}

fn bnb_inner<P: Clone + Send + Sync, R: Send>(
    space: &SearchSpace,
    relax: &Relax<'_, P>,
    accept: &Accept<'_, P, R>,
    options: &PlanOptions,
    budget: &MilpBudget,
    start: Instant,
) -> Result<CoreResult<P, R>, PlanError> {
    let mut tree = Tree {
        eng: Engine::new(relax, accept, Method::BranchAndBound),
        space,
        graph: crate::model::graph::ModeGraph::new(),
        heap: BinaryHeap::new(),
        relaxed: 0,
        saved: 0,
        deadline: options
            .time_limit
            .and_then(|t| start.checked_add(std::time::Duration::try_from_secs_f64(t).ok()?)),
    };
    tree.eng.stats.sequences = space.count();
    tree.root(budget)?;
    let limited = tree.run(options, start)?;
    Ok(tree.result(limited))
}

impl<P: Clone + Send + Sync, R: Send> Tree<'_, '_, P, R> {
    /// The online work account: one more relaxation (beyond `extra` already planned in this
    /// batch) keeps `relaxed - saved` within [`BNB_OVERHEAD`]. Every sequence is solved at
    /// most once as a leaf, and the saved ones never, so the tree's solves are at most
    /// `leaves + relaxed <= (N - saved) + relaxed <= N + BNB_OVERHEAD`.
    fn may_relax(&self, extra: u128) -> bool {
        self.relaxed + extra < self.saved.saturating_add(BNB_OVERHEAD)
    }

    /// The root: relaxed (and the incumbent program run from it, within `budget`) unless it
    /// holds at most [`DIRECT_LEAVES`] sequences, which are solved directly.
    fn root(&mut self, budget: &MilpBudget) -> Result<(), PlanError> {
        let n = self.space.n;
        let Some(assign) = self.space.propagate(&vec![None; n]) else {
            return Ok(()); // no member at all: infeasible
        };
        let count = self.space.completion_count(&assign);
        let mut children = Vec::new();
        self.plan_child(f64::NEG_INFINITY, assign, count, &mut 0, &mut children);
        let t = Instant::now();
        let root_bound = self.solve_children(children)?;
        let root_seconds = t.elapsed().as_secs_f64();
        if let Some(c0) = root_bound.filter(|_| budget.on && count > DIRECT_LEAVES) {
            let root = self
                .heap
                .peek()
                .map(|r| r.assign.clone())
                .unwrap_or_default();
            milp_seed(&mut self.eng, self.space, &root, c0, budget, root_seconds)?;
        }
        Ok(())
    }

    /// Plans the solve of one child: solved when it is a leaf; its sequences listed as
    /// leaves when it holds at most [`DIRECT_LEAVES`]; relaxed when one more relaxation fits
    /// the account ([`Tree::may_relax`]; `extra`: the relaxations planned so far in this
    /// batch); else split by a [`Tree::dive`].
    fn plan_child(
        &mut self,
        parent_bound: f64,
        assign: Vec<Option<Posture>>,
        count: u128,
        extra: &mut u128,
        out: &mut Vec<Child>,
    ) {
        let relaxed = count > DIRECT_LEAVES && self.may_relax(*extra);
        if count == 1 || relaxed {
            *extra += u128::from(relaxed);
            out.push(Child {
                parent_bound,
                assign,
                count,
                dive: false,
            });
        } else if count <= DIRECT_LEAVES {
            for seq in self.space.restricted(&assign).enumerate() {
                out.push(Child {
                    parent_bound,
                    assign: full(&seq),
                    count: 1,
                    dive: false,
                });
            }
        } else {
            self.dive(parent_bound, assign, out);
        }
    }

    /// A subtree the account cannot relax, split along one path to a leaf: from the first
    /// unfixed segment on, each segment takes the posture of the previous one when the space
    /// allows it (the fewest switches; `+` on segment 0). The path's leaf is planned as a
    /// solve (a leaf solve is work exhaustive does too, and it is checked at once while there
    /// is no incumbent, so that pruning can start); the sibling of every step on the path is
    /// left open *deferred*, unsolved, with `bound` (valid for it: it is a completion set of
    /// the same parent). A deferred node reaching the head of the queue is planned again like
    /// a child. The path's own nodes are never relaxed. Past the deadline the rest of the
    /// path is left open, deferred, too. The path's completion domains are kept by a [`Dive`]
    /// (O(1) amortised per step instead of O(n)).
    fn dive(&mut self, bound: f64, assign: Vec<Option<Posture>>, out: &mut Vec<Child>) {
        let Some(mut dive) = Dive::new(self.space, &assign) else {
            return; // unreachable: `assign` has a completion
        };
        while let Some(l) = dive.position() {
            if self.deadline.is_some_and(|d| Instant::now() >= d) {
                let assign = dive.into_assign();
                let count = self.space.completion_count(&assign);
                self.open(Node {
                    bound,
                    assign,
                    count,
                    kind: Kind::Deferred,
                    payload: None,
                });
                return;
            }
            let mut succ = match l {
                0 => vec![Posture::Plus, Posture::Minus],
                _ => self.graph.posture_successors(dive.assign()[l - 1].unwrap()),
            };
            if l > 0 {
                let prev = dive.assign()[l - 1];
                succ.sort_by_key(|&p| Some(p) != prev);
            }
            let mut exts = succ.into_iter().filter(|&p| dive.admits(p));
            let Some(next) = exts.next() else {
                return; // unreachable: `assign` has a completion
            };
            let siblings: Vec<_> = exts.map(|p| (dive.branch(p), dive.count(p))).collect();
            for (a, count) in siblings {
                self.open(Node {
                    bound,
                    assign: a,
                    count,
                    kind: Kind::Deferred,
                    payload: None,
                });
            }
            dive.fix(next);
        }
        out.push(Child {
            parent_bound: bound,
            assign: dive.into_assign(),
            count: 1,
            dive: true,
        });
    }

    /// Files an open node: pruned against the incumbent (its sequences saved when it is not
    /// a solved leaf), else pushed.
    fn open(&mut self, node: Node<P>) {
        if self
            .eng
            .incumbent()
            .is_some_and(|i| prunable(node.bound, i))
        {
            self.eng.stats.pruned += 1;
            if !node.is_leaf() {
                self.saved += node.count;
            }
        } else {
            self.heap.push(node);
        }
    }

    /// Solves `children` (in parallel, in order) and files each: dropped when infeasible,
    /// pruned against the incumbent, else opened (a leaf with its exact cost and payload,
    /// checked at once while there is no incumbent; an internal node with the larger of its
    /// bound and its parent's). Returns the bound of the first internal child with a solved
    /// relaxation (the root's, when called from [`Tree::root`]).
    fn solve_children(&mut self, children: Vec<Child>) -> Result<Option<f64>, PlanError> {
        let assigns: Vec<Vec<Option<Posture>>> =
            children.iter().map(|c| c.assign.clone()).collect();
        let solved = self.eng.solve_batch(&assigns)?;
        let mut first_internal = None;
        let mut fresh = Vec::new();
        let no_incumbent = self.eng.incumbent().is_none();
        for (child, s) in children.into_iter().zip(solved) {
            self.eng.stats.nodes += 1;
            let leaf = child.count == 1;
            self.relaxed += u128::from(!leaf);
            let (bound, payload, own) = match s {
                Relaxed::Infeasible => {
                    self.eng.stats.infeasible += 1;
                    self.saved += if leaf { 0 } else { child.count };
                    continue;
                }
                // A leaf keeps its exact cost; a child's bound is at least its parent's
                // (more constraints).
                Relaxed::Solved(c, p) if leaf => (c, p, true),
                Relaxed::Solved(c, _) => (c.max(child.parent_bound), None, true),
                // No bound of its own: the parent's is valid for it.
                Relaxed::Failed(m) if leaf => {
                    let seq = as_complete(&child.assign).unwrap();
                    self.eng.fail_leaf(seq, child.parent_bound, m)?;
                    continue;
                }
                Relaxed::Failed(_) => (child.parent_bound, None, false),
            };
            if leaf {
                let seq = as_complete(&child.assign).unwrap();
                if self.eng.checked.contains_key(&seq) {
                    continue; // judged already (the incumbent program's leaf)
                }
                if no_incumbent && child.dive {
                    // A dive's leaf: judged now so that pruning can start.
                    fresh.push((seq, bound, payload));
                    continue;
                }
            } else if own {
                first_internal.get_or_insert(bound);
            }
            self.open(Node {
                bound,
                assign: child.assign,
                count: child.count,
                kind: if leaf { Kind::Leaf } else { Kind::Relaxed },
                payload,
            });
        }
        self.check(fresh)?;
        Ok(first_internal)
    }

    /// Acceptance checks of solved leaves (sequence, cost, payload if kept).
    fn check(&mut self, leaves: Vec<(Vec<Posture>, f64, Option<P>)>) -> Result<(), PlanError> {
        let mut ready = Vec::with_capacity(leaves.len());
        for (seq, cost, have) in leaves {
            if let Some(p) = self.eng.leaf_payload(&seq, cost, have)? {
                ready.push((seq, cost, p));
            }
        }
        let before = self.eng.incumbent();
        self.eng.accept_batch(ready)?;
        if let Some(inc) = self.eng.incumbent().filter(|&i| before != Some(i)) {
            self.prune_open(inc);
        }
        Ok(())
    }

    /// A new incumbent `inc`: drops every open node it prunes, at once, so that the
    /// sequences below them count as saved for the account ([`Tree::may_relax`]).
    fn prune_open(&mut self, inc: f64) {
        let (mut pruned, mut saved) = (0, 0);
        self.heap.retain(|n| {
            let drop = prunable(n.bound, inc);
            if drop {
                pruned += 1;
                saved += if n.is_leaf() { 0 } else { n.count };
            }
            !drop
        });
        self.eng.stats.pruned += pruned;
        self.saved += saved;
    }

    /// The node loop; returns whether a node or time limit stopped it.
    fn run(&mut self, options: &PlanOptions, start: Instant) -> Result<bool, PlanError> {
        while let Some(head) = self.heap.peek() {
            if options
                .node_limit
                .is_some_and(|l| self.eng.stats.nodes as usize >= l)
                || options
                    .time_limit
                    .is_some_and(|t| start.elapsed().as_secs_f64() >= t)
            {
                return Ok(true);
            }
            let inc = self.eng.incumbent();
            if inc.is_some_and(|c| prunable(head.bound, c)) {
                // The heap is ordered by bound: every open node is prunable.
                self.eng.stats.pruned += self.heap.len() as u64;
                self.heap.clear();
                break;
            }
            if head.is_leaf() {
                self.check_leaves()?;
            } else {
                self.expand(inc)?;
            }
        }
        Ok(false)
    }

    /// Pops the leaves at the head of the queue within the tie band of the first (at most
    /// [`LEAF_BATCH`]) and checks their acceptance.
    fn check_leaves(&mut self) -> Result<(), PlanError> {
        let first = self.heap.pop().unwrap();
        let band = first.bound;
        let mut batch = vec![first];
        while batch.len() < LEAF_BATCH {
            match self.heap.peek() {
                Some(n) if n.is_leaf() && n.bound - band <= TIE_REL * n.bound => {
                    batch.push(self.heap.pop().unwrap())
                }
                _ => break,
            }
        }
        let leaves = batch
            .into_iter()
            .map(|node| (as_complete(&node.assign).unwrap(), node.bound, node.payload))
            .collect();
        self.check(leaves)
    }

    /// Pops up to [`BATCH`] open internal or deferred nodes that the incumbent `inc` cannot
    /// prune and solves their children (a deferred node is planned again as a child).
    fn expand(&mut self, inc: Option<f64>) -> Result<(), PlanError> {
        let mut batch = vec![self.heap.pop().unwrap()];
        while batch.len() < BATCH {
            match self.heap.peek() {
                Some(n) if !n.is_leaf() && !inc.is_some_and(|c| prunable(n.bound, c)) => {
                    batch.push(self.heap.pop().unwrap())
                }
                _ => break,
            }
        }
        let mut children = Vec::new();
        let mut extra = 0;
        for node in batch {
            if node.kind == Kind::Deferred {
                self.plan_child(
                    node.bound,
                    node.assign,
                    node.count,
                    &mut extra,
                    &mut children,
                );
                continue;
            }
            let l = node.branch_position().unwrap();
            let succ = match l {
                0 => vec![Posture::Plus, Posture::Minus],
                _ => self.graph.posture_successors(node.assign[l - 1].unwrap()),
            };
            for p in succ {
                let mut a = node.assign.clone();
                a[l] = Some(p);
                if let Some(a) = self.space.propagate(&a) {
                    let count = self.space.completion_count(&a);
                    self.plan_child(node.bound, a, count, &mut extra, &mut children);
                }
            }
        }
        self.solve_children(children)?;
        Ok(())
    }

    /// Status, lower bound and gap of the finished run.
    fn result(self, limited: bool) -> CoreResult<P, R> {
        let Tree { mut eng, heap, .. } = self;
        let open_min = heap.iter().map(|n| n.bound).min_by(|a, b| a.total_cmp(b));
        let inc = eng.incumbent();
        let unresolved = eng.unresolved_bound();
        let feasible_seen = eng.stats.rejected > 0 || inc.is_some();
        let best = eng.winner();
        let status = if limited || unresolved.is_some() {
            let lb = [open_min, inc, unresolved]
                .into_iter()
                .flatten()
                .min_by(|a, b| a.total_cmp(b))
                .unwrap_or(f64::INFINITY);
            eng.stats.lower_bound = Some(lb).filter(|l| l.is_finite());
            eng.stats.gap = Some(inc.map(|c| (c - lb).max(0.0)).unwrap_or(f64::INFINITY));
            Status::LimitReached
        } else if best.is_some() {
            eng.stats.lower_bound = inc;
            Status::Optimal
        } else if feasible_seen {
            Status::NotFlyable
        } else {
            Status::Infeasible
        };
        finish(eng, status, best)
    }
}

/// Single-posture estimates: the cost increase over `c0` of fixing one segment's posture.
fn posture_costs<P: Clone + Send + Sync, R: Send>(
    eng: &mut Engine<'_, P, R>,
    space: &SearchSpace,
    root: &[Option<Posture>],
    dom: &[[bool; 2]],
    c0: f64,
) -> Result<Option<Vec<[Option<f64>; 2]>>, PlanError> {
    let n = space.n;
    const PS: [Posture; 2] = [Posture::Plus, Posture::Minus];
    // Single-posture estimates.
    let mut posture_assign: Vec<(usize, usize, Vec<Option<Posture>>)> = Vec::new();
    let mut posture_cost = vec![[None; 2]; n];
    for j in 0..n {
        for (k, &p) in PS.iter().enumerate() {
            if !dom[j][k] {
                continue;
            }
            if root[j].is_some() {
                posture_cost[j][k] = Some(0.0);
                continue;
            }
            let mut a = root.to_vec();
            a[j] = Some(p);
            if let Some(a) = space.propagate(&a) {
                posture_assign.push((j, k, a));
            }
        }
    }
    let assigns: Vec<_> = posture_assign.iter().map(|x| x.2.clone()).collect();
    let Some(solved) = estimate_bounds(eng, &assigns)? else {
        return Ok(None);
    };
    for ((j, k, _), s) in posture_assign.iter().zip(solved) {
        posture_cost[*j][*k] = match s {
            Relaxed::Solved(c, _) => Some((c - c0).max(0.0)),
            Relaxed::Infeasible => None,
            // Unknown: no penalty (the program only proposes; the search certifies).
            Relaxed::Failed(_) => Some(0.0),
        };
    }
    Ok(Some(posture_cost))
}

/// Single-switch estimates: the cost increase of one switch beyond its two postures'.
fn switch_costs<P: Clone + Send + Sync, R: Send>(
    eng: &mut Engine<'_, P, R>,
    space: &SearchSpace,
    root: &[Option<Posture>],
    posture_cost: &[[Option<f64>; 2]],
    c0: f64,
) -> Result<Option<Vec<[Option<f64>; 2]>>, PlanError> {
    let n = space.n;
    // Single-switch estimates.
    let mut switch_assign: Vec<(usize, usize, Vec<Option<Posture>>)> = Vec::new();
    let mut switch_cost = vec![[None; 2]; n + 1];
    for i in 1..n {
        if space.no_switch[i] {
            continue;
        }
        for (dir, (p, q)) in [
            (Posture::Plus, Posture::Minus),
            (Posture::Minus, Posture::Plus),
        ]
        .into_iter()
        .enumerate()
        {
            let (kp, kq) = (dir, 1 - dir);
            if posture_cost[i - 1][kp].is_none() || posture_cost[i][kq].is_none() {
                continue;
            }
            let mut a = root.to_vec();
            if a[i - 1].is_some_and(|x| x != p) || a[i].is_some_and(|x| x != q) {
                continue;
            }
            a[i - 1] = Some(p);
            a[i] = Some(q);
            if let Some(a) = space.propagate(&a) {
                switch_assign.push((i, dir, a));
            }
        }
    }
    let assigns: Vec<_> = switch_assign.iter().map(|x| x.2.clone()).collect();
    let Some(solved) = estimate_bounds(eng, &assigns)? else {
        return Ok(None);
    };
    for ((i, dir, _), s) in switch_assign.iter().zip(solved) {
        let (kp, kq) = (*dir, 1 - *dir);
        switch_cost[*i][*dir] = match s {
            Relaxed::Solved(c, _) => Some(
                (c - c0
                    - posture_cost[i - 1][kp].unwrap_or(0.0)
                    - posture_cost[*i][kq].unwrap_or(0.0))
                .max(0.0),
            ),
            Relaxed::Infeasible => None,
            Relaxed::Failed(_) => Some(0.0),
        };
    }
    Ok(Some(switch_cost))
}

/// At most this many estimate solves for the incumbent program (about 4 per free segment:
/// 2 postures, 2 switch directions); past it the program is skipped. 2048 estimates are
/// about 500 segments: 64 times the search's own relaxation allowance [`BNB_OVERHEAD`].
pub(crate) const MILP_MAX_ESTIMATES: usize = 2048;

/// With a time limit, the estimates may take at most this share of it (projected from the
/// root relaxation's solve time); past it the program is skipped.
pub(crate) const MILP_TIME_SHARE: f64 = 0.25;

/// What the incumbent program may spend (see [`MilpBudget::affords`]).
#[derive(Clone, Debug)]
pub(crate) struct MilpBudget {
    /// The program is asked for (`PlanOptions::milp_incumbent_on`).
    pub on: bool,
    /// [`MILP_MAX_ESTIMATES`], lowered by tests.
    pub max_estimates: usize,
    /// `PlanOptions::time_limit`.
    pub time_limit: Option<f64>,
    /// Worker threads the estimates are solved on.
    pub threads: usize,
}

impl MilpBudget {
    /// Whether `estimates` solves, each projected to cost as much as the root relaxation
    /// (`root_seconds`) and solved `threads` at a time, fit the budget: at most
    /// `max_estimates` of them, and (with a time limit) at most [`MILP_TIME_SHARE`] of it.
    pub(crate) fn affords(&self, estimates: usize, root_seconds: f64) -> bool {
        let projected = estimates as f64 * root_seconds / self.threads.max(1) as f64;
        estimates <= self.max_estimates
            && self
                .time_limit
                .is_none_or(|t| projected <= MILP_TIME_SHARE * t)
    }
}

/// An upper bound on the estimate solves of [`milp_seed`]: a posture estimate for every
/// allowed posture of an unfixed segment, two switch estimates at every waypoint that may
/// switch.
fn estimate_count(space: &SearchSpace, root: &[Option<Posture>], dom: &[[bool; 2]]) -> usize {
    let postures: usize = (0..space.n)
        .filter(|&j| root[j].is_none())
        .map(|j| dom[j].iter().filter(|&&d| d).count())
        .sum();
    let switches = 2 * (1..space.n).filter(|&i| !space.no_switch[i]).count();
    postures + switches
}

/// Estimates solved per batch: their payloads (whole trajectories) are dropped after each
/// batch, so memory does not grow with the number of estimates (2 per segment).
const ESTIMATE_CHUNK: usize = 32;

/// The bounds of the estimate relaxations `assigns`, solved [`ESTIMATE_CHUNK`] at a time;
/// `None` as soon as one was interrupted by the time limit (`numerics::deadline`).
fn estimate_bounds<P: Clone + Send + Sync, R: Send>(
    eng: &mut Engine<'_, P, R>,
    assigns: &[Vec<Option<Posture>>],
) -> Result<Option<Vec<Relaxed<()>>>, PlanError> {
    let mut out = Vec::with_capacity(assigns.len());
    for chunk in assigns.chunks(ESTIMATE_CHUNK) {
        for r in eng.solve_batch(chunk)? {
            if matches!(&r, Relaxed::Failed(PlanError::Interrupted)) {
                return Ok(None);
            }
            out.push(r.bound_only());
        }
    }
    Ok(Some(out))
}

/// Builds and solves the incumbent program from the root relaxation `c0`, single-posture
/// solves and single-switch solves; solves and checks the proposed leaf.
fn milp_seed<P: Clone + Send + Sync, R: Send>(
    eng: &mut Engine<'_, P, R>,
    space: &SearchSpace,
    root: &[Option<Posture>],
    c0: f64,
    budget: &MilpBudget,
    root_seconds: f64,
) -> Result<(), PlanError> {
    let Some(dom) = space.completion_domains(root) else {
        return Ok(());
    };
    if !budget.affords(estimate_count(space, root, &dom), root_seconds) {
        // Too dear: with a time limit its stand-in, the sequences without a switch; without
        // one the search's dives find the first incumbent.
        if budget.time_limit.is_some() {
            return constant_seed(eng, space);
        }
        return Ok(());
    }
    let before = eng.stats.qp_solves;
    let estimates = match posture_costs(eng, space, root, &dom, c0)? {
        Some(p) => switch_costs(eng, space, root, &p, c0)?.map(|s| (p, s)),
        None => None,
    };
    let Some((posture_cost, switch_cost)) = estimates else {
        // The time limit interrupted the estimates: no incumbent program.
        eng.stats.heuristic_solves = eng.stats.qp_solves - before;
        return Ok(());
    };
    let model = MilpModel {
        posture_cost,
        switch_cost,
        max_switches: space.max_switches,
    };
    let proposal = incumbent::solve(&model);
    if let Some(seq) = proposal.filter(|s| space.contains(s)) {
        let leaf = full(&seq);
        // A failed or infeasible proposal is simply dropped: the search reaches that leaf
        // again (and records a failure there) if it matters.
        if let Some(Relaxed::Solved(c, p)) = eng.solve_batch(std::slice::from_ref(&leaf))?.pop()
            && let Some(p) = eng.leaf_payload(&seq, c, p)?
        {
            let had = eng.candidates.len();
            eng.accept_batch(vec![(seq, c, p)])?;
            eng.stats.incumbent_from_milp = eng.candidates.len() > had;
        }
    }
    eng.stats.heuristic_solves = eng.stats.qp_solves - before;
    Ok(())
}

/// The incumbent program's stand-in when a time limit is set and the program is too dear
/// ([`MilpBudget::affords`]): the sequences without a switch (`+ ... +`, `- ... -`, those in
/// the space), solved side by side and checked, the cheapest accepted one the first
/// incumbent. Two leaf solves instead of about 4 estimates per segment: on a long problem
/// whose leaves need conic solves (the 10,000-segment zig-zag of `docs/performance.md`,
/// about 7 s a leaf) the best-first expansion solves one leaf per step, each as dear, long
/// before its overhead allowance sends it on a dive, and the limit ends the search without
/// an answer. Their solves are `heuristic_solves`; a failed or infeasible one is simply
/// dropped (the search reaches that leaf again if it matters).
fn constant_seed<P: Clone + Send + Sync, R: Send>(
    eng: &mut Engine<'_, P, R>,
    space: &SearchSpace,
) -> Result<(), PlanError> {
    let before = eng.stats.qp_solves;
    let seqs: Vec<Vec<Posture>> = [Posture::Plus, Posture::Minus]
        .into_iter()
        .map(|p| vec![p; space.n])
        .filter(|s| space.contains(s))
        .collect();
    let leaves: Vec<Vec<Option<Posture>>> = seqs.iter().map(|s| full(s)).collect();
    let mut ready = Vec::new();
    for (seq, r) in seqs.into_iter().zip(eng.solve_batch(&leaves)?) {
        if let Relaxed::Solved(c, p) = r
            && let Some(p) = eng.leaf_payload(&seq, c, p)?
        {
            ready.push((seq, c, p));
        }
    }
    eng.accept_batch(ready)?;
    eng.stats.heuristic_solves = eng.stats.qp_solves - before;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::problem::SequenceRules;

    /// A dive past the deadline leaves its whole subtree open as one deferred node with
    /// the parent's bound (a valid bound; no leaf planned), instead of walking the
    /// remaining O(n) steps of O(n) work each; before the deadline it plans the path's leaf.
    #[test]
    fn a_dive_past_the_deadline_leaves_its_subtree_open() {
        let n = 40;
        let rules = SequenceRules {
            max_switches: Some(1),
            ..SequenceRules::default()
        };
        let space = SearchSpace::from_rules(n, &rules);
        let relax =
            |_: &[Option<Posture>]| -> Result<Option<(f64, ())>, PlanError> { Ok(Some((1.0, ()))) };
        let accept = |_: &[Posture], _: &()| -> Result<Option<()>, PlanError> { Ok(Some(())) };
        let (relax, accept): (&Relax<'_, ()>, &Accept<'_, (), ()>) = (&relax, &accept);
        for (deadline, stops) in [(None, false), (Some(Instant::now()), true)] {
            let mut tree = Tree {
                eng: Engine::new(relax, accept, Method::BranchAndBound),
                space: &space,
                graph: crate::model::graph::ModeGraph::new(),
                heap: BinaryHeap::new(),
                relaxed: 0,
                saved: 0,
                deadline,
            };
            let mut out = Vec::new();
            tree.dive(5.0, vec![None; n], &mut out);
            let open: Vec<_> = tree.heap.into_vec();
            if stops {
                assert!(out.is_empty());
                assert_eq!(open.len(), 1);
                assert_eq!(open[0].assign, vec![None; n]);
                assert_eq!(open[0].count, space.count());
                assert_eq!((open[0].bound, open[0].kind), (5.0, Kind::Deferred));
            } else {
                assert_eq!(out.len(), 1);
                assert!(out[0].dive && out[0].count == 1);
                assert_eq!(out[0].assign, vec![Some(Posture::Plus); n]);
                // Every sibling left on the path is deferred; with the leaf they hold
                // every sequence of the space.
                assert!(open.iter().all(|d| d.kind == Kind::Deferred));
                let held: u128 = open.iter().map(|d| d.count).sum();
                assert_eq!(held + 1, space.count());
            }
        }
    }
}
