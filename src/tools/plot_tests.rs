//! Plot tests: the SVG is well-formed XML with the expected series and labels.

use crate::flatness::charts::ChartInterval;
use crate::model::mode::{Chart, Posture};
use crate::test_util::check_xml;
use crate::tools::plot::{FigureData, render};

#[test]
fn checker_rejects_malformed_xml() {
    assert!(check_xml("<svg><g></g></svg>").is_ok());
    assert!(check_xml("<svg><g></svg>").is_err());
    assert!(check_xml("<svg><g/></svg><svg/>").is_err());
    assert!(check_xml("<svg a=1/>").is_err());
    assert!(check_xml("<svg><text>a < b</text></svg>").is_err());
    assert!(check_xml("<svg><text>a &nbsp; b</text></svg>").is_err());
    assert!(check_xml("<svg><text>a &lt; b</text></svg>").is_ok());
}

/// A planar flip: y from 0 to 10 m, z up and down, b3 turning over, postures + + - -,
/// charts N then S.
fn flip_data() -> FigureData {
    let n = 400;
    let end = 8.0;
    let t: Vec<f64> = (0..=n).map(|i| end * i as f64 / n as f64).collect();
    let pi = std::f64::consts::PI;
    let position = t
        .iter()
        .map(|&t| [0.0, 10.0 * t / end, 2.5 * (pi * t / end).sin()])
        .collect();
    let acceleration = t
        .iter()
        .map(|&t| {
            [
                0.0,
                3.0 * (2.0 * pi * t / end).sin(),
                -9.81 * (pi * t / end).sin(),
            ]
        })
        .collect();
    let b3 = t
        .iter()
        .map(|&t| {
            let a = pi * (t / end).min(0.75) / 0.75;
            [0.0, -a.sin(), a.cos()]
        })
        .collect();
    let knots = [0.0, 2.0, 4.0, 6.0, 8.0];
    let rotor_speeds = t
        .iter()
        .map(|&t| {
            let s = 1800.0 * (pi * t / end).cos();
            [s, s + 300.0, s - 200.0, -s]
        })
        .collect();
    let yaw = t.iter().map(|&t| [0.1 * t, 0.1]).collect();
    let body_rate = t
        .iter()
        .map(|&t| [2.0 * (t - 3.0).sin(), 0.5, 0.1])
        .collect();
    FigureData {
        name: "flip & <test>".into(),
        gravity: 9.81,
        t,
        position,
        acceleration,
        b3,
        waypoints: knots
            .iter()
            .map(|&k| [0.0, 10.0 * k / end, 2.5 * (pi * k / end).sin()])
            .collect(),
        postures: vec![
            (0.0, 2.0, Posture::Plus),
            (2.0, 4.0, Posture::Plus),
            (4.0, 6.0, Posture::Minus),
            (6.0, 8.0, Posture::Minus),
        ],
        charts: vec![
            ChartInterval {
                start: 0.0,
                end: 3.1,
                chart: Chart::N,
            },
            ChartInterval {
                start: 3.1,
                end: 8.0,
                chart: Chart::S,
            },
        ],
        switch_times: vec![4.0],
        rotor_speeds,
        max_rotor_speed: 2500.0,
        yaw,
        body_rate,
    }
}

