//! Tests of the posture-sequence search: the core on synthetic oracles (against a brute-force
//! reference written here), and the real pipeline (TranslationProgram + flatness chain).
// A test's oracle is a closure whose type is spelled once, where it is built.
#![allow(clippy::type_complexity)]

use crate::model::mode::Posture;
use crate::model::problem::SequenceRules;
use crate::search::PlanOptions;
use crate::search::bnb::{self, CoreResult};
use crate::search::sequences::{SearchSpace, count_sequences, enumerate_sequences, rules_allow};
use crate::search::{SearchStats, Status};
use proptest::prelude::*;

use Posture::{Minus as M, Plus as P};

/// The core's options of these tests: the incumbent program on (the search's default turns it
/// on only with a limit).
fn core() -> PlanOptions {
    PlanOptions {
        milp_incumbent: Some(true),
        ..PlanOptions::default()
    }
}

fn pi(p: Posture) -> usize {
    if p == P { 0 } else { 1 }
}

/// A synthetic additive cost model: cost = base + sum_j seg[j][p_j] + sum of switch costs;
/// `None` entries are infeasible. Its relaxation (fixed parts + the cheapest choice of every
/// unfixed segment, switches only between two fixed neighbours) is a valid lower bound, with
/// the same structure as the real one (unfixed segments lose their constraints).
#[derive(Clone, Debug)]
struct Model {
    base: f64,
    seg: Vec<[Option<f64>; 2]>,
    /// switch[i] for waypoint i (0..=n): [+ -> -, - -> +].
    switch: Vec<[Option<f64>; 2]>,
    /// Sequences (as bit masks, bit j = segment j is '-') that are not flyable.
    unflyable_mod: u64,
}

impl Model {
    fn n(&self) -> usize {
        self.seg.len()
    }
    fn relax(&self, a: &[Option<Posture>]) -> Option<f64> {
        let mut c = self.base;
        for (j, x) in a.iter().enumerate() {
            match x {
                Some(p) => c += self.seg[j][pi(*p)]?,
                None => {
                    c += self.seg[j]
                        .iter()
                        .flatten()
                        .copied()
                        .min_by(|a, b| a.total_cmp(b))?
                }
            }
        }
        for i in 1..a.len() {
            if let (Some(p), Some(q)) = (a[i - 1], a[i])
                && p != q
            {
                c += self.switch[i][pi(p)]?;
            }
        }
        Some(c)
    }
    fn flyable(&self, s: &[Posture]) -> bool {
        if self.unflyable_mod == 0 {
            return true;
        }
        let mask: u64 = s
            .iter()
            .enumerate()
            .map(|(j, &p)| (pi(p) as u64) << j)
            .sum();
        // A deterministic pseudo-random subset of the sequences is not flyable.
        !((mask + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 59).is_multiple_of(self.unflyable_mod)
    }
}

fn run(
    model: &Model,
    space: &SearchSpace,
    exhaustive: bool,
    opts: &PlanOptions,
) -> CoreResult<f64, ()> {
    let relax = |a: &[Option<Posture>]| -> Result<Option<(f64, f64)>, crate::PlanError> {
        Ok(model.relax(a).map(|c| (c, c)))
    };
    let accept = |s: &[Posture], _: &f64| -> Result<Option<()>, crate::PlanError> {
        Ok(model.flyable(s).then_some(()))
    };
    if exhaustive {
        bnb::exhaustive(space, &relax, &accept, opts).unwrap()
    } else {
        bnb::branch_and_bound(space, &relax, &accept, opts).unwrap()
    }
}

/// Independent reference: every sequence of 2^n, filtered by the rules, the lead's tie rule
/// written out directly.
fn brute_force(model: &Model, rules: &SequenceRules) -> (Status, Option<(Vec<Posture>, f64)>) {
    let n = model.n();
    let mut feasible = false;
    let mut flyable: Vec<(Vec<Posture>, f64)> = Vec::new();
    for mask in 0..1u32 << n {
        let s: Vec<Posture> = (0..n)
            .map(|j| if mask >> (n - 1 - j) & 1 == 1 { M } else { P })
            .collect();
        if !rules_allow(&s, rules) {
            continue;
        }
        let a: Vec<Option<Posture>> = s.iter().copied().map(Some).collect();
        if let Some(c) = model.relax(&a) {
            feasible = true;
            if model.flyable(&s) {
                flyable.push((s, c));
            }
        }
    }
    let Some(cstar) = flyable.iter().map(|f| f.1).min_by(|a, b| a.total_cmp(b)) else {
        return (
            if feasible {
                Status::NotFlyable
            } else {
                Status::Infeasible
            },
            None,
        );
    };
    let best = flyable
        .into_iter()
        .filter(|f| (f.1 - cstar).abs() <= 1e-9 * f.1.abs().max(cstar.abs()))
        .min_by(|a, b| a.0.cmp(&b.0))
        .unwrap();
    (Status::Optimal, Some(best))
}

fn model_strategy(max_n: usize) -> impl Strategy<Value = (Model, SequenceRules)> {
    (3..=max_n).prop_flat_map(|n| {
        // Small integer costs make exact ties frequent (tests the tie rule).
        let cost = prop_oneof![4 => (0u32..4).prop_map(|c| Some(c as f64)), 1 => Just(None)];
        let seg = proptest::collection::vec([cost.clone(), cost.clone()], n);
        let sw = proptest::collection::vec([cost.clone(), cost], n + 1);
        let posture = prop_oneof![Just(None), Just(Some(P)), Just(Some(M))];
        let max = prop_oneof![Just(None), (0usize..4).prop_map(Some)];
        (seg, sw, 0u64..4, posture.clone(), posture, max, 0u32..3).prop_map(
            move |(seg, switch, unfly, start, end, max_switches, scale)| {
                let scale = [1.0, 1e3, 0.37][scale as usize];
                let seg = seg
                    .into_iter()
                    .map(|s| s.map(|c| c.map(|c| c * scale)))
                    .collect();
                let switch = switch
                    .into_iter()
                    .map(|s| s.map(|c| c.map(|c| c * scale)))
                    .collect();
                (
                    Model {
                        base: 10.0 * scale,
                        seg,
                        switch,
                        unflyable_mod: unfly,
                    },
                    SequenceRules {
                        start,
                        end,
                        max_switches,
                    },
                )
            },
        )
    })
}

fn same_answer(a: &CoreResult<f64, ()>, b: &CoreResult<f64, ()>) -> bool {
    a.status == b.status
        && a.best.as_ref().map(|x| (x.postures.clone(), x.cost))
            == b.best.as_ref().map(|x| (x.postures.clone(), x.cost))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, .. ProptestConfig::default() })]

    /// Branch-and-bound = exhaustive = brute force (status, sequence, cost, tie rule), with and
    /// without the MILP incumbent, on synthetic problems of 3 to 9 segments.
    #[test]
    fn synthetic_bnb_matches_exhaustive((model, rules) in model_strategy(9)) {
        let n = model.n();
        let space = SearchSpace::from_rules(n, &rules);
        let opts = core();
        let ex = run(&model, &space, true, &opts);
        let bb = run(&model, &space, false, &opts);
        let bb_plain = run(&model, &space, false, &PlanOptions { milp_incumbent: Some(false), ..opts.clone() });
        let (status, best) = brute_force(&model, &rules);
        prop_assert_eq!(&ex.status, &status);
        prop_assert_eq!(ex.best.as_ref().map(|b| (b.postures.clone(), b.cost)), best);
        prop_assert!(same_answer(&ex, &bb), "exhaustive {:?} vs bnb {:?}", ex.best.map(|b| b.postures), bb.best.map(|b| b.postures));
        prop_assert!(same_answer(&ex, &bb_plain));
        prop_assert_eq!(ex.stats.sequences, count_sequences(n, &rules));
        prop_assert_eq!(u128::from(ex.stats.nodes), ex.stats.sequences);
        // Solved once each (payloads kept for the acceptance checks, up to EXHAUSTIVE_KEEP).
        prop_assert_eq!(u128::from(ex.stats.qp_solves), ex.stats.sequences);
        // Never more work than exhaustive (beyond the slack), with or without the incumbent
        // program (whose own solves are not search work).
        let slack = bnb::BNB_OVERHEAD as u64;
        prop_assert!(bb_plain.stats.qp_solves <= ex.stats.qp_solves + slack, "{} > {} + {}", bb_plain.stats.qp_solves, ex.stats.qp_solves, slack);
        prop_assert!(bb.stats.qp_solves - bb.stats.heuristic_solves <= ex.stats.qp_solves + slack);
        if let Some(b) = &bb.best {
            prop_assert!(rules_allow(&b.postures, &rules));
            let lb = bb.stats.lower_bound.unwrap();
            prop_assert!(lb <= b.cost && bnb::costs_equal(lb, b.cost));
        }
    }
}

