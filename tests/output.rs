//! Output format tests: key sets (checked against the spec's literal lists), finiteness,
//! read-back errors naming keys, and the write -> read round trip on trajectories of the real
//! pipeline (translation -> hybrid trajectory).

use flipsnap::files::{cost_of, read_trajectory, trajectory_json};
use flipsnap::model::Posture;
use flipsnap::model::{Modes, Problem, Timing, Vehicle, Waypoint};
use flipsnap::numerics::sample_times;
use flipsnap::search::{Found, SearchStats};
use flipsnap::translation::{Outcome, TranslationProgram};
use flipsnap::{Plan, Status};
use serde_json::{Value, json};
use std::collections::BTreeSet;

/// The top-level keys of the spec's example (trajectory-format.md), typed in here.
const SPEC_KEYS: [&str; 15] = [
    "format",
    "problem",
    "status",
    "message",
    "gravity",
    "vehicle",
    "cost",
    "postures",
    "switch_waypoints",
    "segments",
    "charts",
    "yaw",
    "search",
    "checks",
    "samples",
];
const SPEC_TRAJECTORY_KEYS: [&str; 5] = ["segments", "charts", "yaw", "checks", "samples"];
const SPEC_VEHICLE: [&str; 6] = [
    "mass",
    "inertia",
    "arm_length",
    "k_f",
    "k_m",
    "max_rotor_speed",
];
const SPEC_SEARCH: [&str; 9] = [
    "method",
    "sequences",
    "nodes",
    "qp_solves",
    "pruned",
    "infeasible",
    "rejected",
    "lower_bound",
    "seconds",
];
const SPEC_CHECKS: [&str; 4] = [
    "max_abs_rotor_speed",
    "flyable",
    "max_body_rate",
    "min_thrust_norm_off_switch",
];
const SPEC_SAMPLES: [&str; 15] = [
    "rate_hz",
    "t",
    "mode",
    "position",
    "velocity",
    "acceleration",
    "jerk",
    "snap",
    "yaw",
    "quaternion",
    "angular_velocity",
    "angular_acceleration",
    "thrust",
    "moments",
    "rotor_speeds",
];

fn keys(v: &Value) -> BTreeSet<String> {
    v.as_object().unwrap().keys().cloned().collect()
}

fn set(k: &[&str]) -> BTreeSet<String> {
    k.iter().map(|s| s.to_string()).collect()
}

fn stats() -> SearchStats {
    SearchStats {
        method: flipsnap::search::Method::Fixed,
        sequences: 1,
        nodes: 1,
        qp_solves: 1,
        pruned: 0,
        infeasible: 0,
        rejected: 0,
        lower_bound: Some(12.5),
        seconds: 0.001,
        ..SearchStats::default()
    }
}

fn empty_plan(status: Status) -> Plan {
    Plan {
        problem: "p".into(),
        status,
        message: "why".into(),
        gravity: 9.81,
        vehicle: Vehicle::crazyflie2(),
        found: None,
        stats: stats(),
    }
}

/// All numbers in `v` are finite (serde_json cannot even hold NaN; check for the nulls that
/// stand in for them outside the two keys where null is legal).
fn no_stray_nulls(v: &Value, path: &str) {
    match v {
        Value::Null => assert!(
            path == "cost" || path == "search.lower_bound",
            "null at {path}"
        ),
        Value::Array(a) => a.iter().for_each(|x| no_stray_nulls(x, path)),
        Value::Object(m) => m.iter().for_each(|(k, x)| {
            no_stray_nulls(
                x,
                &if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                },
            )
        }),
        _ => {}
    }
}