#[test]
fn figure_is_well_formed_with_expected_series() {
    let svg = render(&flip_data()).unwrap();
    if let Ok(path) = std::env::var("FLIPSNAP_PLOT_DUMP") {
        std::fs::write(path, &svg).unwrap();
    }
    let names = check_xml(&svg).unwrap_or_else(|e| panic!("malformed SVG: {e}"));
    assert_eq!(names[0], "svg");
    // Curves: 4 rotor speeds + 3 b3 components + yaw, its rate and 3 body rates + 2 paths +
    // acceleration (one piece per posture), plus the legend samples and mesh lines: count
    // the long polylines (> 100 points).
    let long = svg
        .split("<polyline")
        .skip(1)
        .filter(|p| {
            p.split("points=\"")
                .nth(1)
                .map(|q| q.split('"').next().unwrap().split(' ').count() > 100)
                .unwrap_or(false)
        })
        .count();
    assert_eq!(long, 4 + 3 + 5 + 2 + 2, "long polylines");
    let texts: Vec<String> = svg
        .split("<text")
        .skip(1)
        .map(|t| {
            t.split_once('>')
                .unwrap()
                .1
                .split("</text>")
                .next()
                .unwrap()
                .trim()
                .to_string()
        })
        .map(|t| {
            t.replace("&apos;", "'")
                .replace("&quot;", "\"")
                .replace("&lt;", "<")
                .replace("&gt;", ">")
                .replace("&amp;", "&")
        })
        .collect();
    assert!(
        texts.iter().any(|t| t == "flipsnap: flip & <test>"),
        "title"
    );
    for label in [
        "x [m]",
        "y [m]",
        "z [m]",
        "y'' [m/s²]",
        "z'' [m/s²]",
        "t [s]",
        "free fall (0, -g)",
        "posture +",
        "posture -",
        "chart N",
        "chart S",
        "b3 x",
        "b3 y",
        "b3 z",
        "start",
        "goal",
        "free-fall switch",
        "chart switch",
        "rotor 1 (+b1)",
        "rotor 2 (+b2)",
        "rotor 3 (-b1)",
        "rotor 4 (-b2)",
        "+-max_rotor_speed",
        "yaw psi [rad]",
        "psi' [rad/s]",
        "omega x",
        "omega y",
        "omega z",
        "rotor speed [rad/s]",
    ] {
        assert!(texts.iter().any(|t| t == label), "missing label {label:?}");
    }
    // The rotor-speed panel comes first (its title precedes every other panel's).
    let pos = |needle: &str| texts.iter().position(|t| t.starts_with(needle)).unwrap();
    assert!(pos("Rotor speeds") < pos("b3 components"));
    assert!(pos("Rotor speeds") < pos("Path from above"));
    // One posture band and one chart band per time panel (3), and the acceleration legend
    assert_eq!(texts.iter().filter(|t| *t == "posture -").count(), 3 + 1);
    assert_eq!(texts.iter().filter(|t| *t == "chart S").count(), 3);
    // Waypoints: 3 interior circles per path view (+ 1 legend circle each).
    assert_eq!(names.iter().filter(|n| *n == "circle").count(), 2 * (3 + 1));
}

#[test]
fn bad_data_is_an_error() {
    let mut d = flip_data();
    d.b3[7][0] = f64::NAN;
    assert!(render(&d).is_err());
    let mut d = flip_data();
    d.position.pop();
    assert!(render(&d).is_err());
    let mut d = flip_data();
    d.rotor_speeds[3][2] = f64::INFINITY;
    assert!(render(&d).is_err());
    let mut d = flip_data();
    d.yaw.pop();
    assert!(render(&d).is_err());
    let mut d = flip_data();
    d.max_rotor_speed = 0.0;
    assert!(render(&d).is_err());
}