/// The statistics that must not depend on the machine: all but the time and the thread
/// count.
fn stats_without_time(s: &SearchStats) -> SearchStats {
    SearchStats {
        seconds: 0.0,
        threads: 0,
        ..s.clone()
    }
}

/// A 14-segment synthetic problem with continuous costs (no ties) and a few non-flyable
/// sequences.
fn big_model(n: usize, seed: u64) -> Model {
    let mut rng = crate::test_util::Rng(seed | 1);
    let mut next = move || rng.next();
    let seg = (0..n)
        .map(|_| [Some(next() * 3.0), Some(next() * 3.0)])
        .collect();
    let switch = (0..=n)
        .map(|_| [Some(1.0 + next() * 4.0), Some(1.0 + next() * 4.0)])
        .collect();
    Model {
        base: 50.0,
        seg,
        switch,
        unflyable_mod: 3,
    }
}

#[test]
fn threads_do_not_change_answer_or_statistics() {
    let model = big_model(14, 7);
    let rules = SequenceRules {
        start: Some(P),
        end: None,
        max_switches: Some(6),
    };
    let space = SearchSpace::from_rules(14, &rules);
    for exhaustive in [false, true] {
        let one = run(
            &model,
            &space,
            exhaustive,
            &PlanOptions {
                threads: 1,
                ..core()
            },
        );
        let two = run(
            &model,
            &space,
            exhaustive,
            &PlanOptions {
                threads: 2,
                ..core()
            },
        );
        let dflt = run(
            &model,
            &space,
            exhaustive,
            &PlanOptions {
                threads: 0,
                ..core()
            },
        );
        assert!(same_answer(&one, &two) && same_answer(&one, &dflt));
        assert_eq!(
            stats_without_time(&one.stats),
            stats_without_time(&two.stats)
        );
        assert_eq!(
            stats_without_time(&one.stats),
            stats_without_time(&dflt.stats)
        );
        assert!(one.best.is_some());
    }
}

#[test]
fn synthetic_bnb_solves_far_fewer_relaxations() {
    for (n, seed) in [(12, 1), (14, 2), (16, 3)] {
        let model = big_model(n, seed);
        let space = SearchSpace::from_rules(n, &SequenceRules::default());
        let ex = run(&model, &space, true, &core());
        let bb = run(&model, &space, false, &core());
        assert!(same_answer(&ex, &bb));
        assert_eq!(ex.stats.qp_solves, 1 << n);
        assert!(
            bb.stats.qp_solves * 20 <= ex.stats.qp_solves,
            "n={n}: {} vs {}",
            bb.stats.qp_solves,
            ex.stats.qp_solves
        );
    }
}

#[test]
fn node_limit_reports_a_proven_gap() {
    let model = big_model(14, 5);
    let space = SearchSpace::from_rules(14, &SequenceRules::default());
    let full = run(&model, &space, false, &core());
    let opt = full.best.as_ref().unwrap().cost;
    for limit in [1, 5, 20, 60] {
        let r = run(
            &model,
            &space,
            false,
            &PlanOptions {
                node_limit: Some(limit),
                ..core()
            },
        );
        match r.status {
            Status::LimitReached => {
                let gap = r.stats.gap.unwrap();
                let lb = r.stats.lower_bound.unwrap();
                assert!(
                    lb <= opt * (1.0 + 1e-12),
                    "lower bound {lb} above optimum {opt}"
                );
                if let Some(b) = &r.best {
                    assert!(b.cost >= opt - 1e-12);
                    assert!((b.cost - lb - gap).abs() <= 1e-9 * b.cost);
                } else {
                    assert!(gap.is_infinite());
                }
                assert!(r.stats.nodes as usize <= limit + 2 * bnb::BATCH);
            }
            Status::Optimal => assert!(same_answer(&r, &full)),
            ref s => panic!("unexpected {s:?}"),
        }
    }
}

#[test]
fn rules_admitting_nothing_are_infeasible_without_solves() {
    let model = big_model(5, 1);
    let rules = SequenceRules {
        start: Some(P),
        end: Some(M),
        max_switches: Some(0),
    };
    assert_eq!(count_sequences(5, &rules), 0);
    let space = SearchSpace::from_rules(5, &rules);
    for exhaustive in [false, true] {
        let r = run(&model, &space, exhaustive, &core());
        assert_eq!(r.status, Status::Infeasible);
        assert_eq!(r.stats.qp_solves, 0);
        assert!(r.best.is_none());
    }
}

#[test]
fn not_flyable_when_every_feasible_sequence_is_rejected() {
    let mut model = big_model(4, 9);
    model.unflyable_mod = 1; // every sequence rejected
    let space = SearchSpace::from_rules(4, &SequenceRules::default());
    for exhaustive in [false, true] {
        let r = run(&model, &space, exhaustive, &core());
        assert_eq!(r.status, Status::NotFlyable);
        assert_eq!(r.stats.rejected, 16);
        assert_eq!(r.stats.lower_bound, None);
    }
}

#[test]
fn counting_matches_brute_force_and_rules_are_respected() {
    for n in 1..=8usize {
        for start in [None, Some(P), Some(M)] {
            for end in [None, Some(P), Some(M)] {
                for max_switches in [None, Some(0), Some(1), Some(3)] {
                    let rules = SequenceRules {
                        start,
                        end,
                        max_switches,
                    };
                    let mut brute = 0u64;
                    for mask in 0..1u32 << n {
                        let s: Vec<Posture> = (0..n)
                            .map(|j| if mask >> j & 1 == 1 { M } else { P })
                            .collect();
                        let sw = s.windows(2).filter(|w| w[0] != w[1]).count();
                        if start.is_none_or(|p| s[0] == p)
                            && end.is_none_or(|p| s[n - 1] == p)
                            && max_switches.is_none_or(|m| sw <= m)
                        {
                            brute += 1;
                        }
                    }
                    assert_eq!(count_sequences(n, &rules), u128::from(brute));
                    let list = enumerate_sequences(n, &rules);
                    assert_eq!(list.len() as u64, brute);
                    assert!(
                        list.windows(2).all(|w| w[0] < w[1]),
                        "enumeration not in lexicographic order"
                    );
                    for s in &list {
                        assert!(start.is_none_or(|p| s[0] == p));
                        assert!(end.is_none_or(|p| s[n - 1] == p));
                        assert!(
                            max_switches.is_none_or(|m| s
                                .windows(2)
                                .filter(|w| w[0] != w[1])
                                .count()
                                <= m)
                        );
                    }
                }
            }
        }
    }
}

/// The MILP incumbent changes the work, never the answer. (Run with `--nocapture` for the
/// node counts with and without it.)
#[test]
fn milp_incumbent_changes_work_not_answer() {
    for (n, seed) in [(8, 11), (12, 12), (16, 13)] {
        let model = big_model(n, seed);
        let space = SearchSpace::from_rules(
            n,
            &SequenceRules {
                start: Some(P),
                end: Some(P),
                max_switches: Some(4),
            },
        );
        let with = run(&model, &space, false, &core());
        let without = run(
            &model,
            &space,
            false,
            &PlanOptions {
                milp_incumbent: Some(false),
                ..core()
            },
        );
        assert!(same_answer(&with, &without));
        eprintln!(
            "n={n}: with MILP nodes {} qp {} (heuristic {}, seeded {}), without nodes {} qp {}",
            with.stats.nodes,
            with.stats.qp_solves,
            with.stats.heuristic_solves,
            with.stats.incumbent_from_milp,
            without.stats.nodes,
            without.stats.qp_solves
        );
    }
}