#[test]
fn non_optimal_statuses_have_the_short_key_set() {
    for (status, name) in [
        (Status::Infeasible, "infeasible"),
        (Status::NotFlyable, "not_flyable"),
        (Status::Error, "error"),
        (Status::LimitReached, "limit_reached"),
        (Status::Optimal, "error"), // "optimal" without a trajectory is an internal error
    ] {
        let v = trajectory_json(&empty_plan(status), 100.0);
        let expected: BTreeSet<String> = set(&SPEC_KEYS)
            .difference(&set(&SPEC_TRAJECTORY_KEYS))
            .cloned()
            .collect();
        assert_eq!(keys(&v), expected, "{name}");
        assert_eq!(v["status"], json!(name));
        assert_eq!(v["format"], json!(1));
        assert_eq!(v["cost"], Value::Null);
        assert_eq!(v["postures"], json!([]));
        assert_eq!(keys(&v["vehicle"]), set(&SPEC_VEHICLE));
        assert_eq!(keys(&v["search"]), set(&SPEC_SEARCH));
        assert_eq!(v["search"]["lower_bound"], json!(12.5));
        assert!(v["message"].as_str().unwrap().contains("why"));
        // A file without trajectory is refused by the reader, naming the status.
        let e = read_trajectory(&v).unwrap_err();
        assert!(e.starts_with("status"), "{e}");
    }
}

#[test]
fn non_finite_numbers_become_status_error() {
    let mut p = empty_plan(Status::Infeasible);
    p.vehicle.mass = f64::NAN;
    p.stats.seconds = f64::INFINITY;
    let v = trajectory_json(&p, 100.0);
    assert_eq!(v["status"], json!("error"));
    let msg = v["message"].as_str().unwrap();
    assert!(msg.contains("vehicle.mass"), "{msg}");
    assert!(msg.contains("why"), "{msg}");
    no_stray_nulls(&v, "");
    // And it serialises and parses back.
    let text = serde_json::to_string(&v).unwrap();
    let back: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(back, v);
}

/// A small valid hand-made file (two segments, one chart, one yaw piece).
fn hand_made() -> Value {
    let mut c = vec![vec![0.0; 8]; 3];
    c[0][1] = 1.0;
    c[2][0] = 1.0;
    let mut c2 = vec![vec![0.0; 8]; 3];
    c2[0][0] = 1.0;
    c2[0][1] = 1.0;
    c2[2][0] = 1.0;
    json!({
        "format": 1, "problem": "h", "status": "optimal", "message": "", "gravity": 9.81,
        "vehicle": { "mass": 0.03, "inertia": [1.43e-5, 1.43e-5, 2.89e-5], "arm_length": 0.043,
                     "k_f": 2.3e-8, "k_m": 7.8e-10, "max_rotor_speed": 2500.0 },
        "cost": 0.0, "postures": ["+", "+"], "switch_waypoints": [],
        "segments": [
            { "start": 0.0, "duration": 1.0, "posture": "+", "coefficients": c },
            { "start": 1.0, "duration": 0.5, "posture": "+", "coefficients": c2 }
        ],
        "charts": [ { "start": 0.0, "end": 1.5, "chart": "N" } ],
        "yaw": [ { "start": 0.0, "duration": 1.5, "chart": "N", "coefficients": [0.1, 0, 0, 0, 0, 0, 0, 0] } ],
        "search": { "method": "fixed", "sequences": 1, "nodes": 1, "qp_solves": 1, "pruned": 0,
                    "infeasible": 0, "rejected": 0, "lower_bound": 0.0, "seconds": 0.0 }
    })
}

#[test]
fn reads_a_hand_made_file() {
    let t = read_trajectory(&hand_made()).unwrap();
    assert_eq!(t.knots, vec![0.0, 1.0, 1.5]);
    assert_eq!(t.segments.len(), 2);
    assert_eq!(t.segments[1].coeffs[0][1], 1.0);
    assert_eq!(t.segments[1].posture, Posture::Plus);
    assert_eq!(t.yaw[0].coeffs[0], 0.1);
    assert_eq!(t.vehicle, Vehicle::crazyflie2());
    assert_eq!(t.end_time(), 1.5);
}

