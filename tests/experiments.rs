//! The claims of `docs/experiments.md`, computed from the planned trajectories of the shipped
//! problems (`problems/*.toml`): the paper's section VI reproductions and the gallery.
//!
//! Every test prints the numbers the document quotes; run
//! `cargo test --test experiments -- --nocapture --test-threads 1` to see them.

use flipsnap::flatness::HybridTrajectory;
use flipsnap::model::Posture::{self, Minus as M, Plus as P};
use flipsnap::model::sequence_string;
use flipsnap::model::{Modes, Problem, SearchMethod};
use flipsnap::{Plan, PlanOptions, Status, plan_validated};

use crate::util::shipped;

fn plan_with(p: &Problem, search: Option<SearchMethod>) -> Plan {
    plan_validated(
        p,
        &PlanOptions {
            search,
            ..PlanOptions::default()
        },
    )
    .unwrap()
}

/// `p` with its modes replaced by a fixed sequence.
fn fixed(p: &Problem, postures: &[Posture]) -> Plan {
    let mut q = p.clone();
    q.modes = Modes::Fixed(postures.to_vec());
    plan_with(&q, None)
}

/// Independent flyability sanity check: away from the posture switches the thrust never
/// vanishes, so `b3` moves continuously: on a 0.1 ms grid it turns by less than 2 degrees a
/// step (a zero-thrust crossing off a switch would flip it by 180 degrees).
fn assert_smooth_attitude(tr: &HybridTrajectory) {
    let times = linspace(0.0, tr.end_time(), (tr.end_time() / 1e-4).ceil() as usize);
    let b3: Vec<[f64; 3]> = times.iter().map(|&t| tr.b3(t)).collect();
    for i in 1..b3.len() {
        let step = deg(dot(b3[i - 1], b3[i]));
        assert!(
            step < 2.0,
            "b3 turns {step} deg in 0.1 ms at t = {}",
            times[i]
        );
    }
}

fn solve_fixed(stem: &str) -> HybridTrajectory {
    let p = shipped(stem);
    let plan = plan_with(&p, None);
    assert_eq!(plan.status, Status::Optimal, "{stem}: {}", plan.message);
    let found = plan.found.unwrap();
    assert!(found.checks.flyable && found.checks.max_abs_rotor_speed <= p.vehicle.max_rotor_speed);
    println!(
        "{stem}: J = {:.6e}, max |rotor speed| = {:.1} rad/s",
        found.translation.cost, found.checks.max_abs_rotor_speed
    );
    found.trajectory
}

/// Evenly spaced instants of `[t0, t1]`, both ends included.
fn linspace(t0: f64, t1: f64, n: usize) -> Vec<f64> {
    (0..=n)
        .map(|i| t0 + (t1 - t0) * i as f64 / n as f64)
        .collect()
}