#[test]
fn figure_of_a_planned_flip() {
    use crate::model::mode::Posture::{Minus, Plus};
    use crate::model::problem::{Modes, Problem, Timing, Waypoint};
    use crate::plan::{PlanOptions, Status, plan};
    use crate::tools::plot::figure_svg;
    let wps = [
        [0.0, 0.0, 0.0],
        [0.0, 2.5, 1.0],
        [0.0, 5.0, 2.5],
        [0.0, 7.5, 4.0],
        [0.0, 10.0, 5.0],
    ];
    let mut p = Problem::new(
        "flip",
        wps.iter().map(|&w| Waypoint::at(w)).collect(),
        Timing::NominalSpeed(1.5),
    );
    p.modes = Modes::Fixed(vec![Plus, Plus, Minus, Minus]);
    let plan = plan(&p, &PlanOptions::default()).unwrap();
    assert_eq!(plan.status, Status::Optimal, "{}", plan.message);
    let traj = plan.found.unwrap().trajectory;
    let data = FigureData::from_trajectory(&traj, "flip");
    // The knots are sampled: at the switch the acceleration is the free-fall point and b3 is
    // its (finite, unit) limit; the waypoints are the knot positions.
    let ts = traj.knots[2];
    let i = data.t.iter().position(|&t| t == ts).unwrap_or_else(|| {
        let near: Vec<f64> = data
            .t
            .iter()
            .copied()
            .filter(|t| (t - ts).abs() < 0.01)
            .collect();
        panic!(
            "switch instant {ts} not sampled: {near:?}, knots {:?}",
            traj.knots
        )
    });
    let a = data.acceleration[i];
    assert!(
        a[0].abs() < 1e-9 && a[1].abs() < 1e-9 && (a[2] + 9.81).abs() < 1e-9,
        "{a:?}"
    );
    let b = data.b3[i];
    assert!(((b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt() - 1.0).abs() < 1e-9);
    assert_eq!(data.waypoints.len(), 5);
    for (w, p) in data.waypoints.iter().zip(&wps) {
        assert!((0..3).all(|k| (w[k] - p[k]).abs() < 1e-9), "{w:?} vs {p:?}");
    }
    assert_eq!(data.switch_times, vec![ts]);
    // The new panels' series are the trajectory's own rotor speeds, yaw and body rates.
    assert_eq!(data.max_rotor_speed, traj.vehicle.max_rotor_speed);
    for (k, &t) in data.t.iter().enumerate().step_by(37) {
        let s = traj.state(t);
        let y = traj.yaw_at(t);
        for i in 0..4 {
            assert!((data.rotor_speeds[k][i] - s.rotor_speeds[i]).abs() <= 1e-9 * 2500.0);
        }
        for i in 0..3 {
            assert!((data.body_rate[k][i] - s.angular_velocity[i]).abs() < 1e-9);
        }
        assert!((data.yaw[k][0] - y[0]).abs() < 1e-12 && (data.yaw[k][1] - y[1]).abs() < 1e-12);
    }
    let peak = data
        .rotor_speeds
        .iter()
        .flatten()
        .fold(0.0f64, |m, s| m.max(s.abs()));
    let checks = traj.checks();
    assert!(
        peak <= checks.max_abs_rotor_speed * (1.0 + 1e-9),
        "{peak} {}",
        checks.max_abs_rotor_speed
    );
    assert!(peak > 0.9 * checks.max_abs_rotor_speed);
    let svg = figure_svg(&traj, "flip").unwrap();
    check_xml(&svg).unwrap();
    for label in [
        "posture +",
        "posture -",
        "chart N",
        "chart S",
        "free fall (0, -g)",
        "y'' [m/s²]",
    ] {
        assert!(svg.contains(&label.replace('\'', "&apos;")), "{label}");
    }
}

#[test]
fn degenerate_figure_still_renders() {
    // A hover: one point, no acceleration, b3 constant, one posture and one chart.
    let n = 50;
    let d = FigureData {
        name: "hover".into(),
        gravity: 9.81,
        t: (0..n).map(|i| i as f64 * 0.1).collect(),
        position: vec![[1.0, 2.0, 3.0]; n],
        acceleration: vec![[0.0; 3]; n],
        b3: vec![[0.0, 0.0, 1.0]; n],
        waypoints: vec![[1.0, 2.0, 3.0]; 2],
        postures: vec![(0.0, 4.9, Posture::Plus)],
        charts: vec![ChartInterval {
            start: 0.0,
            end: 4.9,
            chart: Chart::N,
        }],
        switch_times: vec![],
        rotor_speeds: vec![[1500.0; 4]; n],
        max_rotor_speed: 2500.0,
        yaw: vec![[0.0; 2]; n],
        body_rate: vec![[0.0; 3]; n],
    };
    let svg = render(&d).unwrap();
    check_xml(&svg).unwrap();
    assert!(
        svg.contains("y&apos;&apos; [m/s²]"),
        "default axis of the acceleration plane"
    );
}
