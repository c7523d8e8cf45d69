//! Sequence rules (`start`, `end`, `max_switches`) and the posture-only constraints found by
//! presolve, as a [`SearchSpace`]: counting (dynamic programming), enumeration in a fixed
//! order, and the per-segment domains of the completions of a partial sequence.
//!
//! Enumeration order: lexicographic in the sequence string with `'+' < '-'`
//! ([`Posture::Plus`] < [`Posture::Minus`]), i.e. `"+++"`, `"++-"`, `"+-+"`, ...

use crate::model::mode::Posture;
use crate::model::problem::{AttitudeWhen, Problem, SequenceRules};
use crate::numerics::vec3;

const POSTURES: [Posture; 2] = [Posture::Plus, Posture::Minus];
const INF: usize = usize::MAX / 4;

fn idx(p: Posture) -> usize {
    match p {
        Posture::Plus => 0,
        Posture::Minus => 1,
    }
}

/// The set of posture sequences a search ranges over: `n` segments, an allowed posture set per
/// segment, waypoints where no posture switch is possible, and a switch budget.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct SearchSpace {
    /// Number of segments.
    pub n: usize,
    /// `domains[j][0]`: `+` allowed on segment j; `domains[j][1]`: `-` allowed.
    pub domains: Vec<[bool; 2]>,
    /// `no_switch[i]` for waypoints `0..=n`: the posture cannot change at waypoint `i`
    /// (always true at the end waypoints).
    pub no_switch: Vec<bool>,
    /// At most this many posture changes.
    pub max_switches: usize,
}

impl SearchSpace {
    /// The sequences of `n` segments allowed by `rules` alone.
    pub(crate) fn from_rules(n: usize, rules: &SequenceRules) -> SearchSpace {
        let mut domains = vec![[true, true]; n];
        if n > 0 {
            if let Some(s) = rules.start {
                domains[0] = [false, false];
                domains[0][idx(s)] = true;
            }
            if let Some(e) = rules.end {
                let d = domains[n - 1];
                domains[n - 1] = [false, false];
                domains[n - 1][idx(e)] = d[idx(e)];
            }
        }
        let mut no_switch = vec![false; n + 1];
        no_switch[0] = true;
        no_switch[n] = true;
        SearchSpace {
            n,
            domains,
            no_switch,
            max_switches: rules
                .max_switches
                .unwrap_or(usize::MAX)
                .min(n.saturating_sub(1)),
        }
    }

    /// Removes posture `p` from segment `j`'s domain.
    pub(crate) fn forbid(&mut self, j: usize, p: Posture) {
        self.domains[j][idx(p)] = false;
    }

    /// Whether segment `j` may take posture `p` (ignoring the other segments).
    pub(crate) fn allows(&self, j: usize, p: Posture) -> bool {
        self.domains[j][idx(p)]
    }

    /// Whether `seq` (length `n`) belongs to the space.
    pub(crate) fn contains(&self, seq: &[Posture]) -> bool {
        if seq.len() != self.n {
            return false;
        }
        let mut switches = 0;
        for (j, &p) in seq.iter().enumerate() {
            if !self.allows(j, p) {
                return false;
            }
            if j > 0 && seq[j - 1] != p {
                if self.no_switch[j] {
                    return false;
                }
                switches += 1;
            }
        }
        switches <= self.max_switches
    }

    /// `suf[j][p]`: fewest switches on segments `j..n` given segment `j` has posture `p`
    /// (`INF` when impossible).
    fn suffix_min(&self) -> Vec<[usize; 2]> {
        let n = self.n;
        let mut suf = vec![[INF; 2]; n + 1];
        for j in (0..n).rev() {
            for p in POSTURES {
                if !self.allows(j, p) {
                    continue;
                }
                if j + 1 == n {
                    suf[j][idx(p)] = 0;
                    continue;
                }
                let mut best = INF;
                for q in POSTURES {
                    let rest = suf[j + 1][idx(q)];
                    if rest >= INF {
                        continue;
                    }
                    if q != p {
                        if self.no_switch[j + 1] {
                            continue;
                        }
                        best = best.min(rest + 1);
                    } else {
                        best = best.min(rest);
                    }
                }
                suf[j][idx(p)] = best;
            }
        }
        suf
    }