/// The incumbent program's budget (`bnb::MilpBudget`): past `max_estimates` estimate solves
/// it is skipped (no heuristic solve, no seeded incumbent), and the search still certifies the
/// brute-force answer, or, under a node limit, reports `limit_reached` with a flyable
/// incumbent found by a dive and a finite gap.
#[test]
fn the_incumbent_program_is_skipped_past_its_estimate_budget() {
    let n = 16;
    let model = big_model(n, 13);
    let rules = SequenceRules {
        start: Some(P),
        end: Some(P),
        max_switches: Some(4),
    };
    let space = SearchSpace::from_rules(n, &rules);
    let relax = |a: &[Option<Posture>]| -> Result<Option<(f64, f64)>, crate::PlanError> {
        Ok(model.relax(a).map(|c| (c, c)))
    };
    let accept = |s: &[Posture], _: &f64| -> Result<Option<()>, crate::PlanError> {
        Ok(model.flyable(s).then_some(()))
    };
    let capped = |opts: &PlanOptions, cap: usize| {
        bnb::branch_and_bound_capped(&space, &relax, &accept, opts, cap).unwrap()
    };
    // At most 2 posture estimates per segment and 2 switch estimates per interior waypoint.
    let full = capped(&core(), 4 * n);
    assert!(full.stats.heuristic_solves > 0, "{:?}", full.stats);
    let skipped = capped(&core(), 1);
    assert_eq!(skipped.stats.heuristic_solves, 0, "{:?}", skipped.stats);
    assert!(!skipped.stats.incumbent_from_milp);
    assert!(same_answer(&full, &skipped));
    let (status, best) = brute_force(&model, &rules);
    assert_eq!(skipped.status, status);
    let found = skipped
        .best
        .as_ref()
        .map(|b| (b.postures.clone(), b.payload));
    assert_eq!(found.as_ref().map(|f| &f.0), best.as_ref().map(|b| &b.0));
    // Under node limits: once a dive found a flyable leaf, `limit_reached` with it and a
    // valid gap (the optimum lies within it).
    let opt = best.unwrap().1;
    let mut with_incumbent = 0;
    for limit in 1..skipped.stats.nodes as usize {
        let limited = PlanOptions {
            node_limit: Some(limit),
            ..core()
        };
        let r = capped(&limited, 1);
        assert_eq!(r.stats.heuristic_solves, 0);
        assert_eq!(r.status, Status::LimitReached, "{limit}: {:?}", r.stats);
        if let Some(b) = &r.best {
            assert!(model.flyable(&b.postures) && rules_allow(&b.postures, &rules));
            let gap = r.stats.gap.unwrap();
            assert!(gap.is_finite() && b.payload - gap <= opt + 1e-9 && b.payload >= opt - 1e-9);
            with_incumbent += 1;
        }
    }
    assert!(with_incumbent > 0, "no limited run had an incumbent");
}

/// The time rule of the budget: the estimates, projected at the root's solve time per
/// solve and `threads` at a time, may take at most `MILP_TIME_SHARE` of the time limit.
#[test]
fn the_incumbent_budget_projects_estimates_against_the_time_limit() {
    let budget = |time_limit| bnb::MilpBudget {
        on: true,
        max_estimates: 1000,
        time_limit,
        threads: 2,
    };
    assert!(budget(None).affords(1000, 1e9));
    assert!(!budget(None).affords(1001, 0.0));
    // 400 estimates of 0.01 s on 2 threads: 2 s, against a quarter of the limit.
    let share = bnb::MILP_TIME_SHARE;
    assert!(budget(Some(2.0 / share)).affords(400, 0.01));
    assert!(!budget(Some(1.9 / share)).affords(400, 0.01));
}

// ---------------------------------------------------------------------------------------
// Solver failures inside the search: an oracle that fails (PlanError::Solver) on chosen
// partial sequences (relaxation) or sequences (acceptance).
// ---------------------------------------------------------------------------------------

type FailRelax<'a> = &'a (dyn Fn(&[Option<Posture>]) -> bool + Sync);
type FailAccept<'a> = &'a (dyn Fn(&[Posture]) -> bool + Sync);

fn run_failing(
    model: &Model,
    space: &SearchSpace,
    exhaustive: bool,
    opts: &PlanOptions,
    fail_relax: FailRelax<'_>,
    fail_accept: FailAccept<'_>,
) -> CoreResult<f64, ()> {
    let relax = |a: &[Option<Posture>]| -> Result<Option<(f64, f64)>, crate::PlanError> {
        if fail_relax(a) {
            return Err(crate::PlanError::Solver("synthetic failure".into()));
        }
        Ok(model.relax(a).map(|c| (c, c)))
    };
    let accept = |s: &[Posture], _: &f64| -> Result<Option<()>, crate::PlanError> {
        if fail_accept(s) {
            return Err(crate::PlanError::Solver(
                "synthetic acceptance failure".into(),
            ));
        }
        Ok(model.flyable(s).then_some(()))
    };
    if exhaustive {
        bnb::exhaustive(space, &relax, &accept, opts).unwrap()
    } else {
        bnb::branch_and_bound(space, &relax, &accept, opts).unwrap()
    }
}

fn seq(s: &str) -> Vec<Posture> {
    s.chars().map(|c| if c == '+' { P } else { M }).collect()
}

fn is_full(a: &[Option<Posture>], s: &[Posture]) -> bool {
    a.len() == s.len() && a.iter().zip(s).all(|(x, y)| *x == Some(*y))
}

/// Five segments, `+` free and `-` costing 1 (segment 4: 5), switches 0.5: the optimum is
/// `+++++` (cost 10), then `-++++` (11.5); `++++-` costs 15.5.
fn five() -> Model {
    Model {
        base: 10.0,
        seg: vec![
            [Some(0.0), Some(1.0)],
            [Some(0.0), Some(1.0)],
            [Some(0.0), Some(1.0)],
            [Some(0.0), Some(1.0)],
            [Some(0.0), Some(5.0)],
        ],
        switch: vec![[Some(0.5), Some(0.5)]; 6],
        unflyable_mod: 0,
    }
}

fn never(_: &[Posture]) -> bool {
    false
}

/// A failed sequence that cannot beat the answer: still certified optimal, the failure is
/// recorded with a valid bound above the optimum.
#[test]
fn failure_on_a_costly_sequence_keeps_the_answer_certified() {
    let model = five();
    let space = SearchSpace::from_rules(5, &SequenceRules::default());
    let target = seq("++++-");
    let fail = |a: &[Option<Posture>]| is_full(a, &target);
    for exhaustive in [false, true] {
        // Without the incumbent program the search creates the failing leaf (its parent's
        // bound is the optimum) before any incumbent exists.
        let opts = PlanOptions {
            milp_incumbent: Some(false),
            ..core()
        };
        let r = run_failing(&model, &space, exhaustive, &opts, &fail, &never);
        assert_eq!(r.status, Status::Optimal, "exhaustive {exhaustive}");
        let best = r.best.as_ref().unwrap();
        assert_eq!(best.postures, seq("+++++"));
        assert_eq!(best.cost, 10.0);
        assert_eq!(r.stats.failed, 1);
        assert_eq!(r.stats.gap, Some(0.0));
        assert_eq!(r.stats.lower_bound, Some(10.0));
        assert_eq!(r.failures.len(), 1);
        let f = &r.failures[0];
        assert_eq!(f.sequence, target);
        // Valid (at most the true cost 15.5) and above the optimum: relaxations with one
        // segment unfixed (e.g. the first: 10 + 5 + 0.5).
        assert!(
            f.bound <= 15.5 && bnb::prunable(f.bound, 10.0),
            "bound {}",
            f.bound
        );
        // With the incumbent program: same answer.
        let r = run_failing(&model, &space, exhaustive, &core(), &fail, &never);
        assert_eq!(r.status, Status::Optimal);
        assert_eq!(r.best.unwrap().postures, seq("+++++"));
    }
}

/// A leaf solve interrupted by the time limit keeps its parent's bound: no fallback
/// relaxation is tried for it (each would be interrupted too), unlike another failure.
#[test]
fn an_interrupted_leaf_keeps_its_parents_bound_without_fallback_solves() {
    let model = five();
    let space = SearchSpace::from_rules(5, &SequenceRules::default());
    let target = seq("++++-");
    let opts = PlanOptions {
        milp_incumbent: Some(false),
        ..core()
    };
    let run_with = |failure: crate::PlanError| {
        let relax = |a: &[Option<Posture>]| -> Result<Option<(f64, f64)>, crate::PlanError> {
            if is_full(a, &target) {
                return Err(failure.clone());
            }
            Ok(model.relax(a).map(|c| (c, c)))
        };
        let accept = |s: &[Posture], _: &f64| -> Result<Option<()>, crate::PlanError> {
            Ok(model.flyable(s).then_some(()))
        };
        bnb::branch_and_bound(&space, &relax, &accept, &opts).unwrap()
    };
    let other = run_with(crate::PlanError::Solver("synthetic failure".into()));
    // The same words as a solver's message are not an interruption: only the variant is.
    let same_words = run_with(crate::PlanError::Solver(
        crate::numerics::deadline::INTERRUPTED.into(),
    ));
    assert_eq!(same_words.stats.qp_solves, other.stats.qp_solves);
    assert_eq!(same_words.failures[0].bound, other.failures[0].bound);
    let cut = run_with(crate::PlanError::Interrupted);
    assert_eq!(other.status, Status::Optimal);
    // The other failure's bound comes from the one-unfixed relaxations (above 10).
    assert!(bnb::prunable(other.failures[0].bound, 10.0));
    // The interrupted one keeps its parent's ("++++?": 10), which cannot certify the answer.
    assert_eq!(cut.failures.len(), 1);
    assert_eq!(cut.failures[0].sequence, target);
    assert_eq!(
        cut.failures[0].message,
        crate::numerics::deadline::INTERRUPTED
    );
    assert_eq!(
        cut.failures[0].bound,
        model
            .relax(&[Some(P), Some(P), Some(P), Some(P), None])
            .unwrap()
    );
    assert_eq!(cut.status, Status::LimitReached);
    assert_eq!(cut.best.unwrap().postures, seq("+++++"));
    // The 5 one-unfixed fallback solves were not made.
    assert!(
        cut.stats.qp_solves + 5 <= other.stats.qp_solves,
        "{:?} vs {:?}",
        cut.stats,
        other.stats
    );
}

