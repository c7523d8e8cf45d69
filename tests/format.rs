//! Problem file format, version 1: the spec's example, defaults, messages, and a property
//! test that nothing panics. The bad-input cases are files: `tests/data/bad/` (see
//! `bad_inputs.rs`).

use flipsnap::files::parse_problem;
use flipsnap::model::DEFAULT_CHART_HYSTERESIS;
use flipsnap::model::Posture::{Minus as M, Plus as P};
use flipsnap::model::*;
use proptest::prelude::*;

/// The spec's example block (comments included), completed with four more waypoints so that
/// `attitude.waypoint = 4` and `window.waypoint = 2` are in range.
const SPEC_EXAMPLE: &str = r#"format = 1                       # required
name = "inverted-arrival"        # optional; defaults to the file stem
description = "free text"        # optional
gravity = 9.81                   # optional, m/s^2

[vehicle]                        # optional; every field overrides the preset
preset = "crazyflie2"            # the default and, in version 1, the only preset; its values:
mass = 0.030                     # kg
inertia = [1.43e-5, 1.43e-5, 2.89e-5]   # kg m^2, diagonal of I in the body frame
arm_length = 0.043               # m, centre to rotor; '+' layout: rotors on +b1, +b2, -b1, -b2
k_f = 2.3e-8                     # thrust coefficient, N / (rad/s)^2 (thrust = k_f s |s|)
k_m = 7.8e-10                    # drag-torque coefficient, N m / (rad/s)^2
max_rotor_speed = 2500.0         # rad/s; a trajectory needing |s_i| above this is not flyable

[timing]                         # exactly one of the two
nominal_speed = 2.0              # m/s: T_j = |w_{j+1} - w_j| / nominal_speed
# durations = [1.0, 1.5, 2.0]    # s, one per segment, each > 0

[[waypoints]]                    # at least 2
position = [0.0, 0.0, 0.0]       # required
# velocity = [0.0, 0.0, 0.0]     # optional derivative constraints at this waypoint
# acceleration = [0.0, 0.0, 0.0]
# jerk = [0.0, 0.0, 0.0]
# yaw = 0.0                      # optional, in the yaw chart active at this waypoint
# First and last waypoint: velocity, acceleration and jerk default to zero (hover).

[[waypoints]]
position = [0.0, 2.0, 1.0]
velocity = [0.0, 2.0, 0.5]

[[waypoints]]
position = [0.0, 4.0, 2.0]
acceleration = [0.0, 0.0, -9.81]
jerk = [0.0, 1.0, 0.0]
yaw = 0.25

[[waypoints]]
position = [0.0, 6.0, 2.0]

[[waypoints]]
position = [0.0, 8.0, 2.0]
velocity = [0.0, 0.0, 0.0]

[modes]
# Either a fixed posture for every segment ("+" thrust along b3, "-" against it) ...
# postures = ["+", "+", "-", "-"]
# ... or a search over posture sequences (the default when `postures` is absent):
search = "branch-and-bound"      # or "exhaustive" (every sequence; the reference the search must match)
# start = "+"                    # optional: posture of the first segment
# end = "-"                      # optional: posture of the last segment
# max_switches = 3               # optional: at most this many posture changes
chart_hysteresis = 0.5           # alpha in (0, 1) of the N/S chart guards (paper eqs. 13-14)

[[attitude]]                     # angle(b3, axis) <= half_angle_deg, posture-aware
axis = [0.0, 0.0, -1.0]          # any non-zero vector, normalised on reading
half_angle_deg = 20.0            # in (0, 90]
waypoint = 4                     # at that waypoint's instant, or ...
# time = [3.0, 3.4]              # ... at `samples` evenly spaced instants of [t0, t1], ends included
# samples = 9

[[attitude]]
axis = [0.0, 3.0, 4.0]
half_angle_deg = 90
time = [0.5, 1.5]
samples = 9

[[corridor]]                     # the listed segments stay inside an axis-aligned box
segments = [0, 1]
min = [-1.0, -1.0, 0.0]
max = [1.0, 6.0, 3.0]
samples = 16                     # instants per segment, evenly spaced in [0, T_j], ends included

