//! The search core, generic over a *leaf oracle*: `relax(partial)` returns a lower bound (and
//! a payload) for every completion of a partial posture sequence, or `None` when no
//! completion is feasible; `accept(sequence, payload)` says whether a feasible complete
//! sequence is acceptable (flyable). [`exhaustive`] is the reference; [`branch_and_bound`]
//! returns the same sequence and cost (see `docs/search.md` for the argument).

use super::incumbent::{self, MilpModel};
use super::sequences::SearchSpace;
use super::{Method, PlanOptions, SearchStats, Status};
use crate::model::error::PlanError;
use crate::model::mode::Posture;
use rayon::prelude::*;
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::time::Instant;

/// Two costs are equal when they differ by at most this, relative (the lead's tie rule).
pub const TIE_REL: f64 = 1e-9;
/// Relative slack of bound pruning: a node is pruned only when its bound exceeds the
/// incumbent by more than this (covers the convex solver's accuracy and the tie band).
pub const BOUND_REL: f64 = 1e-6;
/// Absolute slack of bound pruning (costs near zero).
pub const BOUND_ABS: f64 = 1e-9;
/// Open nodes expanded together (their children's relaxations are solved in parallel). Fixed,
/// so the search does not depend on the thread count.
pub const BATCH: usize = 4;
/// Most leaves checked for acceptance together.
pub const LEAF_BATCH: usize = 8;
/// Sequences solved together by [`exhaustive`] (and between two looks at the clock).
pub const EXHAUSTIVE_CHUNK: usize = 256;
/// Payloads kept by [`exhaustive`] for the acceptance checks (the cheapest ones); others are
/// solved again when needed (counted in `qp_solves`).
pub const EXHAUSTIVE_KEEP: usize = 1024;

/// The relaxation oracle: lower bound and payload for the completions of a partial sequence,
/// `None` when none is feasible.
pub type Relax<'a, P> =
    dyn Fn(&[Option<Posture>]) -> Result<Option<(f64, P)>, PlanError> + Sync + 'a;
/// The acceptance oracle (flyability) of a feasible complete sequence: `Some(r)` when
/// accepted.
pub type Accept<'a, P, R> = dyn Fn(&[Posture], &P) -> Result<Option<R>, PlanError> + Sync + 'a;

/// `|a - b| <= TIE_REL max(|a|, |b|)`.
pub fn costs_equal(a: f64, b: f64) -> bool {
    (a - b).abs() <= TIE_REL * a.abs().max(b.abs())
}