/// A failure on the optimum itself: the answer cannot be certified. Both methods return the
/// best sequence they could evaluate with `LimitReached` and the gap to the failed
/// sequence's bound (a valid bound: at most its true cost).
#[test]
fn failure_on_the_optimum_is_reported_uncertified() {
    let model = five();
    let space = SearchSpace::from_rules(5, &SequenceRules::default());
    let target = seq("+++++");
    let fail = |a: &[Option<Posture>]| is_full(a, &target);
    for exhaustive in [false, true] {
        for milp in [false, true] {
            let opts = PlanOptions {
                milp_incumbent: Some(milp),
                ..core()
            };
            let r = run_failing(&model, &space, exhaustive, &opts, &fail, &never);
            let (Status::LimitReached, Some(gap)) = (r.status, r.stats.gap) else {
                panic!("exhaustive {exhaustive}: {:?}", r.status)
            };
            let best = r.best.as_ref().unwrap();
            // The cheapest sequence that could be solved (ties: lexicographic).
            assert_eq!(best.postures, seq("-++++"));
            assert_eq!(best.cost, 11.5);
            // The failed optimum's relaxations with one segment unfixed all cost 10.
            assert_eq!(r.stats.lower_bound, Some(10.0));
            assert_eq!(gap, 1.5);
            assert_eq!(r.stats.gap, Some(1.5));
            assert!(r.stats.failed >= 1);
            assert_eq!(r.failures.len(), 1);
            assert_eq!(r.failures[0].sequence, target);
            assert_eq!(r.failures[0].bound, 10.0);
        }
    }
}

/// Acceptance (flatness chain) failing on the optimum: its cost is known and bounds it.
#[test]
fn acceptance_failure_on_the_optimum_is_bounded_by_its_cost() {
    let model = five();
    let space = SearchSpace::from_rules(5, &SequenceRules::default());
    let target = seq("+++++");
    let no = |_: &[Option<Posture>]| false;
    let fail = |s: &[Posture]| s == target.as_slice();
    for exhaustive in [false, true] {
        let r = run_failing(&model, &space, exhaustive, &core(), &no, &fail);
        assert_eq!((r.status, r.stats.gap), (Status::LimitReached, Some(1.5)));
        assert_eq!(r.best.as_ref().unwrap().postures, seq("-++++"));
        assert_eq!(r.stats.lower_bound, Some(10.0));
        assert_eq!(r.stats.failed, 1);
        assert_eq!(r.failures[0].bound, 10.0);
    }
}

/// Failures on interior nodes (branch-and-bound searches below them with the parent's bound)
/// and on the root: the answer is still exact and certified.
#[test]
fn failed_interior_nodes_and_root_are_searched_below() {
    let model = big_model(10, 11);
    let space = SearchSpace::from_rules(10, &SequenceRules::default());
    let reference = run(&model, &space, true, &core());
    let partial = |a: &[Option<Posture>]| a.iter().any(|x| x.is_none());
    let root = |a: &[Option<Posture>]| a.iter().all(|x| x.is_none());
    let depth3 = |a: &[Option<Posture>]| a.iter().filter(|x| x.is_some()).count() == 3;
    for fail in [&partial as FailRelax<'_>, &root, &depth3] {
        for milp in [false, true] {
            let opts = PlanOptions {
                milp_incumbent: Some(milp),
                ..core()
            };
            let r = run_failing(&model, &space, false, &opts, fail, &never);
            assert!(r.stats.failed > 0);
            assert!(r.failures.is_empty());
            assert!(
                same_answer(&r, &reference),
                "{:?} vs {:?}",
                r.status,
                reference.status
            );
            assert_eq!(r.stats.gap, Some(0.0));
        }
    }
}

/// Every relaxation with a fixed segment fails: exhaustive bounds each sequence by the root
/// (the deepest prefix that solves) and cannot certify anything; when the root fails too,
/// there is no bound at all.
#[test]
fn no_bound_at_all_is_reported_honestly() {
    let model = five();
    let space = SearchSpace::from_rules(5, &SequenceRules::default());
    let fixed = |a: &[Option<Posture>]| a.iter().any(|x| x.is_some());
    let all = |_: &[Option<Posture>]| true;
    for exhaustive in [false, true] {
        let r = run_failing(&model, &space, exhaustive, &core(), &fixed, &never);
        assert_eq!(
            (r.status, r.stats.gap),
            (Status::LimitReached, Some(f64::INFINITY))
        );
        assert!(r.best.is_none());
        assert_eq!(r.stats.lower_bound, Some(10.0));
        assert_eq!(r.failures.len(), 32);
        assert!(r.failures.iter().all(|f| f.bound == 10.0));
        let r = run_failing(&model, &space, exhaustive, &core(), &all, &never);
        assert_eq!(
            (r.status, r.stats.gap),
            (Status::LimitReached, Some(f64::INFINITY))
        );
        assert_eq!(r.stats.lower_bound, None);
        assert!(r.failures.iter().all(|f| f.bound == f64::NEG_INFINITY));
    }
}

/// A relaxation of a failed sequence proven infeasible makes the failure harmless: counted
/// infeasible, not a failure. Segment 3 cannot fly '-'; every complete sequence with a '-'
/// there fails (exhaustive solves them all): its relaxations with another segment unfixed
/// are infeasible.
#[test]
fn failed_sequence_with_an_infeasible_relaxation_is_infeasible() {
    let mut model = five();
    model.seg[3][1] = None;
    let space = SearchSpace::from_rules(5, &SequenceRules::default());
    let fail = |a: &[Option<Posture>]| a.iter().all(|x| x.is_some()) && a[3] == Some(M);
    for exhaustive in [false, true] {
        let r = run_failing(&model, &space, exhaustive, &core(), &fail, &never);
        assert_eq!(r.status, Status::Optimal);
        assert_eq!(r.best.unwrap().postures, seq("+++++"));
        assert!(r.failures.is_empty(), "{:?}", r.failures);
        if exhaustive {
            assert_eq!(r.stats.failed, 16);
            assert_eq!(r.stats.infeasible, 16);
        }
    }
}

/// The status message names the failures and says the answer is not certified.
#[test]
fn uncertified_message_names_the_failure() {
    use crate::search::SearchResult;
    let failure = bnb::LeafFailure {
        sequence: seq("+-"),
        bound: 3.0,
        message: "almost solved".into(),
    };
    let r = SearchResult {
        status: Status::LimitReached,
        best: None,
        stats: SearchStats {
            gap: Some(f64::INFINITY),
            failed: 2,
            ..SearchStats::default()
        },
        failures: vec![failure],
    };
    assert_eq!(r.uncertified().len(), 1);
    let m = r.message();
    assert!(
        m.starts_with("not certified: 2 solver failure(s) (first on +-: almost solved)"),
        "{m}"
    );
    assert!(m.contains("no flyable sequence found"), "{m}");
    let limit = SearchResult {
        failures: vec![],
        ..r
    };
    assert!(
        limit.message().starts_with("search limit reached"),
        "{}",
        limit.message()
    );
}

fn hash_assign(a: &[Option<Posture>], salt: u64) -> u64 {
    let mut h = salt.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xA5A5;
    for x in a {
        let v = match x {
            None => 1,
            Some(P) => 2,
            Some(M) => 3,
        };
        h = (h ^ v).wrapping_mul(0x100_0000_01B3);
        h ^= h >> 29;
    }
    h
}