[[window]]                       # a narrow window passed knife-edge (paper section VI-C)
waypoint = 2                     # the window centre is this waypoint's position
narrow_axis = [1.0, 0.0, 0.0]    # velocity along it is zero at the passage (paper eq. 26)
half_angle_deg = 10.0            # b3 within this angle of narrow_axis ...
before = 0.1                     # ... during [t_w - before, t_w + after], s
after = 0.1
samples = 5                      # instants on each side, evenly spaced, t_w excluded

[bench]
sequences = [["+", "+", "-", "-"], ["+", "-", "-", "+"]]
"#;

#[test]
fn spec_example_parses_to_the_expected_problem() {
    let p = parse_problem(SPEC_EXAMPLE, "problems/spec.toml").expect("the spec example parses");
    let mut wps: Vec<Waypoint> = [
        [0.0, 0.0, 0.0],
        [0.0, 2.0, 1.0],
        [0.0, 4.0, 2.0],
        [0.0, 6.0, 2.0],
        [0.0, 8.0, 2.0],
    ]
    .into_iter()
    .map(Waypoint::at)
    .collect();
    wps[1].velocity = Some([0.0, 2.0, 0.5]);
    wps[2].acceleration = Some([0.0, 0.0, -9.81]);
    wps[2].jerk = Some([0.0, 1.0, 0.0]);
    wps[2].yaw = Some(0.25);
    wps[4].velocity = Some([0.0, 0.0, 0.0]);
    let expected = Problem {
        name: "inverted-arrival".into(),
        description: "free text".into(),
        gravity: 9.81,
        vehicle: Vehicle {
            mass: 0.030,
            inertia: [1.43e-5, 1.43e-5, 2.89e-5],
            arm_length: 0.043,
            k_f: 2.3e-8,
            k_m: 7.8e-10,
            max_rotor_speed: 2500.0,
        },
        timing: Timing::NominalSpeed(2.0),
        waypoints: wps,
        modes: Modes::Search {
            method: SearchMethod::BranchAndBound,
            rules: SequenceRules::default(),
        },
        chart_hysteresis: 0.5,
        attitude: vec![
            AttitudeConstraint {
                axis: [0.0, 0.0, -1.0],
                half_angle: std::f64::consts::PI / 9.0,
                when: AttitudeWhen::Waypoint(4),
            },
            AttitudeConstraint {
                axis: [0.0, 0.6, 0.8],
                half_angle: std::f64::consts::FRAC_PI_2,
                when: AttitudeWhen::Interval {
                    t0: 0.5,
                    t1: 1.5,
                    samples: 9,
                },
            },
        ],
        corridors: vec![Corridor {
            segments: vec![0, 1],
            min: [-1.0, -1.0, 0.0],
            max: [1.0, 6.0, 3.0],
            samples: 16,
        }],
        windows: vec![Window {
            waypoint: 2,
            narrow_axis: [1.0, 0.0, 0.0],
            half_angle: std::f64::consts::PI / 18.0,
            before: 0.1,
            after: 0.1,
            samples: 5,
        }],
        bench: BenchSpec {
            sequences: vec![vec![P, P, M, M], vec![P, M, M, P]],
        },
        yaw_objective: YawObjective::Acceleration,
    };
    // angles and normalised axes agree to rounding; everything else exactly
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-15;
    for (a, e) in p.attitude.iter().zip(&expected.attitude) {
        assert!(
            close(a.half_angle, e.half_angle),
            "{} vs {}",
            a.half_angle,
            e.half_angle
        );
        assert!(
            a.axis.iter().zip(&e.axis).all(|(x, y)| close(*x, *y)),
            "{:?}",
            a.axis
        );
    }
    assert!(close(
        p.windows[0].half_angle,
        expected.windows[0].half_angle
    ));
    let mut q = p.clone();
    for (a, e) in q.attitude.iter_mut().zip(&expected.attitude) {
        a.half_angle = e.half_angle;
        a.axis = e.axis;
    }
    q.windows[0].half_angle = expected.windows[0].half_angle;
    assert_eq!(q, expected);
    // and the timing rule gives T_j = |w_{j+1} - w_j| / v
    let d = p.durations();
    assert!(close(d[0], 5f64.sqrt() / 2.0) && close(d[3], 1.0), "{d:?}");
}