/// The tie rule shared by both methods: among `candidates` (sequence, cost), with `c*` the
/// least cost, the lexicographically smallest sequence whose cost equals `c*` (see
/// [`costs_equal`]). Returns its index.
pub fn pick_winner(candidates: &[(&[Posture], f64)]) -> Option<usize> {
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
pub fn prunable(bound: f64, incumbent: f64) -> bool {
    bound > (incumbent + BOUND_ABS) * (1.0 + BOUND_REL)
}

/// The winner of a core search.
#[derive(Clone, Debug)]
pub struct CoreBest<P, R> {
    /// Posture per segment.
    pub postures: Vec<Posture>,
    /// Its cost.
    pub cost: f64,
    /// Its relaxation payload.
    pub payload: P,
    /// Its acceptance record.
    pub accepted: R,
}

/// Result of a core search.
#[derive(Clone, Debug)]
pub struct CoreResult<P, R> {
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
/// certified when `bound` is [`prunable`] against the incumbent (the sequence can neither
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
    /// The solver failed (message): no bound of its own.
    Failed(String),
}

impl<P> Relaxed<P> {
    fn solved(self) -> Option<(f64, P)> {
        match self {
            Relaxed::Solved(c, p) => Some((c, p)),
            _ => None,
        }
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
    cache: HashMap<Vec<Option<Posture>>, Relaxed<P>>,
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

    /// Relaxations of `assigns` (cached; cache misses solved in parallel, in order). A
    /// [`PlanError::Solver`] failure is recorded (`failed`) and returned as
    /// [`Relaxed::Failed`]; any other error aborts the search.
    fn solve_batch(
        &mut self,
        assigns: &[Vec<Option<Posture>>],
    ) -> Result<Vec<Relaxed<P>>, PlanError> {
        let mut misses: Vec<&Vec<Option<Posture>>> = Vec::new();
        for a in assigns {
            if !self.cache.contains_key(a) && !misses.contains(&a) {
                misses.push(a);
            }
        }
        let relax = self.relax;
        let solved: Vec<Result<Option<(f64, P)>, PlanError>> =
            misses.par_iter().map(|a| relax(a)).collect();
        for (a, r) in misses.iter().zip(solved) {
            self.stats.qp_solves += 1;
            let r = match r {
                Ok(Some((c, p))) => Relaxed::Solved(c, p),
                Ok(None) => Relaxed::Infeasible,
                Err(PlanError::Solver(m)) => {
                    self.stats.failed += 1;
                    Relaxed::Failed(m)
                }
                Err(e) => return Err(e),
            };
            self.cache.insert((*a).clone(), r);
        }
        Ok(assigns.iter().map(|a| self.cache[a].clone()).collect())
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
                Err(PlanError::Solver(m)) => {
                    self.checked.insert(l.0.clone(), false);
                    self.stats.failed += 1;
                    self.failures.push(LeafFailure {
                        sequence: l.0,
                        bound: l.1,
                        message: m,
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
    /// (every completion of an infeasible relaxation is infeasible).
    fn fail_leaf(
        &mut self,
        seq: Vec<Posture>,
        inherited: f64,
        message: String,
    ) -> Result<(), PlanError> {
        let n = seq.len();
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
pub fn exhaustive<P: Clone + Send + Sync, R: Send>(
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

fn exhaustive_inner<P: Clone + Send + Sync, R: Send>(
    space: &SearchSpace,
    relax: &Relax<'_, P>,
    accept: &Accept<'_, P, R>,
    options: &PlanOptions,
    start: Instant,
) -> Result<CoreResult<P, R>, PlanError> {
    let mut eng = Engine::new(relax, accept, Method::Exhaustive);
    let seqs = space.enumerate();
    eng.stats.sequences = seqs.len() as u64;
    let mut costs: Vec<Option<f64>> = Vec::with_capacity(seqs.len());
    let mut kept: Vec<(f64, usize, P)> = Vec::new();
    let mut failed: Vec<(usize, String)> = Vec::new();
    let mut limited = false;
    for chunk in seqs.chunks(EXHAUSTIVE_CHUNK) {
        if options
            .time_limit
            .is_some_and(|t| start.elapsed().as_secs_f64() >= t)
        {
            limited = true;
            break;
        }
        let base = costs.len();
        let solved: Vec<Result<Option<(f64, P)>, PlanError>> =
            chunk.par_iter().map(|s| relax(&full(s))).collect();
        for (k, r) in solved.into_iter().enumerate() {
            eng.stats.qp_solves += 1;
            eng.stats.nodes += 1;
            match r {
                Ok(Some((c, p))) => {
                    costs.push(Some(c));
                    kept.push((c, base + k, p));
                }
                Ok(None) => {
                    eng.stats.infeasible += 1;
                    costs.push(None);
                }
                Err(PlanError::Solver(m)) => {
                    eng.stats.failed += 1;
                    failed.push((base + k, m));
                    costs.push(None);
                }
                Err(e) => return Err(e),
            }
        }
        kept.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        kept.truncate(EXHAUSTIVE_KEEP);
    }
    // Failed sequences: no cost of their own; bound them by relaxations (one segment
    // unfixed, else prefixes), in lexicographic order.
    for (idx, m) in failed {
        if limited {
            // Out of time: no fallback solves (the gap is infinite anyway).
            eng.failures.push(LeafFailure {
                sequence: seqs[idx].clone(),
                bound: f64::NEG_INFINITY,
                message: m,
            });
        } else {
            eng.fail_leaf(seqs[idx].clone(), f64::NEG_INFINITY, m)?;
        }
    }
    // Feasible sequences in (cost, sequence) order; sequence index order is lexicographic.
    let mut order: Vec<(f64, usize)> = costs
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.map(|c| (c, i)))
        .collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let feasible = !order.is_empty();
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
            let payload = match kept.iter().find(|k| k.1 == idx) {
                Some(k) => Some(k.2.clone()),
                None => {
                    eng.stats.qp_solves += 1;
                    match relax(&full(&seqs[idx])) {
                        Ok(Some((_, p))) => Some(p),
                        Ok(None) => {
                            return Err(PlanError::Solver(
                                "a feasible sequence became infeasible on re-solve".into(),
                            ));
                        }
                        Err(PlanError::Solver(m)) => {
                            // Its cost is known: a failure bounded by it.
                            eng.stats.failed += 1;
                            eng.failures.push(LeafFailure {
                                sequence: seqs[idx].clone(),
                                bound: c,
                                message: m,
                            });
                            None
                        }
                        Err(e) => return Err(e),
                    }
                }
            };
            if let Some(payload) = payload {
                leaves.push((seqs[idx].clone(), c, payload));
            }
        }
        eng.accept_batch(leaves)?;
        i = j;
    }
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
    if status == Status::Optimal {
        eng.stats.gap = Some(0.0);
    }
    Ok(CoreResult {
        status,
        best,
        stats: eng.stats,
        failures: eng.failures,
    })
}

#[derive(Clone, Debug)]
struct Node {
    bound: f64,
    assign: Vec<Option<Posture>>,
}

impl Node {
    fn is_leaf(&self) -> bool {
        self.assign.iter().all(|a| a.is_some())
    }
    fn branch_position(&self) -> Option<usize> {
        self.assign.iter().position(|a| a.is_none())
    }
}

impl PartialEq for Node {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Node {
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
/// ([`SearchSpace::extensions`]). Nodes whose bound is [`prunable`] against the least
/// accepted cost are pruned; infeasible nodes are dropped; leaves are checked for
/// acceptance when they reach the head of the queue and only accepted leaves become
/// incumbents. With `milp_incumbent`, the program of [`incumbent`] proposes a first leaf.
pub fn branch_and_bound<P: Clone + Send + Sync, R: Send>(
    space: &SearchSpace,
    relax: &Relax<'_, P>,
    accept: &Accept<'_, P, R>,
    options: &PlanOptions,
) -> Result<CoreResult<P, R>, PlanError> {
    let start = Instant::now();
    in_pool(options.threads, || {
        let mut result = bnb_inner(space, relax, accept, options, start)?;
        result.stats.seconds = start.elapsed().as_secs_f64();
        Ok(result)
    })?
}

fn bnb_inner<P: Clone + Send + Sync, R: Send>(
    space: &SearchSpace,
    relax: &Relax<'_, P>,
    accept: &Accept<'_, P, R>,
    options: &PlanOptions,
    start: Instant,
) -> Result<CoreResult<P, R>, PlanError> {
    let mut eng = Engine::new(relax, accept, Method::BranchAndBound);
    eng.stats.sequences = space.count();
    let n = space.n;
    let Some(root_assign) = space.propagate(&vec![None; n]) else {
        return Ok(CoreResult {
            status: Status::Infeasible,
            best: None,
            stats: eng.stats,
            failures: Vec::new(),
        });
    };
    let root = eng
        .solve_batch(std::slice::from_ref(&root_assign))?
        .pop()
        .unwrap_or(Relaxed::Infeasible);
    eng.stats.nodes += 1;
    let mut heap = BinaryHeap::new();
    match root {
        Relaxed::Infeasible => {
            eng.stats.infeasible += 1;
            return Ok(CoreResult {
                status: Status::Infeasible,
                best: None,
                stats: eng.stats,
                failures: Vec::new(),
            });
        }
        Relaxed::Solved(c0, _) => {
            heap.push(Node {
                bound: c0,
                assign: root_assign.clone(),
            });
            if options.milp_incumbent_on() && root_assign.iter().any(|a| a.is_none()) {
                milp_seed(&mut eng, space, &root_assign, c0)?;
            }
        }
        // A failed root has no bound (-inf); its children are still searched.
        Relaxed::Failed(m) => match as_complete(&root_assign) {
            Some(seq) => eng.fail_leaf(seq, f64::NEG_INFINITY, m)?,
            None => heap.push(Node {
                bound: f64::NEG_INFINITY,
                assign: root_assign.clone(),
            }),
        },
    }
    let mut limited = false;
    while let Some(head) = heap.peek() {
        if options
            .node_limit
            .is_some_and(|l| eng.stats.nodes as usize >= l)
            || options
                .time_limit
                .is_some_and(|t| start.elapsed().as_secs_f64() >= t)
        {
            limited = true;
            break;
        }
        let inc = eng.incumbent();
        if inc.is_some_and(|c| prunable(head.bound, c)) {
            // The heap is ordered by bound: every open node is prunable.
            eng.stats.pruned += heap.len() as u64;
            heap.clear();
            break;
        }
        if head.is_leaf() {
            let first = heap.pop().unwrap();
            let band = first.bound;
            let mut batch = vec![first];
            while batch.len() < LEAF_BATCH {
                match heap.peek() {
                    Some(n) if n.is_leaf() && n.bound - band <= TIE_REL * n.bound => {
                        batch.push(heap.pop().unwrap())
                    }
                    _ => break,
                }
            }
            let assigns: Vec<_> = batch.iter().map(|n| n.assign.clone()).collect();
            // Leaves enter the heap only when solved: these are cache hits.
            let solved = eng.solve_batch(&assigns)?;
            let leaves = batch
                .into_iter()
                .zip(solved)
                .filter_map(|(n, s)| {
                    s.solved()
                        .map(|(_, p)| (as_complete(&n.assign).unwrap(), n.bound, p))
                })
                .collect();
            eng.accept_batch(leaves)?;
            continue;
        }
        let mut batch = vec![heap.pop().unwrap()];
        while batch.len() < BATCH {
            match heap.peek() {
                Some(n) if !n.is_leaf() && !inc.is_some_and(|c| prunable(n.bound, c)) => {
                    batch.push(heap.pop().unwrap())
                }
                _ => break,
            }
        }
        let mut children: Vec<(f64, Vec<Option<Posture>>)> = Vec::new();
        for node in &batch {
            let l = node.branch_position().unwrap();
            let succ = match l {
                0 => vec![Posture::Plus, Posture::Minus],
                _ => crate::model::graph::ModeGraph::new()
                    .posture_successors(node.assign[l - 1].unwrap()),
            };
            for p in succ {
                let mut a = node.assign.clone();
                a[l] = Some(p);
                if let Some(a) = space.propagate(&a) {
                    children.push((node.bound, a));
                }
            }
        }
        let assigns: Vec<_> = children.iter().map(|c| c.1.clone()).collect();
        let solved = eng.solve_batch(&assigns)?;
        for ((parent_bound, assign), s) in children.into_iter().zip(solved) {
            eng.stats.nodes += 1;
            let leaf = assign.iter().all(|a| a.is_some());
            let bound = match s {
                Relaxed::Infeasible => {
                    eng.stats.infeasible += 1;
                    continue;
                }
                // A leaf keeps its exact cost; a child's bound is at least its parent's
                // (more constraints).
                Relaxed::Solved(c, _) if leaf => c,
                Relaxed::Solved(c, _) => c.max(parent_bound),
                // No bound of its own: the parent's is valid for it.
                Relaxed::Failed(m) if leaf => {
                    eng.fail_leaf(as_complete(&assign).unwrap(), parent_bound, m)?;
                    continue;
                }
                Relaxed::Failed(_) => parent_bound,
            };
            if eng.incumbent().is_some_and(|i| prunable(bound, i)) {
                eng.stats.pruned += 1;
            } else {
                heap.push(Node { bound, assign });
            }
        }
    }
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
    if status == Status::Optimal {
        eng.stats.gap = Some(0.0);
    }
    Ok(CoreResult {
        status,
        best,
        stats: eng.stats,
        failures: eng.failures,
    })
}

/// Builds and solves the incumbent program from the root relaxation `c0`, single-posture
/// solves and single-switch solves; solves and checks the proposed leaf.
fn milp_seed<P: Clone + Send + Sync, R: Send>(
    eng: &mut Engine<'_, P, R>,
    space: &SearchSpace,
    root: &[Option<Posture>],
    c0: f64,
) -> Result<(), PlanError> {
    let n = space.n;
    let Some(dom) = space.completion_domains(root) else {
        return Ok(());
    };
    let before = eng.stats.qp_solves;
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
    let solved = eng.solve_batch(&assigns)?;
    for ((j, k, _), s) in posture_assign.iter().zip(solved) {
        posture_cost[*j][*k] = match s {
            Relaxed::Solved(c, _) => Some((c - c0).max(0.0)),
            Relaxed::Infeasible => None,
            // Unknown: no penalty (the program only proposes; the search certifies).
            Relaxed::Failed(_) => Some(0.0),
        };
    }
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
    let solved = eng.solve_batch(&assigns)?;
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
        if let Some(Relaxed::Solved(c, p)) = eng.solve_batch(std::slice::from_ref(&leaf))?.pop() {
            let had = eng.candidates.len();
            eng.accept_batch(vec![(seq, c, p)])?;
            eng.stats.incumbent_from_milp = eng.candidates.len() > had;
        }
    }
    eng.stats.heuristic_solves = eng.stats.qp_solves - before;
    Ok(())
}
