//! Tests of the posture-sequence search: the core on synthetic oracles (against a brute-force
//! reference written here), and the real pipeline (TranslationProgram + flatness chain).

use flipsnap::mode::Posture;
use flipsnap::problem::SequenceRules;
use flipsnap::search::bnb::{self, CoreOptions, CoreResult};
use flipsnap::search::sequences::{SearchSpace, count_sequences, enumerate_sequences, rules_allow};
use flipsnap::search::{SearchStats, SearchStatus};
use proptest::prelude::*;

use Posture::{Minus as M, Plus as P};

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
            if let (Some(p), Some(q)) = (a[i - 1], a[i]) {
                if p != q {
                    c += self.switch[i][pi(p)]?;
                }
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
        ((mask + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 59) % self.unflyable_mod != 0
    }
}

fn run(
    model: &Model,
    space: &SearchSpace,
    exhaustive: bool,
    opts: &CoreOptions,
) -> CoreResult<f64, ()> {
    let relax = |a: &[Option<Posture>]| -> Result<Option<(f64, f64)>, flipsnap::PlanError> {
        Ok(model.relax(a).map(|c| (c, c)))
    };
    let accept = |s: &[Posture], _: &f64| -> Result<Option<()>, flipsnap::PlanError> {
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
fn brute_force(
    model: &Model,
    rules: &SequenceRules,
) -> (SearchStatus, Option<(Vec<Posture>, f64)>) {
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
                SearchStatus::NotFlyable
            } else {
                SearchStatus::Infeasible
            },
            None,
        );
    };
    let best = flyable
        .into_iter()
        .filter(|f| (f.1 - cstar).abs() <= 1e-9 * f.1.abs().max(cstar.abs()))
        .min_by(|a, b| a.0.cmp(&b.0))
        .unwrap();
    (SearchStatus::Optimal, Some(best))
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
        let opts = CoreOptions::default();
        let ex = run(&model, &space, true, &opts);
        let bb = run(&model, &space, false, &opts);
        let bb_plain = run(&model, &space, false, &CoreOptions { milp_incumbent: false, ..opts.clone() });
        let (status, best) = brute_force(&model, &rules);
        prop_assert_eq!(&ex.status, &status);
        prop_assert_eq!(ex.best.as_ref().map(|b| (b.postures.clone(), b.cost)), best);
        prop_assert!(same_answer(&ex, &bb), "exhaustive {:?} vs bnb {:?}", ex.best.map(|b| b.postures), bb.best.map(|b| b.postures));
        prop_assert!(same_answer(&ex, &bb_plain));
        prop_assert_eq!(ex.stats.sequences, count_sequences(n, &rules));
        prop_assert_eq!(ex.stats.nodes, ex.stats.sequences);
        // Solved once each (payloads kept for the acceptance checks, up to EXHAUSTIVE_KEEP).
        prop_assert_eq!(ex.stats.qp_solves, ex.stats.sequences);
        if let Some(b) = &bb.best {
            prop_assert!(rules_allow(&b.postures, &rules));
            let lb = bb.stats.lower_bound.unwrap();
            prop_assert!(lb <= b.cost && bnb::costs_equal(lb, b.cost));
        }
    }
}

fn stats_without_time(s: &SearchStats) -> SearchStats {
    SearchStats {
        seconds: 0.0,
        ..s.clone()
    }
}

/// A 14-segment synthetic problem with continuous costs (no ties) and a few non-flyable
/// sequences.
fn big_model(n: usize, seed: u64) -> Model {
    let mut x = seed;
    let mut next = move || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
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
            &CoreOptions {
                threads: 1,
                ..CoreOptions::default()
            },
        );
        let two = run(
            &model,
            &space,
            exhaustive,
            &CoreOptions {
                threads: 2,
                ..CoreOptions::default()
            },
        );
        let dflt = run(
            &model,
            &space,
            exhaustive,
            &CoreOptions {
                threads: 0,
                ..CoreOptions::default()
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
        let ex = run(&model, &space, true, &CoreOptions::default());
        let bb = run(&model, &space, false, &CoreOptions::default());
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
    let full = run(&model, &space, false, &CoreOptions::default());
    let opt = full.best.as_ref().unwrap().cost;
    for limit in [1, 5, 20, 60] {
        let r = run(
            &model,
            &space,
            false,
            &CoreOptions {
                node_limit: Some(limit),
                ..CoreOptions::default()
            },
        );
        match r.status {
            SearchStatus::LimitReached { gap } => {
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
            SearchStatus::Optimal => assert!(same_answer(&r, &full)),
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
        let r = run(&model, &space, exhaustive, &CoreOptions::default());
        assert_eq!(r.status, SearchStatus::Infeasible);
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
        let r = run(&model, &space, exhaustive, &CoreOptions::default());
        assert_eq!(r.status, SearchStatus::NotFlyable);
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
                    assert_eq!(count_sequences(n, &rules), brute);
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
        let with = run(&model, &space, false, &CoreOptions::default());
        let without = run(
            &model,
            &space,
            false,
            &CoreOptions {
                milp_incumbent: false,
                ..CoreOptions::default()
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