const HEAD: &str = "format = 1
[timing]
nominal_speed = 2.0
[[waypoints]]
position = [0.0, 0.0, 0.0]
[[waypoints]]
position = [0.0, 2.0, 1.0]
[[waypoints]]
position = [0.0, 4.0, 0.0]
";

fn ok(text: &str) -> Problem {
    match parse_problem(text, "dir/case.toml") {
        Ok(p) => p,
        Err(e) => panic!("expected Ok, got {e}\n--- text:\n{text}"),
    }
}

#[test]
fn defaults_are_applied() {
    let p = ok(HEAD);
    assert_eq!(p.name, "case", "name defaults to the file stem");
    assert_eq!(p.description, "");
    assert_eq!(p.gravity, 9.81);
    assert_eq!(p.vehicle, Vehicle::crazyflie2());
    assert_eq!(
        p.modes,
        Modes::Search {
            method: SearchMethod::BranchAndBound,
            rules: SequenceRules::default()
        }
    );
    assert_eq!(p.chart_hysteresis, DEFAULT_CHART_HYSTERESIS);
    assert_eq!(DEFAULT_CHART_HYSTERESIS, 0.5);
    // hover ends are left to the solver: None in the problem
    for w in [&p.waypoints[0], &p.waypoints[2]] {
        assert_eq!(
            (w.velocity, w.acceleration, w.jerk, w.yaw),
            (None, None, None, None)
        );
    }
    assert!(p.attitude.is_empty() && p.corridors.is_empty() && p.windows.is_empty());
    assert!(p.bench.sequences.is_empty());
    assert_eq!(
        p.yaw_objective,
        YawObjective::Acceleration,
        "[yaw] minimize default"
    );
    for (name, obj) in [
        ("acceleration", YawObjective::Acceleration),
        ("jerk", YawObjective::Jerk),
        ("snap", YawObjective::Snap),
    ] {
        let p = ok(&format!("{HEAD}[yaw]\nminimize = \"{name}\"\n"));
        assert_eq!(p.yaw_objective, obj);
        assert_eq!(obj.name(), name);
    }
    assert_eq!(
        ok(&format!("{HEAD}[yaw]\n")).yaw_objective,
        YawObjective::Acceleration
    );

    // [modes] without search: branch-and-bound; the other method by name; rules read
    let p = ok(&format!(
        "{HEAD}[modes]\nchart_hysteresis = 0.25\nend = \"-\"\n"
    ));
    assert_eq!(p.chart_hysteresis, 0.25);
    assert_eq!(
        p.modes,
        Modes::Search {
            method: SearchMethod::BranchAndBound,
            rules: SequenceRules {
                start: None,
                end: Some(M),
                max_switches: None
            }
        }
    );
    let p = ok(&format!(
        "{HEAD}[modes]\nsearch = \"exhaustive\"\nstart = \"+\"\nmax_switches = 2\n"
    ));
    assert_eq!(
        p.modes,
        Modes::Search {
            method: SearchMethod::Exhaustive,
            rules: SequenceRules {
                start: Some(P),
                end: None,
                max_switches: Some(2)
            }
        }
    );
    // a vehicle field overrides the preset, the others stay
    let p = ok(&format!("{HEAD}[vehicle]\nmass = 0.05\n"));
    assert_eq!(
        p.vehicle,
        Vehicle {
            mass: 0.05,
            ..Vehicle::crazyflie2()
        }
    );
    // integers are accepted where numbers are expected
    let p = ok(&HEAD.replace("nominal_speed = 2.0", "nominal_speed = 2"));
    assert_eq!(p.timing, Timing::NominalSpeed(2.0));
    // stems of other paths
    assert_eq!(
        parse_problem(HEAD, "a/b/exp3-window.toml").unwrap().name,
        "exp3-window"
    );
    assert_eq!(parse_problem(HEAD, "plain").unwrap().name, "plain");
}