fn grid(tr: &HybridTrajectory, n: usize) -> Vec<f64> {
    linspace(0.0, tr.end_time(), n)
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn deg(c: f64) -> f64 {
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

fn position(tr: &HybridTrajectory, t: f64) -> [f64; 3] {
    let (j, tau) = tr.locate(t);
    tr.segments[j].derivative(0, tau)
}

/// The instants in `times` where `f` changes sign (linear interpolation between samples).
fn zero_crossings(times: &[f64], f: impl Fn(f64) -> f64) -> Vec<f64> {
    let v: Vec<f64> = times.iter().map(|&t| f(t)).collect();
    (1..times.len())
        .filter(|&i| v[i - 1] * v[i] < 0.0)
        .map(|i| times[i - 1] + (times[i] - times[i - 1]) * v[i - 1] / (v[i - 1] - v[i]))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Experiment 1 (paper VI-A, Figs. 4-5)

#[test]
fn exp1a_is_horizontal_at_the_single_switch() {
    let tr = solve_fixed("exp1a-mid-switch");
    assert_eq!(tr.switch_waypoints, vec![2]);
    assert!(tr.b3(0.0)[2] > 0.999, "upright hover at the start");
    assert!(
        tr.b3(tr.end_time())[2] < -0.999,
        "inverted hover at the end"
    );
    let ts = tr.switch_times()[0];
    let b3 = tr.b3(ts);
    let elevation = b3[2].abs().asin().to_degrees();
    // b3 . e3 goes from +1 to -1 once; where does it cross 0, and how long does the turn take?
    let times = linspace(0.0, tr.end_time(), 20_000);
    let zeros = zero_crossings(&times, |t| tr.b3(t)[2]);
    let up = zero_crossings(&times, |t| tr.b3(t)[2] - 0.9);
    let down = zero_crossings(&times, |t| tr.b3(t)[2] + 0.9);
    println!(
        "exp1a: switch at t = {ts:.4} s (waypoint 2), b3 = [{:.4}, {:.4}, {:.4}], {elevation:.2} deg from horizontal",
        b3[0], b3[1], b3[2]
    );
    println!(
        "exp1a: b3.e3 = 0 at t = {zeros:.4?} (switch {:+.4} s); b3.e3 = 0.9 at {up:.3?}, -0.9 at {down:.3?}; chart switches {:.4?}",
        zeros[0] - ts,
        tr.chart_switch_times()
    );
    // The paper's Fig. 4: b3 horizontal at the switch, the turn centred on it.
    assert!(elevation < 1.0, "b3 horizontal at the switch");
    assert_eq!(zeros.len(), 1, "one turn through the horizontal");
    assert!(
        (zeros[0] - ts).abs() < 0.01,
        "the turn is centred on the switch"
    );
    let before = up
        .iter()
        .filter(|&&t| t < ts)
        .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
    let after = down
        .iter()
        .filter(|&&t| t > ts)
        .fold(f64::INFINITY, |a, &b| a.min(b));
    println!(
        "exp1a: b3.e3 from 0.9 to -0.9 in {:.4} s ({:+.4} s to {:+.4} s around the switch)",
        after - before,
        before - ts,
        after - ts
    );
    assert!(
        ts - before < 0.15 && after - ts < 0.15,
        "a quick turn at the switch"
    );
    assert_smooth_attitude(&tr);
}

#[test]
fn exp1b_turns_over_before_the_first_switch_and_back_after_the_second() {
    let tr = solve_fixed("exp1b-two-switches");
    assert_eq!(tr.switch_waypoints, vec![1, 3]);
    assert!(
        tr.b3(0.0)[2] > 0.999 && tr.b3(tr.end_time())[2] > 0.999,
        "upright at both ends"
    );
    for (i, ts) in tr.switch_times().into_iter().enumerate() {
        let b3 = tr.b3(ts);
        println!(
            "exp1b: switch {i} at t = {ts:.4} s, b3 = [{:.4}, {:.4}, {:.4}], {:.2} deg from vertical",
            b3[0],
            b3[1],
            b3[2],
            deg(b3[2].abs())
        );
        // the paper: vertical at both switches, turned over before the first and back after
        // the second; here b3 is on the inverted side at both (see the doc)
        assert!(b3[2] < -0.4, "b3 on the inverted side at switch {i}");
    }
    // between the switches the thrust is reversed: F . b3 < 0 mid-segment
    let (t1, t3) = (tr.knots[1], tr.knots[3]);
    let inner = linspace(t1 + 0.05, t3 - 0.05, 2000);
    let min_b3z = inner
        .iter()
        .map(|&t| tr.b3(t)[2])
        .fold(f64::INFINITY, f64::min);
    let max_b3z = inner
        .iter()
        .map(|&t| tr.b3(t)[2])
        .fold(f64::NEG_INFINITY, f64::max);
    println!("exp1b: b3.e3 between the switches (0.05 s away) in [{min_b3z:.4}, {max_b3z:.4}]");
    assert!(max_b3z < -0.5, "inverted all the way between the switches");
    assert!(
        tr.b3(tr.knots[2])[2] < -0.9,
        "inverted between the switches"
    );
    // where the turns through the horizontal are, relative to the switches
    let times = linspace(0.0, tr.end_time(), 20_000);
    let zeros = zero_crossings(&times, |t| tr.b3(t)[2]);
    let sw = tr.switch_times();
    println!(
        "exp1b: b3.e3 = 0 at t = {zeros:.4?}: {:+.4} s from switch 0, {:+.4} s from switch 1; chart switches {:.4?}",
        zeros[0] - sw[0],
        zeros[zeros.len() - 1] - sw[1],
        tr.chart_switch_times()
    );
    assert_eq!(zeros.len(), 2, "down once, up once");
    assert!(
        zeros[0] < sw[0] && zeros[0] > sw[0] - 0.5,
        "turns over just before switch 0"
    );
    assert!(
        zeros[1] > sw[1] && zeros[1] < sw[1] + 0.5,
        "and back just after switch 1"
    );
    assert_smooth_attitude(&tr);
}

#[test]
fn exp1_search_beats_the_papers_mid_switch_sequence_and_agrees_with_exhaustive() {
    let p = shipped("exp1-search");
    let (bb, _) = search_both(&p);
    assert_eq!(bb.status, Status::Optimal, "{}", bb.message);
    let found = bb.postures().unwrap();
    assert_eq!((found[0], found[3]), (P, M), "the rules");
    // the paper's hand-picked + + - - (exp1a-mid-switch) is admitted and costs more
    let paper = plan_with(&shipped("exp1a-mid-switch"), None);
    let (cb, cp) = (bb.cost().unwrap(), paper.cost().unwrap());
    println!(
        "exp1-search: {} J = {cb:.6e} vs the paper's + + - - J = {cp:.6e} ({:.2} times)",
        sequence_string(found),
        cp / cb
    );
    assert!(cb < 0.6 * cp);
    assert_smooth_attitude(&bb.found.as_ref().unwrap().trajectory);
}

// ---------------------------------------------------------------------------------------------
// Experiment 2 (paper VI-B, Fig. 6)

/// The obstacle of exp2-agile (see its description): `min`, `max` in m (x unbounded).
const EXP2_OBSTACLE: ([f64; 3], [f64; 3]) = ([-1e9, 9.0, -7.0], [1e9, 11.0, 2.0]);

/// Distance from `r` to the box `[lo, hi]` (0 inside).
fn box_distance(r: [f64; 3], (lo, hi): ([f64; 3], [f64; 3])) -> f64 {
    (0..3)
        .map(|i| (lo[i] - r[i]).max(r[i] - hi[i]).max(0.0).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn exp2_reverses_thrust_upright_and_clears_the_obstacle() {
    let tr = solve_fixed("exp2-agile");
    assert_smooth_attitude(&tr);
    assert_eq!(tr.switch_waypoints, vec![1, 3]);
    let times = grid(&tr, 20_000);
    let states = tr.states(&times);
    let min_b3z = states
        .iter()
        .map(|s| tr.b3(s.t)[2])
        .fold(f64::INFINITY, f64::min);
    let reversed: Vec<_> = states.iter().filter(|s| s.thrust < 0.0).collect();
    let (r0, r1) = (reversed[0].t, reversed[reversed.len() - 1].t);
    let min_f = reversed
        .iter()
        .map(|s| s.thrust)
        .fold(f64::INFINITY, f64::min);
    let min_b3z_rev = reversed
        .iter()
        .map(|s| tr.b3(s.t)[2])
        .fold(f64::INFINITY, f64::min);
    let weight = tr.vehicle.mass * tr.gravity;
    let clearance = times
        .iter()
        .map(|&t| box_distance(position(&tr, t), EXP2_OBSTACLE))
        .fold(f64::INFINITY, f64::min);
    let (ts1, ts3) = (tr.knots[1], tr.knots[3]);
    println!(
        "exp2: f < 0 on [{r0:.4}, {r1:.4}] s (switches at {ts1:.4}, {ts3:.4}); min f = {min_f:.4} N = {:.3} m g",
        min_f / weight
    );
    println!(
        "exp2: min b3.e3 = {min_b3z_rev:.4} ({:.1} deg from vertical) while f < 0, {min_b3z:.4} over the whole flight; obstacle clearance {clearance:.4} m",
        deg(min_b3z_rev)
    );
    // the thrust is reversed exactly between the two switches
    assert!((r0 - ts1).abs() < 0.01 && (r1 - ts3).abs() < 0.01);
    assert!(
        min_f < -0.1 * weight,
        "a real reversal, not a graze of zero"
    );
    assert!(
        min_b3z_rev > 0.6,
        "b3 near vertical while the thrust is reversed"
    );
    assert!(
        min_b3z > 0.6,
        "b3 near vertical throughout (the description's claim)"
    );
    assert!(clearance >= 0.1, "obstacle clearance {clearance}");
    // reversed thrust (F . b3 < 0) in the middle of the '-' segments, forward outside
    for (j, sign) in [(0, 1.0), (1, -1.0), (2, -1.0), (3, 1.0)] {
        let t = 0.5 * (tr.knots[j] + tr.knots[j + 1]);
        assert!(
            sign * dot(tr.thrust_vector(t), tr.b3(t)) > 0.0,
            "segment {j}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Experiment 3 (paper VI-C, Fig. 8)

/// Largest angle (deg) between b3 and the window's narrow axis at the spec's cone instants, and
/// on a dense grid of the window interval (the passage instant itself excluded).
fn window_angles(p: &Problem, tr: &HybridTrajectory) -> (f64, f64) {
    let w = &p.windows[0];
    let tw = tr.knots[w.waypoint];
    let s = w.samples as f64;
    let instants = (0..w.samples)
        .map(|m| tw - w.before * (s - m as f64) / s)
        .chain((1..=w.samples).map(|m| tw + w.after * m as f64 / s));
    let at_samples = instants
        .map(|t| deg(dot(tr.b3(t), w.narrow_axis)))
        .fold(0.0, f64::max);
    let dense = linspace(tw - w.before, tw + w.after, 2000)
        .into_iter()
        .filter(|&t| (t - tw).abs() > 1e-9)
        .map(|t| deg(dot(tr.b3(t), w.narrow_axis)))
        .fold(0.0, f64::max);
    (at_samples, dense)
}

#[test]
fn exp3_passes_the_window_knife_edge_and_arrives_inverted() {
    let p = shipped("exp3-window");
    let tr = solve_fixed("exp3-window");
    assert_smooth_attitude(&tr);
    assert_eq!(tr.switch_waypoints, vec![2]);
    let w = &p.windows[0];
    let tw = tr.knots[w.waypoint];
    let (j, tau) = tr.locate(tw);
    let v = tr.segments[j].derivative(1, tau);
    let (at_samples, dense) = window_angles(&p, &tr);
    let end_b3 = tr.b3(tr.end_time());
    println!(
        "exp3: passage at t = {tw:.4} s, velocity [{:.2e}, {:.4}, {:.4}] m/s; angle(b3, x) <= {at_samples:.3} deg at the cone instants, {dense:.3} deg on the whole interval; b3 at the end {end_b3:.4?}",
        v[0], v[1], v[2]
    );
    assert!(
        v[0].abs() < 1e-6,
        "no velocity along the narrow axis (eq. 26)"
    );
    let limit = w.half_angle.to_degrees();
    assert!(at_samples <= limit + 1e-6, "{at_samples} deg");
    assert!(
        dense <= limit + 0.5,
        "between the cone instants {dense} deg"
    );
    assert!(end_b3[2] < -0.999, "inverted hover at the end");
}

#[test]
fn exp3_window_search_finds_the_papers_sequence() {
    let p = shipped("exp3-window-search");
    let (plan, _) = search_both(&p);
    assert_eq!(plan.status, Status::Optimal, "{}", plan.message);
    assert_eq!(plan.postures().unwrap(), &[P, P, M, M]);
    let fixed = plan_with(&shipped("exp3-window"), None);
    let (c, cf) = (plan.cost().unwrap(), fixed.cost().unwrap());
    assert!((c - cf).abs() <= 1e-9 * cf, "{c} vs {cf}");
}

// ---------------------------------------------------------------------------------------------
// The gallery: what the search adds

/// Branch-and-bound and exhaustive enumeration on `p`: same status, sequence and cost.
fn search_both(p: &Problem) -> (Plan, Plan) {
    let bb = plan_with(p, Some(SearchMethod::BranchAndBound));
    let ex = plan_with(p, Some(SearchMethod::Exhaustive));
    assert_eq!(
        bb.status, ex.status,
        "{}: {} / {}",
        p.name, bb.message, ex.message
    );
    assert_eq!(bb.postures(), ex.postures(), "{}", p.name);
    if let (Some(cb), Some(ce)) = (bb.cost(), ex.cost()) {
        assert!((cb - ce).abs() <= 1e-9 * ce, "{}: {cb} vs {ce}", p.name);
    }
    assert_eq!(bb.stats.sequences, ex.stats.sequences);
    println!(
        "{}: {} {} J = {} | branch-and-bound {} nodes {} QP solves | exhaustive {} sequences {} QP solves ({} infeasible, {} not flyable)",
        p.name,
        bb.status.name(),
        bb.postures().map(sequence_string).unwrap_or_default(),
        bb.cost().map(|c| format!("{c:.6e}")).unwrap_or("-".into()),
        bb.stats.nodes,
        bb.stats.qp_solves,
        ex.stats.sequences,
        ex.stats.qp_solves,
        ex.stats.infeasible,
        ex.stats.rejected
    );
    (bb, ex)
}

/// Cost and flyability of each fixed sequence, printed.
fn compare(p: &Problem, sequences: &[Vec<Posture>]) -> Vec<Plan> {
    sequences
        .iter()
        .map(|s| {
            let plan = fixed(p, s);
            println!(
                "{}: fixed {} -> {} J = {}",
                p.name,
                sequence_string(s),
                plan.status.name(),
                plan.cost()
                    .map(|c| format!("{c:.6e}"))
                    .unwrap_or("-".into())
            );
            plan
        })
        .collect()
}

fn seq(s: &str) -> Vec<Posture> {
    s.chars()
        .map(|c| Posture::from_symbol(&c.to_string()).unwrap())
        .collect()
}

#[test]
fn gallery_switch_location_flips_at_the_crest_not_in_the_middle() {
    let p = shipped("gallery-switch-location");
    let (bb, _) = search_both(&p);
    assert_eq!(bb.status, Status::Optimal, "{}", bb.message);
    let best = bb.found.as_ref().unwrap();
    assert_eq!(
        best.trajectory.switch_waypoints,
        vec![1],
        "flip at the crest"
    );
    assert_smooth_attitude(&best.trajectory);
    let plans = compare(&p, &[seq("++--"), seq("+++-")]);
    // the middle flip is flyable but costs at least 1.5 times as much
    let middle = plans[0].cost().expect("the middle flip is flyable");
    assert!(middle >= 1.5 * bb.cost().unwrap());
    // the flip next to the goal is not flyable
    assert_eq!(plans[1].status, Status::NotFlyable, "{}", plans[1].message);
}

#[test]
fn gallery_two_switches_are_the_only_flyable_way() {
    let p = shipped("gallery-two-switches");
    let (bb, ex) = search_both(&p);
    assert_eq!(bb.status, Status::Optimal, "{}", bb.message);
    let best = bb.found.as_ref().unwrap();
    assert_eq!(best.trajectory.switch_waypoints.len(), 2);
    assert_smooth_attitude(&best.trajectory);
    assert!(ex.stats.rejected >= 1, "a cheaper sequence was rejected");
    // every admitted single flip (start = +) is not flyable, or has no trajectory at all
    let singles = compare(&p, &[seq("+---"), seq("++--"), seq("+++-")]);
    for s in &singles {
        assert!(
            matches!(s.status, Status::NotFlyable | Status::Infeasible),
            "{}",
            s.message
        );
    }
    // and no flip at all does not fly either
    assert_ne!(fixed(&p, &seq("++++")).status, Status::Optimal);
    // upside down at the dip
    let tr = &best.trajectory;
    assert!(tr.b3(tr.knots[2])[2] <= -(30f64.to_radians().cos()) + 1e-6);
}

#[test]
fn gallery_window_is_met_from_either_side_with_mirrored_postures() {
    let a = shipped("gallery-window-either-side");
    let b = shipped("gallery-window-other-side");
    // b is a mirrored in x, with the same window
    for (wa, wb) in a.waypoints.iter().zip(&b.waypoints) {
        let [x, y, z] = wa.position;
        assert_eq!(wb.position, [-x, y, z]);
    }
    assert_eq!(a.windows, b.windows);
    let (pa, _) = search_both(&a);
    let (pb, _) = search_both(&b);
    assert_eq!(pa.status, Status::Optimal, "{}", pa.message);
    assert_eq!(pb.status, Status::Optimal, "{}", pb.message);
    let (sa, sb) = (pa.postures().unwrap(), pb.postures().unwrap());
    // the mirror flips every posture, at the same cost
    assert!(sa.iter().zip(sb).all(|(x, y)| *x == y.flipped()));
    let (ca, cb) = (pa.cost().unwrap(), pb.cost().unwrap());
    assert!((ca - cb).abs() <= 1e-6 * ca, "{ca} vs {cb}");
    for (p, plan) in [(&a, &pa), (&b, &pb)] {
        let tr = &plan.found.as_ref().unwrap().trajectory;
        assert_smooth_attitude(tr);
        let (at_samples, dense) = window_angles(p, tr);
        let w = &p.windows[0];
        let tw = tr.knots[w.waypoint];
        let fx: Vec<f64> = [tw - 0.5 * w.before, tw + 0.5 * w.after]
            .iter()
            .map(|&t| tr.thrust_vector(t)[0])
            .collect();
        println!(
            "{}: angle(b3, x) <= {at_samples:.3} deg at the cone instants ({dense:.3} deg on the whole interval); F_x {:+.4} N before, {:+.4} N after the passage",
            p.name, fx[0], fx[1]
        );
        assert!(at_samples <= 10.0 + 1e-6);
        assert!(dense <= 10.5);
        // b3 along +x throughout: F along +x in posture +, along -x in posture -
        let postures = plan.postures().unwrap();
        let (before, after) = (postures[w.waypoint - 1], postures[w.waypoint]);
        assert!(before.eta() * fx[0] > 0.0 && after.eta() * fx[1] > 0.0);
    }
    // the cheaper sequence without a flip has a trajectory but does not fly
    let no_flip = fixed(&a, &[sa[0]; 4]);
    assert_eq!(no_flip.status, Status::NotFlyable, "{}", no_flip.message);
    assert!(pa.stats.rejected >= 1);
}

#[test]
fn gallery_not_flyable_reports_not_flyable() {
    let p = shipped("gallery-not-flyable");
    let (bb, ex) = search_both(&p);
    assert_eq!(bb.status, Status::NotFlyable);
    assert!(bb.found.is_none());
    assert_eq!(
        u128::from(ex.stats.rejected),
        ex.stats.sequences,
        "every sequence feasible, none flyable"
    );
    assert_eq!(ex.stats.infeasible, 0);
}

#[test]
fn gallery_infeasible_reports_infeasible() {
    let p = shipped("gallery-infeasible");
    let (bb, ex) = search_both(&p);
    assert_eq!(bb.status, Status::Infeasible);
    assert_eq!(u128::from(ex.stats.infeasible), ex.stats.sequences);
    assert_eq!(ex.stats.sequences, 8);
}

#[test]
fn gallery_long_tour_beats_the_obvious_sequence() {
    let p = shipped("gallery-long-tour");
    assert!(p.waypoints.len() >= 17);
    let bb = plan_with(&p, None);
    assert_eq!(bb.status, Status::Optimal, "{}", bb.message);
    let cost = bb.cost().unwrap();
    println!(
        "gallery-long-tour: branch-and-bound {} J = {cost:.6e}, {} of {} sequences' nodes, {} QP solves, {:.2} s",
        sequence_string(bb.postures().unwrap()),
        bb.stats.nodes,
        bb.stats.sequences,
        bb.stats.qp_solves,
        bb.stats.seconds
    );
    assert!(
        u128::from(bb.stats.qp_solves) < bb.stats.sequences / 4,
        "the bound prunes"
    );
    assert_smooth_attitude(&bb.found.as_ref().unwrap().trajectory);
    // the bench's sequences: none is cheaper, and the obvious one is costlier by > 10 %
    let plans = compare(&p, &p.bench.sequences);
    for q in &plans {
        if let Some(c) = q.cost() {
            assert!(c >= cost * (1.0 - 1e-9));
        }
    }
    let obvious = plans[0].cost().expect("the obvious sequence flies");
    assert!(obvious > 1.1 * cost);
}

#[test]
fn gallery_long_tour_agrees_with_exhaustive() {
    search_both(&shipped("gallery-long-tour"));
}

/// A window cone is trivially met at an instant where the thrust vanishes; the planner must not
/// accept a trajectory whose thrust crosses zero there, away from a posture switch (b3 flips
/// by 180 degrees between two check-grid samples).
#[test]
fn a_zero_thrust_crossing_off_a_switch_is_not_flyable() {
    let p = shipped("gallery-window-either-side");
    let plan = fixed(&p, &seq("----"));
    if let Some(found) = &plan.found {
        assert_smooth_attitude(&found.trajectory);
    }
}