/// Failures do not make the search depend on the thread count: same answer, statistics and
/// failure list for 1, 2 and the default pool.
#[test]
fn failures_are_thread_independent() {
    let model = big_model(12, 7);
    let space = SearchSpace::from_rules(12, &SequenceRules::default());
    let fail = |a: &[Option<Posture>]| hash_assign(a, 3).is_multiple_of(4);
    let accept_fail = |s: &[Posture]| s[11] == M && s[10] == P;
    for exhaustive in [false, true] {
        let runs: Vec<_> = [1, 2, 0]
            .into_iter()
            .map(|threads| {
                let opts = PlanOptions { threads, ..core() };
                run_failing(&model, &space, exhaustive, &opts, &fail, &accept_fail)
            })
            .collect();
        assert!(runs[0].stats.failed > 0);
        for r in &runs[1..] {
            assert!(same_answer(&runs[0], r));
            assert_eq!(
                stats_without_time(&runs[0].stats),
                stats_without_time(&r.stats)
            );
            assert_eq!(runs[0].failures, r.failures);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, .. ProptestConfig::default() })]

    /// Random failures (relaxations and acceptance checks): both methods stay sound. A
    /// certified answer (optimal, infeasible, not flyable) is the brute-force answer; an
    /// uncertified one is a flyable allowed sequence with a lower bound at most the true
    /// optimum; every failure's bound is at most its sequence's true cost.
    #[test]
    fn random_failures_never_give_a_wrong_certified_answer(
        (model, rules) in model_strategy(7),
        salt in any::<u64>(),
        modulus in prop_oneof![Just(2u64), Just(3), Just(5), Just(13)],
        accept_fails in any::<bool>(),
    ) {
        let n = model.n();
        let space = SearchSpace::from_rules(n, &rules);
        let fail_relax = |a: &[Option<Posture>]| hash_assign(a, salt).is_multiple_of(modulus);
        let fail_accept = |s: &[Posture]| {
            let a: Vec<Option<Posture>> = s.iter().copied().map(Some).collect();
            accept_fails && hash_assign(&a, salt ^ 1).is_multiple_of(3)
        };
        let (truth, best) = brute_force(&model, &rules);
        for exhaustive in [false, true] {
            for milp in [false, true] {
                let opts = PlanOptions { milp_incumbent: Some(milp), ..core() };
                let r = run_failing(&model, &space, exhaustive, &opts, &fail_relax, &fail_accept);
                for f in &r.failures {
                    prop_assert!(rules_allow(&f.sequence, &rules));
                    let a: Vec<Option<Posture>> = f.sequence.iter().copied().map(Some).collect();
                    if let Some(c) = model.relax(&a) {
                        prop_assert!(f.bound <= c + 1e-9 * c.abs(), "bound {} > cost {}", f.bound, c);
                    }
                }
                prop_assert!(r.stats.failed as usize >= r.failures.len());
                match r.status {
                    Status::LimitReached => {
                        let gap = r.stats.gap.unwrap();
                        prop_assert!(r.stats.failed > 0);
                        prop_assert!(!r.failures.is_empty());
                        if let Some(b) = &r.best {
                            prop_assert!(rules_allow(&b.postures, &rules) && model.flyable(&b.postures));
                            let (_, opt) = best.clone().expect("a flyable sequence exists");
                            prop_assert!(b.cost >= opt - 1e-9);
                            let lb = r.stats.lower_bound.unwrap_or(f64::NEG_INFINITY);
                            prop_assert!(lb <= opt + 1e-9 * opt.abs(), "lower bound {} > optimum {}", lb, opt);
                            prop_assert!(gap.is_infinite() || (b.cost - lb - gap).abs() <= 1e-9 * b.cost.abs());
                        } else {
                            prop_assert!(gap.is_infinite());
                        }
                    }
                    ref s => {
                        prop_assert_eq!(s, &truth);
                        prop_assert_eq!(r.best.as_ref().map(|b| (b.postures.clone(), b.cost)), best.clone());
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// The real pipeline: TranslationProgram (relaxation) and the flatness chain (flyability).
// ---------------------------------------------------------------------------------------

mod real {
    use super::*;
    use crate::PlanError;
    use crate::flatness::walk::validate_trajectory;
    use crate::model::graph::{ModeGraph, validate_walk};
    use crate::model::problem::{
        AttitudeConstraint, AttitudeWhen, Problem, SearchMethod, Timing, Waypoint,
    };
    use crate::search::{PlanOptions, search};
    use crate::translation::{Outcome, TranslationProgram};
    use std::collections::HashMap;
    use std::sync::Mutex;

    /// A random planar-ish problem: `n` segments, waypoints in a 2 m box, durations 0.7-1.2 s,
    /// random attitude cones at waypoints and on intervals.
    pub(super) fn random_problem(n: usize, seed: u64) -> Problem {
        let mut rng =
            crate::test_util::Rng(seed.wrapping_mul(0x2545_F491_4F6C_DD1D).wrapping_add(1));
        let mut next = move || rng.next();
        let waypoints: Vec<Waypoint> = (0..=n)
            .map(|j| {
                Waypoint::at([
                    0.2 * (next() - 0.5),
                    0.7 * j as f64 + 0.3 * next(),
                    1.2 * next(),
                ])
            })
            .collect();
        let durations: Vec<f64> = (0..n).map(|_| 0.7 + 0.5 * next()).collect();
        let end: f64 = durations.iter().sum();
        let mut p = Problem::new(
            &format!("random-{n}-{seed}"),
            waypoints,
            Timing::Durations(durations),
        );
        let ncones = (next() * 4.0) as usize;
        for _ in 0..ncones {
            let axis = match (next() * 5.0) as usize {
                0 => [0.0, 0.0, -1.0],
                1 => [0.0, 0.0, 1.0],
                2 => [0.0, 1.0, 0.0],
                3 => [0.0, -1.0, 0.0],
                _ => {
                    let v = [next() - 0.5, next() - 0.5, next() - 0.5];
                    let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-3);
                    [v[0] / l, v[1] / l, v[2] / l]
                }
            };
            let half_angle = (30.0 + 60.0 * next()).to_radians();
            let when = if next() < 0.7 {
                AttitudeWhen::Waypoint(1 + (next() * (n - 1) as f64) as usize)
            } else {
                let t0 = next() * end * 0.8;
                AttitudeWhen::Interval {
                    t0,
                    t1: (t0 + 0.3).min(end),
                    samples: 2 + (next() * 3.0) as usize,
                }
            };
            p.attitude.push(AttitudeConstraint {
                axis,
                half_angle,
                when,
            });
        }
        p
    }

    type Table = Mutex<HashMap<Vec<Option<Posture>>, Option<f64>>>;

    /// Relaxation through the real program, memoised (the relaxation does not depend on the
    /// rules, so several rule sets share it). Solver failures are reported as `Err`.
    fn memo_relax<'a>(
        program: &'a TranslationProgram,
        table: &'a Table,
    ) -> impl Fn(&[Option<Posture>]) -> Result<Option<(f64, f64)>, PlanError> + Sync + 'a {
        move |a: &[Option<Posture>]| {
            if let Some(c) = table.lock().unwrap().get(a) {
                return Ok(c.map(|c| (c, c)));
            }
            let c = match program.solve(a)? {
                Outcome::Solved(t) => Some(t.cost),
                Outcome::Infeasible => None,
            };
            table.lock().unwrap().insert(a.to_vec(), c);
            Ok(c.map(|c| (c, c)))
        }
    }

    /// Two searches of the same problem agree: certified answers (no limit; a solver failure
    /// that could hide a better sequence gives `LimitReached`) are identical (sequence, cost
    /// within 1e-7 relative); an uncertified one brackets the other's optimum.
    fn agree<R>(
        ex: &CoreResult<f64, R>,
        bb: &CoreResult<f64, R>,
        rules: &SequenceRules,
    ) -> Result<(), TestCaseError> {
        let certified = |r: &CoreResult<f64, R>| !matches!(r.status, Status::LimitReached);
        for r in [ex, bb] {
            if let Some(b) = &r.best {
                prop_assert!(rules_allow(&b.postures, rules));
            }
            prop_assert!(certified(r) || r.stats.failed > 0);
        }
        match (certified(ex), certified(bb)) {
            (true, true) => {
                prop_assert_eq!(&ex.status, &bb.status);
                match (&ex.best, &bb.best) {
                    (Some(a), Some(b)) => {
                        prop_assert_eq!(&a.postures, &b.postures);
                        prop_assert!((a.cost - b.cost).abs() <= 1e-7 * a.cost.abs());
                    }
                    (None, None) => {}
                    _ => prop_assert!(false, "one method found a sequence, the other not"),
                }
            }
            (true, false) | (false, true) => {
                let (c, u) = if certified(ex) { (ex, bb) } else { (bb, ex) };
                if let Some(opt) = c.best.as_ref().map(|b| b.cost) {
                    if let Some(b) = &u.best {
                        prop_assert!(b.cost >= opt * (1.0 - 1e-7));
                    }
                    if let Some(lb) = u.stats.lower_bound {
                        prop_assert!(lb <= opt * (1.0 + 1e-7) + 1e-9);
                    }
                }
            }
            (false, false) => {}
        }
        Ok(())
    }

    fn rules_strategy() -> impl Strategy<Value = SequenceRules> {
        let posture = prop_oneof![2 => Just(None), 1 => Just(Some(P)), 1 => Just(Some(M))];
        let max = prop_oneof![Just(None), (0usize..4).prop_map(Some)];
        (posture.clone(), posture, max).prop_map(|(start, end, max_switches)| SequenceRules {
            start,
            end,
            max_switches,
        })
    }

    fn size_strategy() -> impl Strategy<Value = usize> {
        prop_oneof![6 => Just(3usize), 6 => Just(4usize), 3 => Just(5usize), 2 => Just(6usize), 1 => Just(7usize), 1 => Just(8usize)]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, .. ProptestConfig::default() })]

        /// Real translation, acceptance "always flyable": branch-and-bound (presolved space)
        /// and exhaustive enumeration agree on status, sequence and cost (1e-7 relative);
        /// and the bound argument: the relaxation of random partial sequences is at most the
        /// cost of every completion (infeasible relaxation: no feasible completion).
        #[test]
        fn real_bnb_matches_exhaustive(n in size_strategy(), seed in any::<u64>(), rules in rules_strategy(), picks in proptest::collection::vec(0u32..3, 64)) {
            let mut rules = rules;
            if n >= 6 {
                rules.max_switches = Some(rules.max_switches.unwrap_or(2).min(2));
            }
            let problem = random_problem(n, seed);
            let program = TranslationProgram::new(&problem).unwrap();
            let table: Table = Mutex::new(HashMap::new());
            let relax = memo_relax(&program, &table);
            let accept = |_: &[Posture], _: &f64| -> Result<Option<()>, PlanError> { Ok(Some(())) };
            let opts = core();
            let allowed = SearchSpace::from_rules(n, &rules);
            let ex = bnb::exhaustive(&allowed, &relax, &accept, &opts).unwrap();
            let space = crate::search::sequences::presolve(&problem, &rules);
            let bb = bnb::branch_and_bound(&space, &relax, &accept, &opts).unwrap();
            agree(&ex, &bb, &rules)?;
            // Never more work than exhaustive beyond the slack (the incumbent program's
            // solves are not search work).
            let slack = bnb::BNB_OVERHEAD as u64;
            prop_assert!(bb.stats.qp_solves - bb.stats.heuristic_solves <= ex.stats.qp_solves + slack, "{}: {} > {} + {} ({:?} / {:?})", problem.name, bb.stats.qp_solves, ex.stats.qp_solves, slack, bb.stats, ex.stats);
            if ex.stats.failed + bb.stats.failed > 0 {
                eprintln!("{}: {} / {} solver failures ({:?} / {:?})", problem.name, ex.stats.failed, bb.stats.failed, ex.status, bb.status);
            }
            // Bound argument on random partial sequences (completions among the solved
            // sequences: every allowed one but those the solver failed on).
            let full: Vec<(Vec<Posture>, Option<f64>)> = allowed
                .enumerate()
                .into_iter()
                .filter_map(|s| {
                    let a: Vec<Option<Posture>> = s.iter().copied().map(Some).collect();
                    let c = table.lock().unwrap().get(&a).copied();
                    c.map(|c| (s, c))
                })
                .collect();
            for k in 0..6 {
                let partial: Vec<Option<Posture>> = (0..n)
                    .map(|j| match picks[(k * n + j) % picks.len()] {
                        0 => None,
                        1 => Some(P),
                        _ => Some(M),
                    })
                    .collect();
                let Ok(r) = relax(&partial) else { continue };
                for (s, c) in &full {
                    if !(0..n).all(|j| partial[j].is_none_or(|p| p == s[j])) {
                        continue;
                    }
                    match (r, c) {
                        (Some((lb, _)), Some(c)) => prop_assert!(lb <= c * (1.0 + 1e-7) + 1e-9, "bound {} > completion {}", lb, c),
                        (None, Some(c)) => prop_assert!(false, "infeasible relaxation, feasible completion of cost {}", c),
                        _ => {}
                    }
                }
            }
        }
    }

    fn planned(
        problem: &Problem,
        rules: &SequenceRules,
        method: SearchMethod,
        threads: usize,
    ) -> crate::search::SearchResult {
        let program = TranslationProgram::new(problem).unwrap();
        search(
            problem,
            &program,
            rules,
            &PlanOptions {
                search: Some(method),
                threads,
                ..PlanOptions::default()
            },
        )
        .unwrap()
    }

    /// With the real flyability check (flatness chain + rotor speeds): same answer for both
    /// methods; the planned trajectories' mode sequences are walks of the mode graph.
    #[test]
    fn real_flyability_search_matches_exhaustive_and_walks_the_graph() {
        let graph = ModeGraph::new();
        let mut optimal = 0;
        for seed in 0..10u64 {
            let n = 3 + (seed % 3) as usize;
            let problem = random_problem(n, 1000 + seed);
            let rules = SequenceRules::default();
            let program = TranslationProgram::new(&problem).unwrap();
            let ex = search(
                &problem,
                &program,
                &rules,
                &PlanOptions {
                    search: Some(SearchMethod::Exhaustive),
                    ..PlanOptions::default()
                },
            )
            .unwrap();
            let bb = search(&problem, &program, &rules, &PlanOptions::default()).unwrap();
            // Uncertified (a solver failure might hide a better sequence): nothing to compare.
            let uncertified =
                |r: &crate::search::SearchResult| matches!(r.status, Status::LimitReached);
            if uncertified(&ex) || uncertified(&bb) {
                assert!(ex.stats.failed + bb.stats.failed > 0);
                continue;
            }
            assert_eq!(ex.status, bb.status, "{}", problem.name);
            assert_eq!(
                ex.best.as_ref().map(|b| b.postures.clone()),
                bb.best.as_ref().map(|b| b.postures.clone())
            );
            if let (Some(a), Some(b)) = (&ex.best, &bb.best) {
                optimal += 1;
                assert!(
                    (a.translation.cost - b.translation.cost).abs() <= 1e-7 * a.translation.cost
                );
                assert!(b.checks.flyable);
                validate_trajectory(&graph, &b.trajectory).unwrap();
                let end = b.trajectory.end_time();
                let modes: Vec<_> = (0..=400)
                    .map(|i| b.trajectory.mode_at(end * i as f64 / 400.0))
                    .collect();
                validate_walk(&graph, &modes).unwrap();
                let postures: Vec<_> = b.translation.segments.iter().map(|s| s.posture).collect();
                assert_eq!(postures, b.postures);
            }
        }
        assert!(
            optimal >= 3,
            "too few flyable optima ({optimal}) to exercise the walk check"
        );
    }

    /// A problem that needs two flips: upright at the ends (hover), inverted (b3 within 50
    /// degrees of -e3) at waypoints 2 and 3. Threads 1 and 2: identical answers and statistics.
    #[test]
    fn real_threads_identical() {
        let waypoints: Vec<Waypoint> = [
            [0.0, 0.0, 0.0],
            [0.0, 0.8, 0.6],
            [0.0, 1.6, 1.0],
            [0.0, 2.4, 1.0],
            [0.0, 3.2, 0.6],
            [0.0, 4.0, 0.0],
        ]
        .iter()
        .map(|&p| Waypoint::at(p))
        .collect();
        let mut problem = Problem::new("two-flips", waypoints, Timing::Durations(vec![1.0; 5]));
        for i in [2, 3] {
            problem.attitude.push(AttitudeConstraint {
                axis: [0.0, 0.0, -1.0],
                half_angle: 50f64.to_radians(),
                when: AttitudeWhen::Waypoint(i),
            });
        }
        for i in [0, 5] {
            problem.attitude.push(AttitudeConstraint {
                axis: [0.0, 0.0, 1.0],
                half_angle: 30f64.to_radians(),
                when: AttitudeWhen::Waypoint(i),
            });
        }
        let rules = SequenceRules::default();
        let one = planned(&problem, &rules, SearchMethod::BranchAndBound, 1);
        let two = planned(&problem, &rules, SearchMethod::BranchAndBound, 2);
        assert_eq!(one.status, two.status);
        assert_eq!(
            one.best.as_ref().map(|b| b.postures.clone()),
            two.best.as_ref().map(|b| b.postures.clone())
        );
        assert_eq!(
            stats_without_time(&one.stats),
            stats_without_time(&two.stats)
        );
        // Presolve: hover ends with upright cones fix the first and last segments to '+'.
        let space = crate::search::sequences::presolve(&problem, &rules);
        assert!(space.allows(0, P) && !space.allows(0, M));
        assert!(space.allows(4, P) && !space.allows(4, M));
        if let Some(b) = &one.best {
            assert_eq!(b.postures[0], P);
            assert_eq!(b.postures[4], P);
            assert!(b.postures[2] == M || b.postures[3] == M);
        }
    }

    /// A 12-segment problem with attitude cones (inverted, upright, inverted): branch-and-bound
    /// solves at least 20x fewer QPs than exhaustive enumeration, which solves every allowed
    /// sequence (`qp_solves == sequences`, checked on every exhaustive run above). A count,
    /// not a timing.
    #[test]
    fn real_bnb_solves_far_fewer_qps_on_twelve_segments() {
        let n = 12;
        let waypoints: Vec<Waypoint> = (0..=n)
            .map(|j| Waypoint::at([0.0, 0.8 * j as f64, if j % 2 == 1 { 0.5 } else { 0.0 }]))
            .collect();
        let mut problem = Problem::new("twelve", waypoints, Timing::Durations(vec![0.9; n]));
        for (i, axis) in [
            (3, [0.0, 0.0, -1.0]),
            (7, [0.0, 0.0, 1.0]),
            (9, [0.0, 0.0, -1.0]),
        ] {
            problem.attitude.push(AttitudeConstraint {
                axis,
                half_angle: 60f64.to_radians(),
                when: AttitudeWhen::Waypoint(i),
            });
        }
        let rules = SequenceRules::default();
        let program = TranslationProgram::new(&problem).unwrap();
        let table: Table = Mutex::new(HashMap::new());
        let relax = memo_relax(&program, &table);
        let accept = |_: &[Posture], _: &f64| -> Result<Option<()>, PlanError> { Ok(Some(())) };
        let space = crate::search::sequences::presolve(&problem, &rules);
        let bb = bnb::branch_and_bound(&space, &relax, &accept, &core()).unwrap();
        let exhaustive_solves = count_sequences(n, &rules);
        eprintln!(
            "12 segments: exhaustive {} QP solves, branch-and-bound {} ({} nodes, {} pruned, {} infeasible, heuristic {})",
            exhaustive_solves,
            bb.stats.qp_solves,
            bb.stats.nodes,
            bb.stats.pruned,
            bb.stats.infeasible,
            bb.stats.heuristic_solves
        );
        assert_eq!(bb.status, Status::Optimal);
        let best = bb.best.unwrap();
        let plain = bnb::branch_and_bound(
            &space,
            &relax,
            &accept,
            &PlanOptions {
                milp_incumbent: Some(false),
                ..core()
            },
        )
        .unwrap();
        eprintln!(
            "12 segments without the MILP incumbent: {} QP solves ({} nodes)",
            plain.stats.qp_solves, plain.stats.nodes
        );
        assert_eq!(
            plain.best.as_ref().map(|b| &b.postures),
            Some(&best.postures)
        );
        assert!(
            u128::from(bb.stats.qp_solves) * 20 <= exhaustive_solves,
            "{} vs {}",
            bb.stats.qp_solves,
            exhaustive_solves
        );
        // Every completion of the proven optimum's competitors was bounded: spot-check that
        // no single-switch neighbour of the winner is cheaper.
        for j in 0..n {
            let mut s = best.postures.clone();
            s[j] = s[j].flipped();
            let a: Vec<Option<Posture>> = s.iter().copied().map(Some).collect();
            if let Some((c, _)) = relax(&a).unwrap() {
                assert!(
                    c >= best.cost * (1.0 - 1e-9),
                    "neighbour {j} cheaper: {c} < {}",
                    best.cost
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// The shipped problems (problems/*.toml).
// ---------------------------------------------------------------------------------------

mod shipped {
    use super::*;
    use crate::flatness::HybridTrajectory;
    use crate::flatness::walk::{mode_changes, validate_trajectory};
    use crate::model::graph::ModeGraph;
    use crate::model::problem::{Modes, Problem, SearchMethod};
    use crate::search::{PlanOptions, search};
    use crate::translation::{Outcome, TranslationProgram};

    fn problems() -> Vec<(String, Problem)> {
        crate::test_util::shipped_problems()
    }

    /// The trajectory's mode changes and its densely sampled mode column are walks of the mode
    /// graph, and its segments carry the sequence.
    fn assert_walk(name: &str, traj: &HybridTrajectory, postures: &[Posture]) {
        let graph = ModeGraph::new();
        validate_trajectory(&graph, traj).unwrap_or_else(|e| panic!("{name}: {e:?}"));
        // The sampled mode column agrees with the exact mode changes (a coarse grid may skip a
        // mode that lasts less than one sample, so it is compared, not walked).
        let changes = mode_changes(traj).unwrap_or_else(|e| panic!("{name}: {e:?}"));
        let end = traj.end_time();
        for i in 0..=1000 {
            let t = end * i as f64 / 1000.0;
            let expected = changes
                .iter()
                .rev()
                .find(|(tc, _)| *tc <= t)
                .map(|(_, m)| *m)
                .unwrap();
            assert_eq!(traj.mode_at(t), expected, "{name}: t = {t}");
        }
        assert_eq!(traj.mode_at(0.0).posture, postures[0], "{name}");
    }

    /// Every shipped problem with a `search` in `[modes]`: branch-and-bound and exhaustive
    /// enumeration return the same certified optimum (sequence, cost), and the winner's mode
    /// sequence is a walk of the mode graph. On problems of 256 or more allowed sequences
    /// branch-and-bound must solve at least 10 times fewer QPs.
    #[test]
    fn shipped_search_problems_bnb_equals_exhaustive() {
        let mut searched = 0;
        for (name, problem) in problems() {
            let Modes::Search { rules, .. } = &problem.modes else {
                continue;
            };
            searched += 1;
            let program = TranslationProgram::new(&problem).unwrap();
            let run = |method| {
                let options = PlanOptions {
                    search: Some(method),
                    ..PlanOptions::default()
                };
                search(&problem, &program, rules, &options).unwrap()
            };
            let bb = run(SearchMethod::BranchAndBound);
            if bb.stats.sequences > 20_000 {
                // Too many sequences to enumerate (the 32-segment gallery problem): check
                // branch-and-bound against exhaustive enumeration of the presolved space.
                presolved_exhaustive_agrees(&name, &problem, &program, rules, &bb);
                continue;
            }
            let ex = run(SearchMethod::Exhaustive);
            eprintln!(
                "{name}: {} sequences; branch-and-bound {} QP solves ({} nodes, {} pruned, {} failed); exhaustive {} ({} failed)",
                bb.stats.sequences,
                bb.stats.qp_solves,
                bb.stats.nodes,
                bb.stats.pruned,
                bb.stats.failed,
                ex.stats.qp_solves,
                ex.stats.failed
            );
            // The gallery ships problems without a flyable answer on purpose: both methods
            // must then agree on the status.
            assert_eq!(
                bb.status,
                ex.status,
                "{name}: {} / {}",
                bb.message(),
                ex.message()
            );
            assert_eq!(bb.stats.sequences, ex.stats.sequences);
            if bb.status != Status::Optimal {
                assert!(
                    matches!(bb.status, Status::Infeasible | Status::NotFlyable),
                    "{name}: {}",
                    bb.message()
                );
                assert!(bb.best.is_none() && ex.best.is_none(), "{name}");
                continue;
            }
            let (a, b) = (bb.best.as_ref().unwrap(), ex.best.as_ref().unwrap());
            assert_eq!(a.postures, b.postures, "{name}");
            assert!(
                bnb::costs_equal(a.translation.cost, b.translation.cost),
                "{name}: {} vs {}",
                a.translation.cost,
                b.translation.cost
            );
            assert!(rules_allow(&a.postures, rules));
            assert!(a.checks.flyable);
            assert_eq!(bb.stats.lower_bound, Some(a.translation.cost));
            // On a handful of sequences the bound solves cost more than they save; on the
            // long tour (about 1500 sequences) branch-and-bound must solve far fewer.
            if bb.stats.sequences >= 256 {
                assert!(10 * bb.stats.qp_solves < ex.stats.qp_solves, "{name}");
            }
            assert_walk(&name, &a.trajectory, &a.postures);
        }
        assert!(searched >= 2, "expected the shipped search problems");
    }

    /// Branch-and-bound's answer on a large shipped problem = exhaustive enumeration of the
    /// presolved space (the core's reference method on the same space, the real oracles).
    fn presolved_exhaustive_agrees(
        name: &str,
        problem: &Problem,
        program: &TranslationProgram,
        rules: &SequenceRules,
        bb: &crate::search::SearchResult,
    ) {
        let space = crate::search::sequences::presolve(problem, rules);
        assert!(
            space.count() <= 5_000,
            "{name}: {} presolved sequences",
            space.count()
        );
        let relax = |a: &[Option<Posture>]| -> Result<Option<(f64, f64)>, crate::PlanError> {
            Ok(match program.solve(a)? {
                Outcome::Solved(t) => Some((t.cost, t.cost)),
                Outcome::Infeasible => None,
            })
        };
        // Flyability by the dense check (the search uses the fast one).
        let accept = |s: &[Posture], _: &f64| -> Result<Option<()>, crate::PlanError> {
            let Outcome::Solved(t) = program.solve_fixed(s)? else {
                return Ok(None);
            };
            Ok(HybridTrajectory::build(problem, &t)
                .is_ok_and(|traj| traj.checks().flyable)
                .then_some(()))
        };
        let ex = bnb::exhaustive(&space, &relax, &accept, &PlanOptions::default()).unwrap();
        eprintln!(
            "{name}: {} sequences, {} presolved; branch-and-bound {} QP solves; exhaustive of the presolved space {}",
            bb.stats.sequences,
            space.count(),
            bb.stats.qp_solves,
            ex.stats.qp_solves
        );
        assert_eq!(bb.status, ex.status, "{name}");
        assert_eq!(bb.status, Status::Optimal, "{name}");
        let (a, b) = (bb.best.as_ref().unwrap(), ex.best.as_ref().unwrap());
        assert_eq!(a.postures, b.postures, "{name}");
        assert!(bnb::costs_equal(a.translation.cost, b.cost), "{name}");
        let slack = bnb::BNB_OVERHEAD as u64;
        assert!(bb.stats.qp_solves <= ex.stats.qp_solves + slack, "{name}");
        assert_walk(name, &a.trajectory, &a.postures);
    }

    /// Every shipped problem with fixed postures: its trajectory's mode sequence is a walk
    /// of the mode graph.
    /// The fast path's knot-system cache (issue 10: one factorised system per equality
    /// mask, shared by the nodes) changes no answer: on the long tour, every node solve of
    /// branch-and-bound and of exhaustive enumeration by a program with the cache is bit
    /// for bit that of a program without it (the same `Debug` text, every `f64` in its
    /// shortest round-trip form), and the cache is used (far fewer masks than solves).
    #[test]
    fn fast_system_cache_gives_the_uncached_answers_bit_for_bit() {
        use crate::PlanError;
        use crate::search::sequences::{SearchSpace, presolve};
        use std::sync::atomic::{AtomicUsize, Ordering};
        let (_, problem) = problems()
            .into_iter()
            .find(|(n, _)| n.ends_with("gallery-long-tour.toml"))
            .expect("the long tour");
        let Modes::Search { rules, .. } = &problem.modes else {
            panic!("a search problem")
        };
        let cached = TranslationProgram::new(&problem).unwrap();
        let mut plain = cached.clone();
        plain.drop_fast_system_cache();
        let solves = AtomicUsize::new(0);
        let relax = |a: &[Option<Posture>]| -> Result<Option<(f64, ())>, PlanError> {
            let (x, y) = (cached.solve(a)?, plain.solve(a)?);
            assert_eq!(format!("{x:?}"), format!("{y:?}"), "{a:?}");
            solves.fetch_add(1, Ordering::Relaxed);
            Ok(match x {
                Outcome::Solved(t) => Some((t.cost, ())),
                Outcome::Infeasible => None,
            })
        };
        let accept = |_: &[Posture], _: &()| -> Result<Option<()>, PlanError> { Ok(Some(())) };
        let options = PlanOptions::default();
        let bb = bnb::branch_and_bound(&presolve(&problem, rules), &relax, &accept, &options);
        assert_eq!(bb.unwrap().status, Status::Optimal);
        let n = problem.segment_count();
        let ex = bnb::exhaustive(
            &SearchSpace::from_rules(n, rules),
            &relax,
            &accept,
            &options,
        );
        assert_eq!(ex.unwrap().status, Status::Optimal);
        let (solves, masks) = (solves.into_inner(), cached.fast_system_count());
        assert!(
            masks > 1 && 4 * masks < solves,
            "{masks} masks, {solves} solves"
        );
    }

    #[test]
    fn shipped_fixed_problems_are_walks() {
        let mut fixed = 0;
        for (name, problem) in problems() {
            let Modes::Fixed(postures) = &problem.modes else {
                continue;
            };
            fixed += 1;
            let program = TranslationProgram::new(&problem).unwrap();
            let Outcome::Solved(t) = program.solve_fixed(postures).unwrap() else {
                panic!("{name}: infeasible")
            };
            let traj = HybridTrajectory::build(&problem, &t).unwrap();
            let segs: Vec<Posture> = t.segments.iter().map(|s| s.posture).collect();
            assert_eq!(&segs, postures);
            assert_walk(&name, &traj, postures);
        }
        assert!(fixed >= 4, "expected the shipped fixed problems");
    }

    /// The fast leaf check (`evaluate_if_flyable`) and the bounded full check (`evaluate`)
    /// against the dense check (`evaluate_dense`, every grid instant, the reference): the
    /// same verdict, and the same values (all of them for `evaluate`, whenever flyable for
    /// the leaf check), on a trajectory with its own limit and with the limit moved around
    /// its dense maximum (so both verdicts occur, including a limit exactly at the maximum).
    fn fast_matches_dense(name: &str, traj: &HybridTrajectory, verdicts: &mut [usize; 2]) {
        use crate::flatness::checks::{
            assert_checks_equal, evaluate, evaluate_dense, evaluate_if_flyable,
        };
        let dense = evaluate_dense(traj);
        let max = dense.max_abs_rotor_speed;
        let mut limits = vec![traj.vehicle.max_rotor_speed];
        if max.is_finite() && max > 0.0 {
            limits.extend([0.5, 0.9, 0.99, 1.0 - 1e-12, 1.0, 1.0 + 1e-12].map(|k| k * max));
            limits.extend([max.next_down(), max.next_up()]);
        }
        for limit in limits {
            let mut t = traj.clone();
            t.vehicle.max_rotor_speed = limit;
            let dense = evaluate_dense(&t);
            assert_eq!(evaluate(&t), dense, "{name}: values at limit {limit}");
            // the block bounds forced on and off (the grid's size chooses in production)
            for bounds in [Some(true), Some(false), None] {
                let what = format!("{name} at limit {limit}, bounds {bounds:?}");
                assert_checks_equal(&t, bounds, &dense, &what);
            }
            assert_eq!(evaluate_if_flyable(&t).is_some(), dense.flyable);
            verdicts[usize::from(dense.flyable)] += 1;
        }
    }

    /// Fast leaf check = dense check on every shipped problem (its fixed postures or its
    /// bench sequences, and its search's answer) and on random problems (every sequence of
    /// 3 and 4 segments).
    #[test]
    fn fast_leaf_check_matches_dense_check() {
        let mut verdicts = [0usize; 2];
        let mut trajectories = 0;
        let mut check =
            |name: &str, problem: &Problem, seqs: &[Vec<Posture>], v: &mut [usize; 2]| {
                let program = TranslationProgram::new(problem).unwrap();
                for s in seqs {
                    let Ok(Outcome::Solved(t)) = program.solve_fixed(s) else {
                        continue;
                    };
                    let Ok(traj) = HybridTrajectory::build(problem, &t) else {
                        continue;
                    };
                    fast_matches_dense(name, &traj, v);
                    trajectories += 1;
                }
            };
        for (name, problem) in problems() {
            let mut seqs = problem.bench.sequences.clone();
            if let Modes::Fixed(p) = &problem.modes {
                seqs.push(p.clone());
            }
            seqs.push(vec![P; problem.segment_count()]);
            check(&name, &problem, &seqs, &mut verdicts);
        }
        for n in [3usize, 4] {
            for seed in 0..6u64 {
                let problem = super::real::random_problem(n, seed);
                let seqs = enumerate_sequences(n, &SequenceRules::default());
                check(&problem.name.clone(), &problem, &seqs, &mut verdicts);
            }
        }
        assert!(trajectories >= 100, "{trajectories} trajectories");
        assert!(
            verdicts[0] > 0 && verdicts[1] > 0,
            "both verdicts: {verdicts:?}"
        );
    }
}

/// `Status::from_name` inverts `Status::name` (the batch's `--resume` reads statuses back).
#[test]
fn status_names_round_trip() {
    let mut names: Vec<&str> = Status::ALL.iter().map(|s| s.name()).collect();
    for s in Status::ALL {
        assert_eq!(Status::from_name(s.name()), Some(s));
    }
    names.sort();
    names.dedup();
    assert_eq!(names.len(), Status::ALL.len());
    assert_eq!(Status::from_name("invalid"), None);
}