#[test]
fn accepted_edge_cases() {
    // a modes block admitting no sequence is not an input error (the planner says infeasible)
    let p = ok(&format!(
        "{HEAD}[modes]\nstart = \"+\"\nend = \"-\"\nmax_switches = 0\n"
    ));
    assert!(matches!(
        p.modes,
        Modes::Search {
            rules: SequenceRules {
                max_switches: Some(0),
                ..
            },
            ..
        }
    ));
    // fixed postures with the hysteresis
    let p = ok(&format!(
        "{HEAD}[modes]\npostures = [\"+\", \"-\"]\nchart_hysteresis = 0.9\n"
    ));
    assert_eq!(p.modes, Modes::Fixed(vec![P, M]));
    // an attitude interval ending exactly at the end (up to the rounding of the knot sums)
    let end = ok(HEAD).end_time();
    let p = ok(&format!(
        "{HEAD}[[attitude]]\naxis = [0, 0, 2]\nhalf_angle_deg = 90\ntime = [0, {end:?}]\nsamples = 2\n"
    ));
    assert_eq!(p.attitude[0].axis, [0.0, 0.0, 1.0]);
    // a window interval reaching both ends of the trajectory
    let t1 = ok(HEAD).knot_times()[1];
    let rest = end - t1;
    ok(&format!(
        "{HEAD}[[window]]\nwaypoint = 1\nnarrow_axis = [1e-300, 0, 0]\nhalf_angle_deg = 10\nbefore = {t1:?}\nafter = {rest:?}\nsamples = 1\n"
    ));
    // durations, with a zero-length segment that nominal_speed could not time
    let p = ok(
        "format = 1\n[timing]\ndurations = [1, 2.5]\n[[waypoints]]\nposition = [0,0,0]\n[[waypoints]]\nposition = [0,0,0]\n[[waypoints]]\nposition = [1,0,0]\n",
    );
    assert_eq!(p.durations(), vec![1.0, 2.5]);
    // bench sequences
    let p = ok(&format!(
        "{HEAD}[bench]\nsequences = [[\"-\", \"-\"], [\"+\", \"-\"]]\n"
    ));
    assert_eq!(p.bench.sequences, vec![vec![M, M], vec![P, M]]);
    // attitude at the last waypoint
    ok(&format!(
        "{HEAD}[[attitude]]\naxis = [0, 0, 1]\nhalf_angle_deg = 45\nwaypoint = 2\n"
    ));
}

/// The head followed by `t`.
fn tail(t: &str) -> String {
    format!("{HEAD}{t}")
}

/// Top-level keys go before the first table.
fn top(t: &str) -> String {
    HEAD.replacen("format = 1\n", &format!("format = 1\n{t}"), 1)
}

#[test]
fn messages_say_what_was_expected_and_found() {
    let e = parse_problem(&top("gravity = nan\n"), "f.toml").unwrap_err();
    assert_eq!(
        e.to_string(),
        "f.toml: line 2: gravity: a finite number, found NaN"
    );
    let e = parse_problem(&tail("[vehicle]\nmass = -1\n"), "f.toml").unwrap_err();
    assert_eq!(
        e.to_string(),
        "f.toml: line 11: vehicle.mass: a number > 0, found -1"
    );
    let e = parse_problem(&top("gravity = \"g\"\n"), "f.toml").unwrap_err();
    assert!(
        e.expected.contains("string") && e.expected.contains("number"),
        "{e}"
    );
    let e = parse_problem(&tail("[modes]\nsearch = \"greedy\"\n"), "f.toml").unwrap_err();
    assert!(
        e.expected.contains("greedy") && e.expected.contains("exhaustive"),
        "{e}"
    );
    let e = parse_problem(&tail("[[window]]\nwaypoint = 1\nnarrow_axis = [1, 0, 0]\nhalf_angle_deg = 10\nbefore = 0.1\nafter = 0.1\nsamples = 2\nwidth = 1\n"), "f.toml").unwrap_err();
    assert!(e.expected.contains("unknown field `width`"), "{e}");
    let e = parse_problem("format = 1\n[timing]\nnominal_speed = 1\n", "f.toml").unwrap_err();
    assert_eq!(
        e.to_string(),
        "f.toml: waypoints: at least 2 waypoints ([[waypoints]] tables), found 0"
    );
}