    /// Number of sequences in the space, exact (saturating at `u128::MAX`, i.e. past 127
    /// segments with no switch budget). O(n min(m, n)) for the switch budget `m`.
    pub(crate) fn count(&self) -> u128 {
        let n = self.n;
        if n == 0 {
            return 0;
        }
        let m = self.max_switches;
        // ways[s][p]: prefixes ending in p with s switches.
        let mut ways = vec![[0u128; 2]; m + 1];
        let mut next = vec![[0u128; 2]; m + 1];
        for p in POSTURES {
            if self.allows(0, p) {
                ways[0][idx(p)] = 1;
            }
        }
        for j in 1..n {
            next.iter_mut().for_each(|w| *w = [0; 2]);
            for s in 0..=m {
                for p in POSTURES {
                    let w = ways[s][idx(p)];
                    if w == 0 {
                        continue;
                    }
                    for q in POSTURES {
                        if !self.allows(j, q) {
                            continue;
                        }
                        if q == p {
                            next[s][idx(q)] = next[s][idx(q)].saturating_add(w);
                        } else if !self.no_switch[j] && s < m {
                            next[s + 1][idx(q)] = next[s + 1][idx(q)].saturating_add(w);
                        }
                    }
                }
            }
            std::mem::swap(&mut ways, &mut next);
        }
        ways.iter()
            .map(|w| w[0].saturating_add(w[1]))
            .fold(0u128, |a, b| a.saturating_add(b))
    }

    /// The members of the space that agree with the fixed segments of `partial` (`None` =
    /// unfixed), as a space of their own.
    pub(crate) fn restricted(&self, partial: &[Option<Posture>]) -> SearchSpace {
        let mut out = self.clone();
        for (d, f) in out.domains.iter_mut().zip(partial) {
            if let Some(p) = *f {
                let keep = d[idx(p)];
                *d = [false; 2];
                d[idx(p)] = keep;
            }
        }
        out
    }

    /// Number of members of the space that agree with `partial` ([`SearchSpace::count`] of
    /// [`SearchSpace::restricted`]).
    pub(crate) fn completion_count(&self, partial: &[Option<Posture>]) -> u128 {
        self.restricted(partial).count()
    }

    /// Every sequence of the space, in lexicographic order (`+` < `-`).
    pub(crate) fn enumerate(&self) -> Vec<Vec<Posture>> {
        let suf = self.suffix_min();
        let mut out = Vec::new();
        let mut cur = Vec::with_capacity(self.n);
        if self.n > 0 {
            self.dfs(&suf, &mut cur, 0, &mut out);
        }
        out
    }

    fn dfs(
        &self,
        suf: &[[usize; 2]],
        cur: &mut Vec<Posture>,
        switches: usize,
        out: &mut Vec<Vec<Posture>>,
    ) {
        if cur.len() == self.n {
            out.push(cur.clone());
            return;
        }
        for p in self.children(cur, switches, suf) {
            let s = switches + usize::from(cur.last().is_some_and(|&l| l != p));
            cur.push(p);
            self.dfs(suf, cur, s, out);
            cur.pop();
        }
    }

    /// Postures that can extend `prefix` (with `switches` switches so far) into a member of
    /// the space, in branching order (`+` first).
    fn children(&self, prefix: &[Posture], switches: usize, suf: &[[usize; 2]]) -> Vec<Posture> {
        let l = prefix.len();
        let cands: Vec<Posture> = match prefix.last() {
            None => POSTURES.to_vec(),
            Some(&last) => crate::model::graph::ModeGraph::new().posture_successors(last),
        };
        cands
            .into_iter()
            .filter(|&p| {
                let mut s = switches;
                if let Some(&last) = prefix.last()
                    && last != p
                {
                    if self.no_switch[l] {
                        return false;
                    }
                    s += 1;
                }
                suf[l][idx(p)] < INF && s + suf[l][idx(p)] <= self.max_switches
            })
            .collect()
    }