#[test]
fn read_errors_name_the_key() {
    let cases: Vec<(Box<dyn Fn(&mut Value)>, &str)> = vec![
        (
            Box::new(|v| drop(v.as_object_mut().unwrap().remove("segments"))),
            "segments: missing key",
        ),
        (Box::new(|v| v["format"] = json!(2)), "format"),
        (Box::new(|v| v["status"] = json!("great")), "status"),
        (Box::new(|v| v["gravity"] = json!(-1)), "gravity"),
        (
            Box::new(|v| drop(v["vehicle"].as_object_mut().unwrap().remove("k_m"))),
            "vehicle.k_m: missing key",
        ),
        (
            Box::new(|v| v["vehicle"]["inertia"] = json!([1, 2])),
            "vehicle.inertia",
        ),
        (
            Box::new(|v| v["segments"][1]["coefficients"][2] = json!([1, 2, 3])),
            "segments[1].coefficients[2]",
        ),
        (
            Box::new(|v| v["segments"][0]["coefficients"][0][3] = json!("x")),
            "segments[0].coefficients[0][3]",
        ),
        (
            Box::new(|v| v["segments"][1]["start"] = json!(1.2)),
            "segments[1].start",
        ),
        (
            Box::new(|v| v["segments"][0]["duration"] = json!(0)),
            "segments[0].duration",
        ),
        (
            Box::new(|v| v["segments"][1]["posture"] = json!("up")),
            "segments[1].posture",
        ),
        (
            Box::new(|v| v["segments"][1]["posture"] = json!("-")),
            "switch_waypoints",
        ),
        (
            Box::new(|v| v["switch_waypoints"] = json!([5])),
            "switch_waypoints[0]",
        ),
        (
            Box::new(|v| v["charts"][0]["end"] = json!(1.0)),
            "charts[0].end",
        ),
        (
            Box::new(|v| v["charts"][0]["chart"] = json!("E")),
            "charts[0].chart",
        ),
        (Box::new(|v| v["yaw"][0]["duration"] = json!(1.0)), "yaw[0]"),
        (Box::new(|v| v["yaw"][0]["chart"] = json!("S")), "yaw[0]"),
        (Box::new(|v| v["yaw"] = json!({})), "yaw: expected an array"),
    ];
    for (edit, key) in cases {
        let mut v = hand_made();
        edit(&mut v);
        let e = read_trajectory(&v).unwrap_err();
        assert!(
            e.starts_with(key),
            "expected an error about {key}, got: {e}"
        );
    }
    assert!(read_trajectory(&json!([1, 2])).is_err());
}

// ---------------------------------------------------------------------------------------
// Round trip on the real pipeline.

/// A plan for fixed postures built from the pipeline's parts (translation -> hybrid
/// trajectory -> checks).
fn planned(problem: &Problem) -> Plan {
    problem.validate("<memory>").unwrap();
    let postures = match &problem.modes {
        Modes::Fixed(p) => p.clone(),
        _ => unreachable!(),
    };
    let program = TranslationProgram::new(problem).unwrap();
    let translation = match program.solve_fixed(&postures).unwrap() {
        Outcome::Solved(t) => t,
        Outcome::Infeasible => panic!("infeasible"),
    };
    let trajectory = flipsnap::flatness::HybridTrajectory::build(problem, &translation).unwrap();
    let checks = trajectory.checks();
    Plan {
        problem: problem.name.clone(),
        status: Status::Optimal,
        message: String::new(),
        gravity: problem.gravity,
        vehicle: problem.vehicle.clone(),
        found: Some(Found {
            postures,
            translation,
            trajectory,
            checks,
        }),
        stats: stats(),
    }
}

fn upright() -> Problem {
    let mut p = Problem::new(
        "upright",
        vec![
            Waypoint::at([0.0, 0.0, 0.0]),
            Waypoint::at([1.0, 0.5, 1.0]),
            Waypoint::at([2.0, 1.5, 1.0]),
        ],
        Timing::NominalSpeed(1.0),
    );
    p.modes = Modes::Fixed(vec![Posture::Plus, Posture::Plus]);
    p
}

/// Up and over: a free-fall switch at waypoint 2 (postures + + - -).
fn flip() -> Problem {
    let mut p = Problem::new(
        "flip",
        vec![
            Waypoint::at([0.0, 0.0, 0.0]),
            Waypoint::at([0.0, 2.5, 1.25]),
            Waypoint::at([0.0, 5.0, 2.5]),
            Waypoint::at([0.0, 7.5, 1.25]),
            Waypoint::at([0.0, 10.0, 0.0]),
        ],
        Timing::NominalSpeed(2.0),
    );
    p.modes = Modes::Fixed(vec![
        Posture::Plus,
        Posture::Plus,
        Posture::Minus,
        Posture::Minus,
    ]);
    p
}