#[test]
fn validate_checks_problems_built_in_code() {
    let wps = vec![Waypoint::at([0.0, 0.0, 0.0]), Waypoint::at([1.0, 0.0, 0.0])];
    let good = Problem::new("code", wps.clone(), Timing::NominalSpeed(1.0));
    assert_eq!(good.validate("<memory>"), Ok(()));

    let one = Problem::new("code", wps[..1].to_vec(), Timing::NominalSpeed(1.0));
    let e = one.validate("<memory>").unwrap_err();
    assert_eq!(
        (e.file.as_str(), e.key.as_str(), e.line),
        ("<memory>", "waypoints", None)
    );

    let mut p = good.clone();
    p.attitude.push(AttitudeConstraint {
        axis: [0.0, 0.0, 2.0],
        half_angle: 0.1,
        when: AttitudeWhen::Waypoint(0),
    });
    assert_eq!(
        p.validate("<memory>").unwrap_err().key,
        "attitude[0].axis",
        "axes must be unit vectors"
    );
    p.attitude[0].axis = [0.0, 0.0, 1.0];
    assert_eq!(p.validate("<memory>"), Ok(()));
    p.attitude[0].half_angle = 1.6;
    assert_eq!(
        p.validate("<memory>").unwrap_err().key,
        "attitude[0].half_angle_deg"
    );
    p.attitude[0].half_angle = std::f64::consts::FRAC_PI_2;
    assert_eq!(p.validate("<memory>"), Ok(()));
    p.attitude[0].when = AttitudeWhen::Interval {
        t0: 0.0,
        t1: 1.0,
        samples: 1,
    };
    assert_eq!(
        p.validate("<memory>").unwrap_err().key,
        "attitude[0].samples"
    );

    let mut p = good.clone();
    p.modes = Modes::Fixed(vec![]);
    assert_eq!(p.validate("<memory>").unwrap_err().key, "modes.postures");
    let mut p = good.clone();
    p.bench.sequences = vec![vec![P, M]];
    assert_eq!(
        p.validate("<memory>").unwrap_err().key,
        "bench.sequences[0]"
    );
    let mut p = good.clone();
    p.windows.push(Window {
        waypoint: 1,
        narrow_axis: [1.0, 0.0, 0.0],
        half_angle: 0.2,
        before: 0.1,
        after: 0.0,
        samples: 1,
    });
    assert_eq!(
        p.validate("<memory>").unwrap_err().key,
        "window[0].waypoint",
        "2 waypoints have no interior one"
    );
    let mut p = good;
    p.timing = Timing::Durations(vec![f64::NAN]);
    assert_eq!(
        p.validate("<memory>").unwrap_err().key,
        "timing.durations[0]"
    );
}

/// Pieces that are likely to break a file in interesting ways.
const SNIPPETS: &[&str] = &[
    "nan",
    "-inf",
    "inf",
    "1e308",
    "-1e308",
    "1e-320",
    "0",
    "-1",
    "0.0",
    "\"x\"",
    "\"+\"",
    "\"-\"",
    "[",
    "]",
    "[]",
    "[[",
    "]]",
    "=",
    ",",
    "\n",
    "#",
    "\"",
    "true",
    "1979-05-27",
    "{}",
    "[[window]]\n",
    "[[attitude]]\n",
    "[modes]\n",
    "[bench]\n",
    "samples = 0\n",
    "waypoint = 9\n",
    "postures = [\"+\"]\n",
    "99999999999999999999",
    "\u{e9}",
    "\u{1F600}",
    "'",
    "\"\"\"",
    "\t",
    "\r\n",
    "0x10",
    "+1",
];

fn check_outcome(text: &str) -> Result<(), TestCaseError> {
    match parse_problem(text, "fuzz/p.toml") {
        Ok(p) => {
            // whatever parses satisfies the semantic rules, with usable timing
            prop_assert_eq!(p.validate("x"), Ok(()));
            let d = p.durations();
            prop_assert_eq!(d.len(), p.waypoints.len() - 1);
            prop_assert!(d.iter().all(|t| t.is_finite() && *t > 0.0));
            prop_assert!(p.end_time().is_finite());
        }
        Err(e) => {
            prop_assert_eq!(e.file.as_str(), "fuzz/p.toml");
            prop_assert!(!e.key.is_empty() && !e.expected.is_empty());
            if let Some(l) = e.line {
                prop_assert!(
                    l >= 1 && l <= text.lines().count() + 1,
                    "line {} of {}",
                    l,
                    text.lines().count()
                );
            }
            let _ = e.to_string();
        }
    }
    Ok(())
}