    /// For a partial sequence (`None` = unfixed), the postures each segment takes in at least
    /// one member of the space that agrees with the fixed ones; `None` when there is no such
    /// member.
    pub(crate) fn completion_domains(&self, partial: &[Option<Posture>]) -> Option<Vec<[bool; 2]>> {
        let n = self.n;
        if partial.len() != n || n == 0 {
            return None;
        }
        let allowed = |j: usize, p: Posture| self.allows(j, p) && partial[j].is_none_or(|f| f == p);
        // fwd[j][p]: fewest switches on segments 0..=j with segment j = p.
        let mut fwd = vec![[INF; 2]; n];
        let mut bwd = vec![[INF; 2]; n];
        for p in POSTURES {
            if allowed(0, p) {
                fwd[0][idx(p)] = 0;
            }
            if allowed(n - 1, p) {
                bwd[n - 1][idx(p)] = 0;
            }
        }
        for j in 1..n {
            for p in POSTURES {
                if !allowed(j, p) {
                    continue;
                }
                let mut best = fwd[j - 1][idx(p)];
                if !self.no_switch[j] {
                    best = best.min(fwd[j - 1][idx(p.flipped())].saturating_add(1));
                }
                fwd[j][idx(p)] = best.min(INF);
            }
        }
        for j in (0..n - 1).rev() {
            for p in POSTURES {
                if !allowed(j, p) {
                    continue;
                }
                let mut best = bwd[j + 1][idx(p)];
                if !self.no_switch[j + 1] {
                    best = best.min(bwd[j + 1][idx(p.flipped())].saturating_add(1));
                }
                bwd[j][idx(p)] = best.min(INF);
            }
        }
        let mut dom = vec![[false; 2]; n];
        let mut any = false;
        for j in 0..n {
            for p in POSTURES {
                let f = fwd[j][idx(p)];
                let b = bwd[j][idx(p)];
                if f < INF && b < INF && f + b <= self.max_switches {
                    dom[j][idx(p)] = true;
                    any = true;
                }
            }
            if !dom[j][0] && !dom[j][1] {
                return None;
            }
        }
        any.then_some(dom)
    }

    /// The partial sequence with every segment whose completion domain is a single posture
    /// fixed to it (`None` when `partial` has no completion in the space).
    pub(crate) fn propagate(&self, partial: &[Option<Posture>]) -> Option<Vec<Option<Posture>>> {
        let dom = self.completion_domains(partial)?;
        Some(
            dom.iter()
                .map(|d| match d {
                    [true, false] => Some(Posture::Plus),
                    [false, true] => Some(Posture::Minus),
                    _ => None,
                })
                .collect(),
        )
    }
}

/// Completion tables of more entries than this (segments times switch budget) are not built:
/// a [`Dive`] then counts a sibling's completions with [`SearchSpace::completion_count`].
const DIVE_COUNT_ENTRIES: usize = 1 << 20;

/// Caps a switch count: more than `m` switches is as impossible as `INF`.
fn cap(v: usize, m: usize) -> usize {
    if v > m { INF } else { v }
}

/// The completion domains of a dive's partial sequence, kept up to date as the dive fixes
/// its first unfixed segment step by step, instead of [`SearchSpace::completion_domains`]
/// recomputed from scratch (O(n) per step, O(n^2) per dive).
///
/// Model: `allowed` is the space's domains restricted by the dive's starting assignment;
/// `fwd[j][p]` is the fewest switches on segments `0..=j` with segment j = p under `allowed`
/// and the dive's own choices, `bwd[j][p]` the fewest on `j..n` under `allowed` alone (both
/// capped: more than `max_switches` is `INF`). Posture p is in segment j's completion domain
/// iff `fwd[j][p] + bwd[j][p] <= max_switches` (the postures fixed by propagation do not
/// change the set of completions). Fixing segment l changes `fwd` only from l up to the first
/// segment where the new values equal the old ones (the recursion is Markov), which a dive
/// meets within a few segments; the assignment is rewritten on that stretch only.
/// `cum[j][r][p]`: the number of completions of segments `j..n` with segment j = p and at
/// most r switches (saturating), for a sibling's count in O(1).
pub(crate) struct Dive<'s> {
    space: &'s SearchSpace,
    allowed: Vec<[bool; 2]>,
    fwd: Vec<[usize; 2]>,
    bwd: Vec<[usize; 2]>,
    cum: Option<Vec<[u128; 2]>>,
    assign: Vec<Option<Posture>>,
    /// The first unfixed segment (`n` when complete); every segment before it is fixed.
    first: usize,
    /// Switches on segments `0..first`.
    switches: usize,
}

