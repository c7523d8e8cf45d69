//! Problem file format, version 1: the spec's example, defaults, every kind of bad input
//! (key and line of the error), and a fuzz test that nothing panics.

use flipsnap::files::problem_toml::parse_problem;
use flipsnap::model::mode::Posture::{Minus as M, Plus as P};
use flipsnap::model::problem::*;
use flipsnap::model::validation::{DEFAULT_CHART_HYSTERESIS, MAX_SAMPLES, validate};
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

/// One bad input: the text, a substring the error's key must contain, and a substring of the
/// line the error must point at (`None`: no line is expected).
struct Bad {
    text: String,
    key: &'static str,
    line_of: Option<&'static str>,
}

fn bad(text: impl Into<String>, key: &'static str, line_of: Option<&'static str>) -> Bad {
    Bad {
        text: text.into(),
        key,
        line_of,
    }
}

fn tail(t: &str) -> String {
    format!("{HEAD}{t}")
}

/// Top-level keys go before the first table.
fn top(t: &str) -> String {
    HEAD.replacen("format = 1\n", &format!("format = 1\n{t}"), 1)
}

fn bad_cases() -> Vec<Bad> {
    let att = "[[attitude]]\naxis = [0, 0, 1]\nhalf_angle_deg = 20\n";
    let cor = "[[corridor]]\nsegments = [0, 1]\nmin = [-1, -1, -1]\nmax = [1, 5, 3]\n";
    let win = "[[window]]\nwaypoint = 1\nnarrow_axis = [1, 0, 0]\nhalf_angle_deg = 10\n";
    vec![
        // format
        bad(HEAD.replace("format = 1\n", ""), "format", None),
        bad(
            HEAD.replace("format = 1", "format = 2"),
            "format",
            Some("format = 2"),
        ),
        bad(
            HEAD.replace("format = 1", "format = \"1\""),
            "format",
            Some("format = \"1\""),
        ),
        bad(
            HEAD.replace("format = 1", "format = 1.0"),
            "format",
            Some("format = 1.0"),
        ),
        // unknown keys everywhere
        bad(tail("colour = 1\n"), "waypoints[2].colour", Some("colour")),
        bad(format!("colour = 1\n{HEAD}"), "colour", Some("colour")),
        bad(
            tail("[vehicle]\nmas = 0.1\n"),
            "vehicle.mas",
            Some("mas = 0.1"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "nominal_speed = 2.0\nspeed = 1"),
            "timing.speed",
            Some("speed = 1"),
        ),
        bad(
            HEAD.replace(
                "position = [0.0, 2.0, 1.0]",
                "position = [0.0, 2.0, 1.0]\nvel = [0, 0, 0]",
            ),
            "waypoints[1].vel",
            Some("vel ="),
        ),
        bad(
            tail("[modes]\nsearh = \"exhaustive\"\n"),
            "modes.searh",
            Some("searh"),
        ),
        bad(
            tail(&format!("{att}waypoint = 1\nangle = 3\n")),
            "attitude[0].angle",
            Some("angle = 3"),
        ),
        bad(
            tail(&format!("{cor}samples = 4\nsegment = [0]\n")),
            "corridor[0].segment",
            Some("segment = [0]"),
        ),
        bad(
            tail(&format!(
                "{win}before = 0.1\nafter = 0.1\nsamples = 2\nwidth = 0.2\n"
            )),
            "window[0].width",
            Some("width"),
        ),
        bad(
            tail("[bench]\nsequence = []\n"),
            "bench.sequence",
            Some("sequence = []"),
        ),
        // wrong TOML types
        bad(top("gravity = \"9.81\"\n"), "gravity", Some("gravity")),
        bad(
            tail("[vehicle]\ninertia = 3\n"),
            "vehicle.inertia",
            Some("inertia = 3"),
        ),
        bad(
            HEAD.replace(
                "position = [0.0, 2.0, 1.0]",
                "position = [0.0, \"two\", 1.0]",
            ),
            "waypoints[1].position[1]",
            Some("\"two\""),
        ),
        bad(
            tail("[modes]\npostures = \"+-\"\n"),
            "modes.postures",
            Some("postures"),
        ),
        bad(top("modes = 3\n"), "modes", Some("modes = 3")),
        bad(top("waypoints = 3\n"), "waypoints", None),
        bad(
            tail(&format!("{cor}samples = 2.5\n")),
            "corridor[0].samples",
            Some("samples = 2.5"),
        ),
        bad(
            tail(&format!("{att}waypoint = true\n")),
            "attitude[0].waypoint",
            Some("waypoint = true"),
        ),
        bad(top("gravity = 1979-05-27\n"), "gravity", Some("gravity")),
        // TOML syntax errors
        bad(
            top("gravity = 9.81.2\n"),
            "gravity",
            Some("gravity = 9.81.2"),
        ),
        bad(
            tail("[vehicle]\nmass = [0.1\n"),
            "vehicle.mass",
            Some("mass = [0.1"),
        ),
        bad(
            tail("[[waypoints]]\nposition = [1, 2, 3]\njerk = \n"),
            "waypoints[3].jerk",
            Some("jerk ="),
        ),
        bad(tail("[timing]\nnominal_speed = 1\n"), "timing", None),
        bad(tail("[vehicle\n"), "", Some("[vehicle")),
        // waypoints
        bad(
            "format = 1\n[timing]\nnominal_speed = 1\n",
            "waypoints",
            None,
        ),
        bad(
            "format = 1\n[timing]\nnominal_speed = 1\n[[waypoints]]\nposition = [0, 0, 0]\n",
            "waypoints",
            Some("[[waypoints]]"),
        ),
        bad(
            HEAD.replace("position = [0.0, 2.0, 1.0]", "position = [0.0, 2.0]"),
            "waypoints[1].position",
            Some("[0.0, 2.0]"),
        ),
        bad(
            HEAD.replace("position = [0.0, 2.0, 1.0]", "position = [0.0, 2.0, nan]"),
            "waypoints[1].position",
            Some("nan"),
        ),
        bad(
            HEAD.replace("position = [0.0, 2.0, 1.0]", "velocity = [0, 0, 0]"),
            "waypoints[1].position",
            Some("[[waypoints]]\nvelocity"),
        ),
        bad(
            HEAD.replace(
                "position = [0.0, 2.0, 1.0]",
                "position = [0.0, 2.0, 1.0]\nvelocity = [0, 0, 0, 0]",
            ),
            "waypoints[1].velocity",
            Some("velocity"),
        ),
        bad(
            HEAD.replace(
                "position = [0.0, 2.0, 1.0]",
                "position = [0.0, 2.0, 1.0]\nacceleration = [0, -inf, 0]",
            ),
            "waypoints[1].acceleration",
            Some("-inf"),
        ),
        bad(
            HEAD.replace(
                "position = [0.0, 2.0, 1.0]",
                "position = [0.0, 2.0, 1.0]\njerk = [0, 0]",
            ),
            "waypoints[1].jerk",
            Some("jerk"),
        ),
        bad(
            HEAD.replace(
                "position = [0.0, 2.0, 1.0]",
                "position = [0.0, 2.0, 1.0]\nyaw = nan",
            ),
            "waypoints[1].yaw",
            Some("yaw = nan"),
        ),
        bad(
            HEAD.replace(
                "position = [0.0, 2.0, 1.0]",
                "position = [0.0, 2.0, 1.0]\nyaw = [1]",
            ),
            "waypoints[1].yaw",
            Some("yaw = [1]"),
        ),
        bad(
            HEAD.replace("[0.0, 4.0, 0.0]", "[0.0, 2.0, 1.0000]"),
            "waypoints[2].position",
            Some("1.0000"),
        ),
        bad(
            HEAD.replace("[0.0, 4.0, 0.0]", "[1e308, -1e308, 0.0]"),
            "timing",
            Some("[timing]"),
        ),
        // gravity
        bad(top("gravity = 0\n"), "gravity", Some("gravity = 0")),
        bad(top("gravity = -9.81\n"), "gravity", Some("gravity = -9.81")),
        bad(top("gravity = nan\n"), "gravity", Some("gravity = nan")),
        bad(top("gravity = inf\n"), "gravity", Some("gravity = inf")),
        // vehicle
        bad(
            tail("[vehicle]\npreset = \"tello\"\n"),
            "vehicle.preset",
            Some("tello"),
        ),
        bad(
            tail("[vehicle]\nmass = 0\n"),
            "vehicle.mass",
            Some("mass = 0"),
        ),
        bad(
            tail("[vehicle]\nmass = -0.03\n"),
            "vehicle.mass",
            Some("mass = -0.03"),
        ),
        bad(
            tail("[vehicle]\ninertia = [1e-5, 0, 1e-5]\n"),
            "vehicle.inertia[1]",
            Some("inertia"),
        ),
        bad(
            tail("[vehicle]\ninertia = [1e-5, 1e-5]\n"),
            "vehicle.inertia",
            Some("inertia"),
        ),
        bad(
            tail("[vehicle]\narm_length = -0.04\n"),
            "vehicle.arm_length",
            Some("arm_length"),
        ),
        bad(tail("[vehicle]\nk_f = 0.0\n"), "vehicle.k_f", Some("k_f")),
        bad(tail("[vehicle]\nk_m = nan\n"), "vehicle.k_m", Some("k_m")),
        bad(
            tail("[vehicle]\nmax_rotor_speed = inf\n"),
            "vehicle.max_rotor_speed",
            Some("max_rotor_speed"),
        ),
        // timing
        bad(
            HEAD.replace("[timing]\nnominal_speed = 2.0\n", ""),
            "timing",
            None,
        ),
        bad(
            HEAD.replace(
                "nominal_speed = 2.0",
                "nominal_speed = 2.0\ndurations = [1, 1]",
            ),
            "timing.durations",
            Some("durations"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", ""),
            "timing",
            Some("[timing]"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "nominal_speed = 0"),
            "timing.nominal_speed",
            Some("nominal_speed"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "nominal_speed = -2"),
            "timing.nominal_speed",
            Some("nominal_speed"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "nominal_speed = nan"),
            "timing.nominal_speed",
            Some("nominal_speed"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "nominal_speed = 1e-320"),
            "timing",
            Some("[timing]"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "durations = [1]"),
            "timing.durations",
            Some("durations"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "durations = [1, 2, 3]"),
            "timing.durations",
            Some("durations"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "durations = [\n  1.0,\n  0.0,\n]"),
            "timing.durations[1]",
            Some("  0.0,"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "durations = [1.0, -1.0]"),
            "timing.durations[1]",
            Some("durations"),
        ),
        bad(
            HEAD.replace("nominal_speed = 2.0", "durations = [inf, 1.0]"),
            "timing.durations[0]",
            Some("durations"),
        ),
        // modes
        bad(
            tail("[modes]\npostures = [\"+\"]\n"),
            "modes.postures",
            Some("postures"),
        ),
        bad(
            tail("[modes]\npostures = [\"+\", \"-\", \"+\"]\n"),
            "modes.postures",
            Some("postures"),
        ),
        bad(
            tail("[modes]\npostures = [\"+\", \"x\"]\n"),
            "modes.postures[1]",
            Some("postures"),
        ),
        bad(
            tail("[modes]\npostures = [\"+\", \"-\"]\nsearch = \"exhaustive\"\n"),
            "modes.search",
            Some("search"),
        ),
        bad(
            tail("[modes]\npostures = [\"+\", \"-\"]\nstart = \"+\"\n"),
            "modes.start",
            Some("start"),
        ),
        bad(
            tail("[modes]\nend = \"-\"\npostures = [\"+\", \"-\"]\n"),
            "modes.end",
            Some("end ="),
        ),
        bad(
            tail("[modes]\npostures = [\"+\", \"-\"]\nmax_switches = 1\n"),
            "modes.max_switches",
            Some("max_switches"),
        ),
        bad(
            tail("[modes]\nsearch = \"greedy\"\n"),
            "modes.search",
            Some("greedy"),
        ),
        bad(
            tail("[modes]\nstart = \"up\"\n"),
            "modes.start",
            Some("start"),
        ),
        bad(
            tail("[modes]\nmax_switches = -1\n"),
            "modes.max_switches",
            Some("max_switches"),
        ),
        bad(
            tail("[modes]\nchart_hysteresis = 0\n"),
            "modes.chart_hysteresis",
            Some("chart_hysteresis"),
        ),
        bad(
            tail("[modes]\nchart_hysteresis = 1.0\n"),
            "modes.chart_hysteresis",
            Some("chart_hysteresis"),
        ),
        bad(
            tail("[modes]\nchart_hysteresis = -0.5\n"),
            "modes.chart_hysteresis",
            Some("chart_hysteresis"),
        ),
        bad(
            tail("[modes]\nchart_hysteresis = nan\n"),
            "modes.chart_hysteresis",
            Some("chart_hysteresis"),
        ),
        // attitude
        bad(
            tail("[[attitude]]\naxis = [0, 0, 0]\nhalf_angle_deg = 20\nwaypoint = 1\n"),
            "attitude[0].axis",
            Some("axis"),
        ),
        bad(
            tail("[[attitude]]\naxis = [0, 1]\nhalf_angle_deg = 20\nwaypoint = 1\n"),
            "attitude[0].axis",
            Some("axis"),
        ),
        bad(
            tail("[[attitude]]\naxis = [0, nan, 1]\nhalf_angle_deg = 20\nwaypoint = 1\n"),
            "attitude[0].axis",
            Some("axis"),
        ),
        bad(
            tail("[[attitude]]\nhalf_angle_deg = 20\nwaypoint = 1\n"),
            "attitude[0].axis",
            Some("[[attitude]]"),
        ),
        bad(
            tail("[[attitude]]\naxis = [0, 0, 1]\nhalf_angle_deg = 0\nwaypoint = 1\n"),
            "attitude[0].half_angle_deg",
            Some("half_angle_deg"),
        ),
        bad(
            tail("[[attitude]]\naxis = [0, 0, 1]\nhalf_angle_deg = 90.5\nwaypoint = 1\n"),
            "attitude[0].half_angle_deg",
            Some("half_angle_deg"),
        ),
        bad(
            tail("[[attitude]]\naxis = [0, 0, 1]\nhalf_angle_deg = -10\nwaypoint = 1\n"),
            "attitude[0].half_angle_deg",
            Some("half_angle_deg"),
        ),
        bad(
            tail("[[attitude]]\naxis = [0, 0, 1]\nhalf_angle_deg = nan\nwaypoint = 1\n"),
            "attitude[0].half_angle_deg",
            Some("half_angle_deg"),
        ),
        bad(
            tail("[[attitude]]\naxis = [0, 0, 1]\nwaypoint = 1\n"),
            "attitude[0].half_angle_deg",
            Some("[[attitude]]"),
        ),
        bad(
            tail(&format!("{att}waypoint = 1\ntime = [0, 1]\nsamples = 3\n")),
            "attitude[0].time",
            Some("time"),
        ),
        bad(tail(att), "attitude[0]", Some("[[attitude]]")),
        bad(
            tail(&format!("{att}waypoint = 3\n")),
            "attitude[0].waypoint",
            Some("waypoint = 3"),
        ),
        bad(
            tail(&format!("{att}waypoint = 1\nsamples = 3\n")),
            "attitude[0].samples",
            Some("samples"),
        ),
        bad(
            tail(&format!("{att}time = [1.0, 0.5]\nsamples = 3\n")),
            "attitude[0].time",
            Some("time"),
        ),
        bad(
            tail(&format!("{att}time = [-0.1, 0.5]\nsamples = 3\n")),
            "attitude[0].time",
            Some("time"),
        ),
        bad(
            tail(&format!("{att}time = [0.5, 2.5]\nsamples = 3\n")),
            "attitude[0].time",
            Some("time"),
        ),
        bad(
            tail(&format!("{att}time = [0.5, nan]\nsamples = 3\n")),
            "attitude[0].time",
            Some("time"),
        ),
        bad(
            tail(&format!("{att}time = [0.5]\nsamples = 3\n")),
            "attitude[0].time",
            Some("time"),
        ),
        bad(
            tail(&format!("{att}time = [0.1, 0.5]\n")),
            "attitude[0].samples",
            Some("[[attitude]]"),
        ),
        bad(
            tail(&format!("{att}time = [0.1, 0.5]\nsamples = 1\n")),
            "attitude[0].samples",
            Some("samples = 1"),
        ),
        bad(
            tail(&format!(
                "{att}waypoint = 0\n{att}time = [0.1, 0.5]\nsamples = {}\n",
                MAX_SAMPLES + 1
            )),
            "attitude[1].samples",
            Some("samples"),
        ),
        // corridor
        bad(
            tail(&format!("{cor}samples = 4\n").replace("[0, 1]", "[0, 2]")),
            "corridor[0].segments[1]",
            Some("segments"),
        ),
        bad(
            tail(&format!("{cor}samples = 4\n").replace("[0, 1]", "[]")),
            "corridor[0].segments",
            Some("segments"),
        ),
        bad(
            tail("[[corridor]]\nmin = [0, 0, 0]\nmax = [1, 1, 1]\nsamples = 4\n"),
            "corridor[0].segments",
            Some("[[corridor]]"),
        ),
        bad(
            tail(&format!("{cor}samples = 4\n").replace("max = [1, 5, 3]", "max = [1, -2, 3]")),
            "corridor[0].max",
            Some("max"),
        ),
        bad(
            tail(&format!("{cor}samples = 4\n").replace("min = [-1, -1, -1]", "min = [-1, -1]")),
            "corridor[0].min",
            Some("min"),
        ),
        bad(
            tail(
                &format!("{cor}samples = 4\n")
                    .replace("min = [-1, -1, -1]", "min = [-1, -inf, -1]"),
            ),
            "corridor[0].min",
            Some("min"),
        ),
        bad(
            tail(&format!("{cor}samples = 4\n").replace("max = [1, 5, 3]\n", "")),
            "corridor[0].max",
            Some("[[corridor]]"),
        ),
        bad(tail(cor), "corridor[0].samples", Some("[[corridor]]")),
        bad(
            tail(&format!("{cor}samples = 1\n")),
            "corridor[0].samples",
            Some("samples = 1"),
        ),
        bad(
            tail(&format!("{cor}samples = -3\n")),
            "corridor[0].samples",
            Some("samples = -3"),
        ),
        // window
        bad(
            tail(
                &format!("{win}before = 0.1\nafter = 0.1\nsamples = 2\n")
                    .replace("waypoint = 1", "waypoint = 0"),
            ),
            "window[0].waypoint",
            Some("waypoint = 0"),
        ),
        bad(
            tail(
                &format!("{win}before = 0.1\nafter = 0.1\nsamples = 2\n")
                    .replace("waypoint = 1", "waypoint = 2"),
            ),
            "window[0].waypoint",
            Some("waypoint = 2"),
        ),
        bad(
            tail(
                &format!("{win}before = 0.1\nafter = 0.1\nsamples = 2\n")
                    .replace("waypoint = 1", "waypoint = 7"),
            ),
            "window[0].waypoint",
            Some("waypoint = 7"),
        ),
        bad(
            tail(
                &format!("{win}before = 0.1\nafter = 0.1\nsamples = 2\n")
                    .replace("[1, 0, 0]", "[0, 0, 0]"),
            ),
            "window[0].narrow_axis",
            Some("narrow_axis"),
        ),
        bad(
            tail(
                &format!("{win}before = 0.1\nafter = 0.1\nsamples = 2\n")
                    .replace("half_angle_deg = 10", "half_angle_deg = 0"),
            ),
            "window[0].half_angle_deg",
            Some("half_angle_deg"),
        ),
        bad(
            tail(
                &format!("{win}before = 0.1\nafter = 0.1\nsamples = 2\n")
                    .replace("half_angle_deg = 10", "half_angle_deg = 95"),
            ),
            "window[0].half_angle_deg",
            Some("half_angle_deg"),
        ),
        bad(
            tail(&format!("{win}before = -0.1\nafter = 0.1\nsamples = 2\n")),
            "window[0].before",
            Some("before"),
        ),
        bad(
            tail(&format!("{win}before = 0.1\nafter = -0.1\nsamples = 2\n")),
            "window[0].after",
            Some("after"),
        ),
        bad(
            tail(&format!("{win}before = 1.2\nafter = 0.1\nsamples = 2\n")),
            "window[0].before",
            Some("before"),
        ),
        bad(
            tail(&format!("{win}before = 0.1\nafter = 1.2\nsamples = 2\n")),
            "window[0].after",
            Some("after"),
        ),
        bad(
            tail(&format!("{win}after = 0.1\nsamples = 2\n")),
            "window[0].before",
            Some("[[window]]"),
        ),
        bad(
            tail(&format!("{win}before = 0.1\nafter = 0.1\n")),
            "window[0].samples",
            Some("[[window]]"),
        ),
        bad(
            tail(&format!("{win}before = 0.1\nafter = 0.1\nsamples = 0\n")),
            "window[0].samples",
            Some("samples = 0"),
        ),
        // bench
        bad(
            tail("[bench]\nsequences = [[\"+\", \"-\"], [\"+\"]]\n"),
            "bench.sequences[1]",
            Some("sequences"),
        ),
        bad(
            tail("[bench]\nsequences = [\n  [\"+\", \"-\"],\n  [\"+\", \"*\"],\n]\n"),
            "bench.sequences[1][1]",
            Some("\"*\""),
        ),
        bad(
            tail("[bench]\nsequences = [\"+\", \"-\"]\n"),
            "bench.sequences[0]",
            Some("sequences"),
        ),
    ]
}

/// 1-based line of `needle`: the first line starting with it, else the first containing it.
fn line_containing(text: &str, needle: &str) -> usize {
    if let Some(n) = text.lines().position(|l| l.starts_with(needle)) {
        return n + 1;
    }
    let pos = text
        .find(needle)
        .unwrap_or_else(|| panic!("needle {needle:?} not in\n{text}"));
    text[..pos].matches('\n').count() + 1
}

#[test]
fn every_bad_input_names_file_key_and_line() {
    let cases = bad_cases();
    let mut failures = Vec::new();
    for (n, c) in cases.iter().enumerate() {
        let e = match parse_problem(&c.text, "dir/case.toml") {
            Ok(_) => {
                failures.push(format!("case {n} (key {}): parsed Ok\n{}", c.key, c.text));
                continue;
            }
            Err(e) => e,
        };
        let shown = e.to_string();
        let mut fail = |why: String| failures.push(format!("case {n}: {why}: {shown}\n{}", c.text));
        if e.file != "dir/case.toml" || !shown.starts_with("dir/case.toml: ") {
            fail("file not named".into());
        }
        if !e.key.contains(c.key) || e.key.is_empty() {
            fail(format!("key {:?} does not contain {:?}", e.key, c.key));
        }
        if e.expected.trim().is_empty() {
            fail("nothing expected".into());
        }
        match c.line_of {
            Some(needle) => {
                let want = line_containing(&c.text, needle);
                if e.line != Some(want) {
                    fail(format!("line {:?}, expected {want}", e.line));
                }
                if !shown.contains(&format!("line {want}: ")) {
                    fail("line not shown".into());
                }
            }
            None => {
                // no line to point at for keys that are absent altogether; elsewhere a line
                // must still be in range when given
                if let Some(l) = e.line
                    && (l == 0 || l > c.text.lines().count() + 1)
                {
                    fail(format!("line {l} out of range"));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n\n")
    );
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
        validate(&p, "<memory>").unwrap_err().key,
        "attitude[0].axis",
        "axes must be unit vectors"
    );
    p.attitude[0].axis = [0.0, 0.0, 1.0];
    assert_eq!(validate(&p, "<memory>"), Ok(()));
    p.attitude[0].half_angle = 1.6;
    assert_eq!(
        validate(&p, "<memory>").unwrap_err().key,
        "attitude[0].half_angle_deg"
    );
    p.attitude[0].half_angle = std::f64::consts::FRAC_PI_2;
    assert_eq!(validate(&p, "<memory>"), Ok(()));
    p.attitude[0].when = AttitudeWhen::Interval {
        t0: 0.0,
        t1: 1.0,
        samples: 1,
    };
    assert_eq!(
        validate(&p, "<memory>").unwrap_err().key,
        "attitude[0].samples"
    );

    let mut p = good.clone();
    p.modes = Modes::Fixed(vec![]);
    assert_eq!(validate(&p, "<memory>").unwrap_err().key, "modes.postures");
    let mut p = good.clone();
    p.bench.sequences = vec![vec![P, M]];
    assert_eq!(
        validate(&p, "<memory>").unwrap_err().key,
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
        validate(&p, "<memory>").unwrap_err().key,
        "window[0].waypoint",
        "2 waypoints have no interior one"
    );
    let mut p = good;
    p.timing = Timing::Durations(vec![f64::NAN]);
    assert_eq!(
        validate(&p, "<memory>").unwrap_err().key,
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
            prop_assert_eq!(validate(&p, "x"), Ok(()));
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