fn char_floor(s: &str, i: usize) -> usize {
    let mut i = i.min(s.len());
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn mutations_of_a_valid_file_never_panic(
        edits in prop::collection::vec((any::<prop::sample::Index>(), 0usize..12, prop::sample::select(SNIPPETS)), 1..4)
    ) {
        let mut text = SPEC_EXAMPLE.to_string();
        for (at, del, ins) in edits {
            let a = char_floor(&text, at.index(text.len() + 1));
            let b = char_floor(&text, a + del);
            text.replace_range(a..b.max(a), ins);
        }
        check_outcome(&text)?;
    }

    #[test]
    fn numbers_replaced_by_any_float_never_panic(
        picks in prop::collection::vec((any::<prop::sample::Index>(), prop::num::f64::ANY), 1..4)
    ) {
        // replace numbers of the example (found by a simple scan) with arbitrary floats
        let text = SPEC_EXAMPLE;
        let spans: Vec<(usize, usize)> = {
            let b = text.as_bytes();
            let mut v = Vec::new();
            let mut i = 0;
            while i < b.len() {
                if b[i].is_ascii_digit() && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')) {
                    let s = i;
                    while i < b.len() && (b[i].is_ascii_digit() || b"._eE-".contains(&b[i])) { i += 1; }
                    v.push((s, i));
                } else { i += 1; }
            }
            v
        };
        let mut chosen: Vec<(usize, usize, f64)> = picks.iter().map(|(ix, x)| { let (s, e) = spans[ix.index(spans.len())]; (s, e, *x) }).collect();
        chosen.sort_by_key(|c| std::cmp::Reverse(c.0));
        chosen.dedup_by_key(|c| c.0);
        let mut t = text.to_string();
        for (s, e, x) in chosen {
            let lit = if x.is_nan() { "nan".to_string() } else if x.is_infinite() { if x > 0.0 { "inf".into() } else { "-inf".into() } } else { format!("{x:?}") };
            t.replace_range(s..e, &lit);
        }
        check_outcome(&t)?;
    }

    #[test]
    fn garbage_never_panics(text in "[\\[\\]a-z_=\" 0-9.,+\\n#-]{0,300}") {
        check_outcome(&text)?;
    }

    #[test]
    fn garbage_after_a_valid_head_never_panics(rest in "\\PC{0,120}") {
        check_outcome(&format!("{HEAD}{rest}"))?;
    }
}

// ---------------------------------------------------------------------------------------------
// The shipped problems (problems/*.toml) and the documentation's example. What the planner
// makes of them is tested in tests/experiments.rs.

use crate::util::{problems_dir, shipped};

#[test]
fn every_shipped_problem_parses_with_its_stem_and_a_description() {
    let mut n = 0;
    for entry in std::fs::read_dir(problems_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let p = parse_problem(&text, &path.display().to_string()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            p.name,
            path.file_stem().unwrap().to_str().unwrap(),
            "name = file stem"
        );
        assert!(
            p.description.len() > 80,
            "{}: say what it reproduces and assumes",
            p.name
        );
        for s in &p.bench.sequences {
            assert_eq!(s.len(), p.segment_count());
        }
        n += 1;
    }
    assert!(n >= 6, "found {n} problems");
}

#[test]
fn the_documented_example_parses() {
    let doc = include_str!("../docs/problem-format.md");
    let start = doc.rfind("```toml\n").expect("a toml block") + "```toml\n".len();
    let block = &doc[start..start + doc[start..].find("```").unwrap()];
    let p = parse_problem(block, "docs/hop.toml").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(p.name, "hop");
    assert_eq!(p.bench.sequences, vec![vec![P, M], vec![M, M]]);
    assert_eq!(
        p.modes,
        Modes::Search {
            method: SearchMethod::BranchAndBound,
            rules: SequenceRules {
                start: None,
                end: Some(M),
                max_switches: None
            }
        }
    );
}