impl<'s> Dive<'s> {
    /// A dive from `partial`, which must have a completion in `space` (`None` otherwise).
    /// O(n min(m, n)) for the switch budget m.
    pub(crate) fn new(space: &'s SearchSpace, partial: &[Option<Posture>]) -> Option<Dive<'s>> {
        let assign = space.propagate(partial)?;
        let (n, m) = (space.n, space.max_switches);
        let allowed: Vec<[bool; 2]> = (0..n)
            .map(|j| POSTURES.map(|p| space.allows(j, p) && partial[j].is_none_or(|f| f == p)))
            .collect();
        let mut bwd = vec![[INF; 2]; n];
        for j in (0..n).rev() {
            for p in POSTURES.into_iter().filter(|&p| allowed[j][idx(p)]) {
                bwd[j][idx(p)] = if j + 1 == n {
                    0
                } else {
                    let mut b = bwd[j + 1][idx(p)];
                    if !space.no_switch[j + 1] {
                        b = b.min(bwd[j + 1][idx(p.flipped())].saturating_add(1));
                    }
                    cap(b, m)
                };
            }
        }
        let width = m.min(n) + 1;
        let cum = (n.saturating_mul(width) <= DIVE_COUNT_ENTRIES).then(|| {
            let mut cum = vec![[0u128; 2]; n * width];
            for j in (0..n).rev() {
                for r in 0..width {
                    for p in POSTURES.into_iter().filter(|&p| allowed[j][idx(p)]) {
                        cum[j * width + r][idx(p)] = if j + 1 == n {
                            1
                        } else {
                            let same = cum[(j + 1) * width + r][idx(p)];
                            let flip = if r > 0 && !space.no_switch[j + 1] {
                                cum[(j + 1) * width + r - 1][idx(p.flipped())]
                            } else {
                                0
                            };
                            same.saturating_add(flip)
                        };
                    }
                }
            }
            cum
        });
        let mut dive = Dive {
            space,
            allowed,
            fwd: vec![[INF; 2]; n],
            bwd,
            cum,
            assign,
            first: 0,
            switches: 0,
        };
        for j in 0..n {
            dive.fwd[j] = dive.step(j, if j == 0 { None } else { Some(dive.fwd[j - 1]) }, None);
        }
        dive.advance();
        Some(dive)
    }

    /// `fwd[j]` from `fwd[j - 1]` (`prev`; `None` for segment 0), segment j limited to `only`.
    fn step(&self, j: usize, prev: Option<[usize; 2]>, only: Option<Posture>) -> [usize; 2] {
        let m = self.space.max_switches;
        POSTURES.map(|p| {
            if !self.allowed[j][idx(p)] || only.is_some_and(|o| o != p) {
                return INF;
            }
            let Some(prev) = prev else { return 0 };
            let mut f = prev[idx(p)];
            if !self.space.no_switch[j] {
                f = f.min(prev[idx(p.flipped())].saturating_add(1));
            }
            cap(f, m)
        })
    }

    /// The posture segment j is fixed to by propagation, given its `fwd` values.
    fn forced(&self, j: usize, f: [usize; 2]) -> Option<Posture> {
        let m = self.space.max_switches;
        let d = POSTURES.map(|p| f[idx(p)].saturating_add(self.bwd[j][idx(p)]) <= m);
        match d {
            [true, false] => Some(Posture::Plus),
            [false, true] => Some(Posture::Minus),
            _ => None,
        }
    }

    /// Moves `first` past the fixed segments, counting their switches. Amortised O(1).
    fn advance(&mut self) {
        while self.first < self.space.n {
            let Some(p) = self.assign[self.first] else {
                break;
            };
            if self.first > 0 && self.assign[self.first - 1] != Some(p) {
                self.switches += 1;
            }
            self.first += 1;
        }
    }

    /// The current (propagated) partial sequence.
    pub(crate) fn assign(&self) -> &[Option<Posture>] {
        &self.assign
    }

    /// The first unfixed segment, `None` when the sequence is complete.
    pub(crate) fn position(&self) -> Option<usize> {
        (self.first < self.space.n).then_some(self.first)
    }

    /// Whether fixing the first unfixed segment to `p` leaves a completion.
    pub(crate) fn admits(&self, p: Posture) -> bool {
        let l = self.first;
        l < self.space.n
            && self.fwd[l][idx(p)].saturating_add(self.bwd[l][idx(p)]) <= self.space.max_switches
    }

    /// Walks `fwd` forward from the first unfixed segment fixed to `p`, up to the first
    /// segment whose values do not change; calls `visit(j, new fwd[j])` on each changed one.
    fn walk(&self, p: Posture, mut visit: impl FnMut(usize, [usize; 2])) {
        let l = self.first;
        let prev = (l > 0).then(|| self.fwd[l - 1]);
        let mut f = self.step(l, prev, Some(p));
        visit(l, f);
        for j in l + 1..self.space.n {
            f = self.step(j, Some(f), None);
            if f == self.fwd[j] {
                break;
            }
            visit(j, f);
        }
    }

    /// The propagated partial sequence with the first unfixed segment fixed to `p`
    /// ([`SearchSpace::propagate`] of it), without moving the dive. Requires
    /// [`Dive::admits`]`(p)`.
    pub(crate) fn branch(&self, p: Posture) -> Vec<Option<Posture>> {
        let mut a = self.assign.clone();
        self.walk(p, |j, f| a[j] = self.forced(j, f));
        a
    }

    /// The number of completions with the first unfixed segment fixed to `p`
    /// ([`SearchSpace::completion_count`] of [`Dive::branch`]).
    pub(crate) fn count(&self, p: Posture) -> u128 {
        let l = self.first;
        let Some(cum) = &self.cum else {
            return self.space.completion_count(&self.branch(p));
        };
        let used = self.switches + usize::from(l > 0 && self.assign[l - 1] != Some(p));
        let Some(r) = self.space.max_switches.checked_sub(used) else {
            return 0;
        };
        let width = cum.len() / self.space.n;
        cum[l * width + r.min(width - 1)][idx(p)]
    }

    /// Fixes the first unfixed segment to `p` (which [`Dive::admits`]) and propagates.
    pub(crate) fn fix(&mut self, p: Posture) {
        let mut changed = Vec::new();
        self.walk(p, |j, f| changed.push((j, f)));
        for (j, f) in changed {
            self.fwd[j] = f;
            self.assign[j] = self.forced(j, f);
        }
        self.advance();
    }

    /// Every segment's completion domain from the incremental tables (tests compare it with
    /// [`SearchSpace::completion_domains`]).
    #[cfg(test)]
    fn domains(&self) -> Vec<[bool; 2]> {
        let m = self.space.max_switches;
        (0..self.space.n)
            .map(|j| POSTURES.map(|p| self.fwd[j][idx(p)].saturating_add(self.bwd[j][idx(p)]) <= m))
            .collect()
    }

    /// The partial sequence, consuming the dive.
    pub(crate) fn into_assign(self) -> Vec<Option<Posture>> {
        self.assign
    }
}

/// Number of posture sequences of `n` segments allowed by `rules` (exact).
pub fn count_sequences(n: usize, rules: &SequenceRules) -> u128 {
    SearchSpace::from_rules(n, rules).count()
}

/// The posture sequences of `n` segments allowed by `rules`, in lexicographic order.
#[cfg(test)]
pub(crate) fn enumerate_sequences(n: usize, rules: &SequenceRules) -> Vec<Vec<Posture>> {
    SearchSpace::from_rules(n, rules).enumerate()
}

/// Whether `seq` satisfies `rules`.
#[cfg(test)]
pub(crate) fn rules_allow(seq: &[Posture], rules: &SequenceRules) -> bool {
    !seq.is_empty()
        && rules.start.is_none_or(|s| seq[0] == s)
        && rules.end.is_none_or(|e| seq[seq.len() - 1] == e)
        && rules
            .max_switches
            .is_none_or(|m| seq.windows(2).filter(|w| w[0] != w[1]).count() <= m)
}

/// Relative slack of the presolve's cone test: a posture is excluded only when it violates the
/// cone by more than this (times |F|), so presolve never removes a feasible posture.
pub(crate) const PRESOLVE_SLACK: f64 = 1e-9;

/// Presolve of posture-only constraints: the space of `rules`, restricted by
/// - attitude cones at instants whose acceleration the problem fixes (a waypoint with a given
///   acceleration; the first and last waypoint when their acceleration is `None`, i.e. 0;
///   an interval starting exactly at t = 0 with a hover start): there `F = m (a + g e3)` is
///   known and the cone `eta (F . u) >= |F| cos(theta)` decides the posture of the segment
///   owning the instant (both when `F = 0`);
/// - interior waypoints with a given acceleration other than `-g e3`: free fall is
///   impossible there, so the posture cannot switch.
///
/// Returns the space; an empty domain means the problem is infeasible.
pub(crate) fn presolve(problem: &Problem, rules: &SequenceRules) -> SearchSpace {
    let n = problem.segment_count();
    let mut space = SearchSpace::from_rules(n, rules);
    if n == 0 {
        return space;
    }
    let k = problem.waypoints.len() - 1;
    let g = problem.gravity;
    let accel = |i: usize| -> Option<[f64; 3]> {
        let w = &problem.waypoints[i];
        match w.acceleration {
            Some(a) => Some(a),
            None if i == 0 || i == k => Some([0.0; 3]),
            None => None,
        }
    };
    let apply = |space: &mut SearchSpace, seg: usize, a: [f64; 3], axis: [f64; 3], half: f64| {
        let f = [a[0], a[1], a[2] + g];
        let norm = vec3::norm(&f);
        let norm_u = vec3::norm(&axis);
        if !(norm > 0.0) || !(norm_u > 0.0) || !norm.is_finite() {
            return;
        }
        let dot = vec3::dot(&f, &axis) / norm_u;
        let c = half.cos();
        for p in POSTURES {
            if p.eta() * dot < norm * (c - PRESOLVE_SLACK) {
                space.forbid(seg, p);
            }
        }
    };
    for con in &problem.attitude {
        match con.when {
            AttitudeWhen::Waypoint(i) if i <= k => {
                if let Some(a) = accel(i) {
                    apply(&mut space, i.min(n - 1), a, con.axis, con.half_angle);
                }
            }
            AttitudeWhen::Interval { t0: 0.0, .. } => {
                if let Some(a) = accel(0) {
                    apply(&mut space, 0, a, con.axis, con.half_angle);
                }
            }
            _ => {}
        }
    }
    for i in 1..k {
        if let Some(a) = problem.waypoints[i].acceleration
            && (a[0] != 0.0 || a[1] != 0.0 || a[2] != -g)
        {
            space.no_switch[i] = true;
        }
    }
    space
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all_sequences(n: usize) -> Vec<Vec<Posture>> {
        (0..1usize << n)
            .map(|b| {
                (0..n)
                    .map(|j| {
                        if b >> (n - 1 - j) & 1 == 0 {
                            Posture::Plus
                        } else {
                            Posture::Minus
                        }
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn count_and_enumeration_match_brute_force() {
        for n in 1..=7 {
            for start in [None, Some(Posture::Plus), Some(Posture::Minus)] {
                for end in [None, Some(Posture::Plus), Some(Posture::Minus)] {
                    for max in [None, Some(0), Some(1), Some(2), Some(5)] {
                        let rules = SequenceRules {
                            start,
                            end,
                            max_switches: max,
                        };
                        let brute: Vec<_> = all_sequences(n)
                            .into_iter()
                            .filter(|s| rules_allow(s, &rules))
                            .collect();
                        assert_eq!(
                            count_sequences(n, &rules),
                            brute.len() as u128,
                            "{n} {rules:?}"
                        );
                        assert_eq!(enumerate_sequences(n, &rules), brute, "{n} {rules:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn completion_domains_match_brute_force() {
        let n = 5;
        let rules = SequenceRules {
            start: Some(Posture::Plus),
            end: None,
            max_switches: Some(2),
        };
        let mut space = SearchSpace::from_rules(n, &rules);
        space.no_switch[3] = true;
        space.forbid(4, Posture::Plus);
        let members: Vec<_> = all_sequences(n)
            .into_iter()
            .filter(|s| space.contains(s))
            .collect();
        assert_eq!(space.count(), members.len() as u128);
        assert_eq!(space.enumerate(), members);
        for mask in 0..3usize.pow(n as u32) {
            let partial: Vec<Option<Posture>> = (0..n)
                .map(|j| match mask / 3usize.pow(j as u32) % 3 {
                    0 => None,
                    1 => Some(Posture::Plus),
                    _ => Some(Posture::Minus),
                })
                .collect();
            let agree: Vec<_> = members
                .iter()
                .filter(|s| (0..n).all(|j| partial[j].is_none_or(|p| p == s[j])))
                .collect();
            let dom = space.completion_domains(&partial);
            assert_eq!(space.completion_count(&partial), agree.len() as u128);
            let listed = space.restricted(&partial).enumerate();
            assert_eq!(listed.iter().collect::<Vec<_>>(), agree);
            if agree.is_empty() {
                assert!(dom.is_none());
            } else {
                let dom = dom.unwrap();
                for j in 0..n {
                    for p in POSTURES {
                        assert_eq!(dom[j][idx(p)], agree.iter().any(|s| s[j] == p));
                    }
                }
            }
        }
    }

    /// Random spaces (switch budget, forbidden postures, waypoints without a switch) and
    /// random dives from random partial sequences: at every step the incremental domains,
    /// propagated assignment, branches and counts of [`Dive`] equal the from-scratch
    /// [`SearchSpace::completion_domains`], [`SearchSpace::propagate`] and
    /// [`SearchSpace::completion_count`] of the same partial sequence.
    #[test]
    fn dive_tables_match_recomputation_at_every_step() {
        let mut rng = crate::test_util::Rng(0x9e37_79b9_7f4a_7c15);
        let mut steps = 0;
        for _ in 0..3000 {
            let n = 1 + (rng.next_u64() % 14) as usize;
            let pick = |rng: &mut crate::test_util::Rng| match rng.next_u64() % 3 {
                0 => None,
                1 => Some(Posture::Plus),
                _ => Some(Posture::Minus),
            };
            let rules = SequenceRules {
                start: pick(&mut rng),
                end: pick(&mut rng),
                max_switches: (!rng.next_u64().is_multiple_of(4))
                    .then(|| (rng.next_u64() % 5) as usize),
            };
            let mut space = SearchSpace::from_rules(n, &rules);
            for j in 0..n {
                for p in POSTURES {
                    if rng.next() < 0.12 {
                        space.forbid(j, p);
                    }
                }
            }
            for i in 1..n {
                space.no_switch[i] |= rng.next() < 0.2;
            }
            let mut partial: Vec<Option<Posture>> = (0..n)
                .map(|_| {
                    if rng.next() < 0.2 {
                        pick(&mut rng)
                    } else {
                        None
                    }
                })
                .collect();
            let Some(mut dive) = Dive::new(&space, &partial) else {
                assert!(space.completion_domains(&partial).is_none());
                continue;
            };
            loop {
                steps += 1;
                let want = space.propagate(&partial).unwrap();
                assert_eq!(dive.assign(), &want[..], "{space:?} {partial:?}");
                assert_eq!(
                    Some(dive.domains()),
                    space.completion_domains(&partial),
                    "{space:?} {partial:?}"
                );
                let Some(l) = dive.position() else {
                    assert!(want.iter().all(Option::is_some));
                    break;
                };
                assert_eq!(want.iter().position(Option::is_none), Some(l));
                let mut ok = Vec::new();
                for p in POSTURES {
                    let mut a = want.clone();
                    a[l] = Some(p);
                    let prop = space.propagate(&a);
                    assert_eq!(dive.admits(p), prop.is_some(), "{space:?} {a:?}");
                    if let Some(prop) = prop {
                        assert_eq!(dive.branch(p), prop, "{space:?} {a:?}");
                        assert_eq!(dive.count(p), space.completion_count(&a), "{space:?} {a:?}");
                        ok.push(p);
                    }
                }
                let p = ok[(rng.next_u64() % ok.len() as u64) as usize];
                partial[l] = Some(p);
                dive.fix(p);
            }
        }
        assert!(steps > 3_000, "{steps}");
    }

    #[test]
    fn counts_are_exact_past_64_segments() {
        let free = SequenceRules::default();
        // Every sequence: 2^n, past u64 from 64 segments on.
        assert_eq!(count_sequences(64, &free), 1u128 << 64);
        assert_eq!(count_sequences(100, &free), 1u128 << 100);
        // At most one switch: the two constant sequences and 2 (n - 1) with one switch.
        let one = SequenceRules {
            max_switches: Some(1),
            ..SequenceRules::default()
        };
        assert_eq!(count_sequences(10_000, &one), 2 + 2 * 9_999);
        // At most two switches, start fixed: 1 + (n - 1) + C(n - 1, 2).
        let two = SequenceRules {
            start: Some(Posture::Plus),
            end: None,
            max_switches: Some(2),
        };
        let n = 200u128;
        assert_eq!(
            count_sequences(200, &two),
            1 + (n - 1) + (n - 1) * (n - 2) / 2
        );
        // Saturates instead of wrapping.
        assert_eq!(count_sequences(300, &free), u128::MAX);
    }
}