fn close3(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= tol * (1.0 + x.abs().max(y.abs())))
}

fn round_trip(problem: &Problem) {
    let plan = planned(problem);
    let rate = 50.0;
    let v = trajectory_json(&plan, rate);
    assert_eq!(v["status"], json!("optimal"), "{}", v["message"]);
    // Key sets of the spec, in the spec's order.
    assert_eq!(keys(&v), set(&SPEC_KEYS));
    let ordered: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    assert_eq!(ordered, SPEC_KEYS.to_vec());
    let ordered: Vec<&str> = v["samples"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.as_str())
        .collect();
    assert_eq!(ordered, SPEC_SAMPLES.to_vec());
    assert_eq!(keys(&v["vehicle"]), set(&SPEC_VEHICLE));
    assert_eq!(keys(&v["search"]), set(&SPEC_SEARCH));
    assert_eq!(keys(&v["checks"]), set(&SPEC_CHECKS));
    assert_eq!(keys(&v["samples"]), set(&SPEC_SAMPLES));
    no_stray_nulls(&v, "");
    // Through the text form (as the CLI does).
    let text = serde_json::to_string(&v).unwrap();
    let parsed: Value = serde_json::from_str(&text).unwrap();
    let back = read_trajectory(&parsed).unwrap();
    let orig = &plan.found.as_ref().unwrap().trajectory;
    assert_eq!(back.knots.len(), orig.knots.len());
    assert_eq!(back.switch_waypoints, orig.switch_waypoints);
    assert_eq!(back.vehicle, orig.vehicle);
    for (a, b) in back.segments.iter().zip(&orig.segments) {
        assert_eq!(a.posture, b.posture);
        for axis in 0..3 {
            assert!(
                close3(&a.coeffs[axis], &b.coeffs[axis], 1e-15),
                "coefficients"
            );
        }
    }
    // States equal at random instants (and at the knots).
    let end = orig.end_time();
    let mut rng = crate::util::Rng(0x2545F4914F6CDD1D);
    let mut instants: Vec<f64> = orig.knots.clone();
    for _ in 0..40 {
        instants.push(end * rng.next());
    }
    for &t in &instants {
        let (s0, s1) = (orig.state(t), back.state(t));
        assert_eq!(s0.mode, s1.mode, "t={t}");
        assert!(close3(&s0.position, &s1.position, 1e-12), "t={t}");
        assert!(close3(&s0.quaternion, &s1.quaternion, 1e-9), "t={t}");
        assert!(close3(&s0.rotor_speeds, &s1.rotor_speeds, 1e-9), "t={t}");
    }
    // Samples: equal columns, first at 0, last at the end, values = state(t).
    let samples = &v["samples"];
    let t: Vec<f64> = samples["t"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(t, sample_times(end, rate));
    assert_eq!(t[0], 0.0);
    assert_eq!(*t.last().unwrap(), end);
    for k in SPEC_SAMPLES.iter().filter(|k| **k != "rate_hz") {
        assert_eq!(samples[*k].as_array().unwrap().len(), t.len(), "column {k}");
    }
    let i = t.len() / 3;
    let s = orig.state(t[i]);
    assert_eq!(samples["mode"][i], json!(s.mode.label()));
    assert_eq!(samples["thrust"][i].as_f64().unwrap(), s.thrust);
    // Cost recomputable from the segments (the file's, after reading back).
    let cost = v["cost"].as_f64().unwrap();
    assert!(
        (cost_of(&back) - cost).abs() <= 1e-9 * cost.abs().max(1e-12),
        "{} vs {cost}",
        cost_of(&back)
    );
    // The postures and switch waypoints agree with the segments.
    let postures: Vec<String> = back
        .segments
        .iter()
        .map(|s| s.posture.symbol().to_string())
        .collect();
    assert_eq!(v["postures"], json!(postures));
}

#[test]
fn round_trip_upright() {
    round_trip(&upright());
}

#[test]
fn round_trip_through_a_free_fall_switch() {
    let p = flip();
    round_trip(&p);
    let plan = planned(&p);
    assert_eq!(trajectory_json(&plan, 20.0)["switch_waypoints"], json!([2]));
}

#[test]
fn invalid_rate_is_status_error() {
    let plan = planned(&upright());
    for rate in [0.0, -5.0, f64::NAN] {
        let v = trajectory_json(&plan, rate);
        assert_eq!(v["status"], json!("error"));
        assert!(v["message"].as_str().unwrap().contains("rate"));
    }
}

#[test]
fn json_numbers_round_trip_exactly() {
    // The coefficients are "exact f64 values": serde_json writes the shortest representation
    // that reads back to the same double; check that its reader does read it back exactly
    // on coefficient-like magnitudes and on arbitrary bit patterns.
    let mut rng = crate::util::Rng(88172645463325252);
    let mut bad = Vec::new();
    for i in 0..50_000 {
        let seed = rng.next_u64();
        let x = if i % 2 == 0 {
            f64::from_bits(seed)
        } else {
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 10f64.powi((seed % 13) as i32 - 6)
        };
        if !x.is_finite() {
            continue;
        }
        let v: Value = serde_json::from_str(&serde_json::to_string(&json!([x])).unwrap()).unwrap();
        if v[0].as_f64() != Some(x) {
            bad.push(x);
        }
    }
    assert!(
        bad.is_empty(),
        "{} numbers changed, e.g. {:?}",
        bad.len(),
        &bad[..bad.len().min(3)]
    );
}

#[test]
fn limit_reached_with_incumbent_carries_the_trajectory() {
    let mut plan = planned(&upright());
    plan.status = Status::LimitReached;
    plan.message = "node limit: gap 3.5".into();
    let v = trajectory_json(&plan, 20.0);
    assert_eq!(v["status"], json!("limit_reached"));
    assert_eq!(keys(&v), set(&SPEC_KEYS));
    let back = read_trajectory(&v).unwrap();
    assert_eq!(
        back.segments,
        plan.found.as_ref().unwrap().trajectory.segments
    );
}

#[test]
fn non_finite_trajectory_becomes_status_error() {
    let mut plan = planned(&upright());
    plan.found.as_mut().unwrap().trajectory.segments[1].coeffs[2][5] = f64::NAN;
    let v = trajectory_json(&plan, 20.0);
    assert_eq!(v["status"], json!("error"));
    assert!(
        v["message"]
            .as_str()
            .unwrap()
            .contains("segments.coefficients"),
        "{}",
        v["message"]
    );
    assert!(v.get("samples").is_none());
    no_stray_nulls(&v, "");
}

/// Every number position of a JSON value, as a path of indices/keys.
fn number_paths(v: &Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match v {
        Value::Number(_) => out.push(path.clone()),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(i.to_string());
                number_paths(x, path, out);
                path.pop();
            }
        }
        Value::Object(m) => {
            for (k, x) in m {
                if k == "samples" {
                    continue;
                }
                path.push(k.clone());
                number_paths(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

fn at_mut<'a>(v: &'a mut Value, path: &[String]) -> &'a mut Value {
    path.iter().fold(v, |v, k| match v {
        Value::Array(a) => &mut a[k.parse::<usize>().unwrap()],
        Value::Object(m) => m.get_mut(k).unwrap(),
        _ => unreachable!(),
    })
}

#[test]
fn accepted_files_never_panic_downstream() {
    // Mutate one number of a real file at a time; whatever read_trajectory accepts must
    // evaluate, simulate and plot without panicking (errors are fine).
    let plan = planned(&flip());
    let good = trajectory_json(&plan, 10.0);
    let mut paths = Vec::new();
    number_paths(&good, &mut Vec::new(), &mut paths);
    let mut rng = crate::util::Rng(0x9E3779B97F4A7C15);
    let mut next = || rng.next_u64();
    let (mut accepted, mut rejected) = (0, 0);
    for _ in 0..80 {
        let path = &paths[(next() % paths.len() as u64) as usize];
        let mut v = good.clone();
        let old = at_mut(&mut v, path).as_f64().unwrap();
        let new = match next() % 6 {
            0 => 0.0,
            1 => -old,
            2 => old * 1e6,
            3 => 1e-300,
            4 => old + 1e-3,
            _ => 1e300,
        };
        *at_mut(&mut v, path) = json!(new);
        let plot = next() % 3 == 0;
        let result = std::panic::catch_unwind(|| {
            let Ok(traj) = read_trajectory(&v) else {
                return false;
            };
            let end = traj.end_time();
            for k in 0..=20 {
                let _ = traj.state(end * k as f64 / 20.0);
            }
            let opts = flipsnap::tools::SimOptions {
                duration: Some(0.05),
                ..Default::default()
            };
            let _ = flipsnap::tools::simulate(&traj, &opts);
            if plot {
                let _ = flipsnap::tools::figure_svg(&traj, "fuzz");
            }
            true
        });
        match result {
            Ok(true) => accepted += 1,
            Ok(false) => rejected += 1,
            Err(_) => panic!("panic after setting {} from {old} to {new}", path.join(".")),
        }
    }
    assert!(
        accepted > 5 && rejected > 5,
        "{accepted} accepted, {rejected} rejected"
    );
}

/// The streaming writer gives the bytes of the pretty-printed value, on a full plan, on every
/// status without trajectory, and on plans with non-finite numbers (header, trajectory and
/// samples), where both turn the file into status `error` naming the same key.
#[test]
fn streamed_bytes_equal_the_pretty_printed_value() {
    use flipsnap::files::{trajectory_json_bytes, write_trajectory_json};
    use std::{cell::RefCell, rc::Rc};
    /// An output that `open` empties (the writer starts over after a non-finite number).
    struct Shared(Rc<RefCell<Vec<u8>>>);
    impl std::io::Write for Shared {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.borrow_mut().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let same = |plan: &flipsnap::Plan, rate: f64| {
        let value = trajectory_json(plan, rate);
        let bytes = trajectory_json_bytes(plan, rate);
        let out = Rc::new(RefCell::new(Vec::new()));
        let mut opened = 0;
        write_trajectory_json(plan, rate, &mut || {
            opened += 1;
            out.borrow_mut().clear();
            Ok(Shared(out.clone()))
        })
        .unwrap();
        assert!(opened >= 1);
        let mut line = bytes.clone();
        line.push(b'\n');
        assert_eq!(*out.borrow(), line, "streamed = bytes + newline");
        assert_eq!(
            String::from_utf8(bytes).unwrap(),
            serde_json::to_string_pretty(&value).unwrap()
        );
        value
    };
    let plan = planned(&flip());
    for rate in [10.0, 100.0, 333.0, -1.0, f64::NAN] {
        same(&plan, rate);
    }
    for status in [
        Status::Infeasible,
        Status::NotFlyable,
        Status::Error,
        Status::Optimal,
    ] {
        same(&empty_plan(status), 100.0);
    }
    let mut bad = empty_plan(Status::Infeasible);
    bad.vehicle.mass = f64::NAN;
    assert_eq!(same(&bad, 100.0)["status"], json!("error"));
    // A non-finite coefficient: the trajectory is dropped, the key named.
    let mut bad = plan.clone();
    bad.found.as_mut().unwrap().trajectory.segments[1].coeffs[2][7] = f64::INFINITY;
    let v = same(&bad, 50.0);
    assert_eq!(v["status"], json!("error"));
    assert!(
        v["message"]
            .as_str()
            .unwrap()
            .contains("segments.coefficients")
    );
    // A non-finite cost after a finite header.
    let mut bad = plan.clone();
    bad.found.as_mut().unwrap().translation.cost = f64::NAN;
    assert!(
        same(&bad, 50.0)["message"]
            .as_str()
            .unwrap()
            .contains("`cost`")
    );
    // More sequences than a double holds exactly: a decimal string.
    let mut many = plan.clone();
    many.stats.sequences = 1u128 << 70;
    let v = same(&many, 10.0);
    assert_eq!(v["search"]["sequences"], json!("1180591620717411303424"));
    many.stats.sequences = 1u128 << 53;
    assert_eq!(same(&many, 10.0)["search"]["sequences"], json!(1u64 << 53));
}