/// The paper's section VI set-ups as the text states them.
#[test]
fn shipped_problems_match_the_paper_setups() {
    let speed = |p: &Problem| match p.timing {
        Timing::NominalSpeed(v) => v,
        _ => panic!("{}: nominal_speed expected", p.name),
    };
    // experiment 1: five waypoints in the y-z plane, 10 m along y and 5 m along z, v = 2
    let e1a = shipped("exp1a-mid-switch");
    let e1b = shipped("exp1b-two-switches");
    let e1s = shipped("exp1-search");
    assert_eq!(e1a.waypoints, e1b.waypoints);
    assert_eq!(e1a.waypoints, e1s.waypoints);
    for p in [&e1a, &e1b, &e1s] {
        assert_eq!(p.waypoints.len(), 5);
        assert_eq!(speed(p), 2.0);
        assert!(
            p.waypoints.iter().all(|w| w.position[0] == 0.0),
            "planar in y-z"
        );
        let (a, b) = (p.waypoints[0].position, p.waypoints[4].position);
        assert_eq!([b[1] - a[1], b[2] - a[2]], [10.0, 5.0]);
    }
    assert_eq!(
        e1a.modes,
        Modes::Fixed(vec![P, P, M, M]),
        "switch at the middle waypoint, inverted at the end"
    );
    assert_eq!(
        e1b.modes,
        Modes::Fixed(vec![P, M, M, P]),
        "switches at the paper's 2nd and 4th waypoints"
    );
    assert!(matches!(
        e1s.modes,
        Modes::Search {
            method: SearchMethod::BranchAndBound,
            rules: SequenceRules { end: Some(M), .. }
        }
    ));
    assert_eq!(
        e1s.bench.sequences,
        vec![vec![P, P, M, M], vec![P, M, M, P]]
    );

    // experiment 2: five waypoints, v = 4.5, two switches, corridors
    let e2 = shipped("exp2-agile");
    assert_eq!((e2.waypoints.len(), speed(&e2)), (5, 4.5));
    assert_eq!(e2.modes, Modes::Fixed(vec![P, M, M, P]));
    // every segment has a corridor box, and no box meets the 2 m x 9 m obstacle
    for j in 0..4 {
        assert!(
            e2.corridors.iter().any(|c| c.segments.contains(&j)),
            "segment {j} unguarded"
        );
    }
    let (lo, hi) = EXP2_OBSTACLE;
    assert_eq!([hi[1] - lo[1], hi[2] - lo[2]], [2.0, 9.0]);
    for c in &e2.corridors {
        let disjoint = (0..3).any(|i| c.max[i] < lo[i] || c.min[i] > hi[i]);
        assert!(disjoint, "corridor {c:?} meets the obstacle");
    }

    // experiment 3: v = 4, window along x at the only switch, theta = 10 deg, inverted arrival
    for stem in ["exp3-window", "exp3-window-search"] {
        let p = shipped(stem);
        assert_eq!(speed(&p), 4.0);
        assert_eq!(p.windows.len(), 1);
        let w = &p.windows[0];
        assert_eq!(w.narrow_axis, [1.0, 0.0, 0.0]);
        assert!((w.half_angle - 10f64.to_radians()).abs() < 1e-15);
        let non_planar = p.waypoints.iter().any(|q| q.position[0] != 0.0)
            && p.waypoints.iter().any(|q| q.position[2] != 0.0);
        assert!(non_planar);
        match &p.modes {
            Modes::Fixed(s) => {
                assert_eq!(s, &vec![P, P, M, M]);
                assert_eq!(w.waypoint, 2, "the window is at the switch");
            }
            Modes::Search { rules, .. } => {
                assert_eq!(rules.end, Some(M));
                assert_eq!(p.bench.sequences, vec![vec![P, P, M, M]]);
            }
        }
    }
}

/// The obstacle of exp2-agile (see its description): `min`, `max` in m (x unbounded).
const EXP2_OBSTACLE: ([f64; 3], [f64; 3]) = ([-1e9, 9.0, -7.0], [1e9, 11.0, 2.0]);
