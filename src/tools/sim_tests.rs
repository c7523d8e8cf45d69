//! Simulation tests. References are built here by an independent, test-local flatness map
//! (b3 from a closed form, the North chart, rates by finite differences, moments from eq. 2),
//! so these tests check the simulator, the allocation and the controller on their own; the
//! tests at the end run the real pipeline's trajectories.
// A test's oracle is a closure whose type is spelled once, where it is built.
#![allow(clippy::type_complexity)]

use crate::flatness::state::State;
use crate::model::mode::{Chart, Mode, Posture};
use crate::model::problem::Vehicle;
use crate::tools::sim::{Controller, SimOptions, allocate, simulate_reference};

type V3 = [f64; 3];

const G: f64 = 9.81;

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// North chart (errata 1) with yaw 0: R(q) e3 = b3.
fn q_north(b3: V3) -> [f64; 4] {
    let (a, b, c) = (b3[0], b3[1], b3[2]);
    let k = (2.0 * (1.0 + c)).sqrt();
    [(1.0 + c) / k, -b / k, a / k, 0.0]
}

/// South chart (eq. 11) with yaw 0, for b3 pointing down.
fn q_south(b3: V3) -> [f64; 4] {
    let (a, b, c) = (b3[0], b3[1], b3[2]);
    let k = (2.0 * (1.0 - c)).sqrt();
    [-b / k, (1.0 - c) / k, 0.0, a / k]
}

/// A reference: kinematics `kin(t) = (r, v, a)`, attitude axis `b3(t)` and posture `eta(t)`.
struct Reference<K: Fn(f64) -> (V3, V3, V3), B: Fn(f64) -> V3, E: Fn(f64) -> Posture> {
    kin: K,
    b3: B,
    posture: E,
    vehicle: Vehicle,
}

impl<K: Fn(f64) -> (V3, V3, V3), B: Fn(f64) -> V3, E: Fn(f64) -> Posture> Reference<K, B, E> {
    fn q(&self, t: f64) -> [f64; 4] {
        let b = (self.b3)(t);
        let n = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
        let u = [b[0] / n, b[1] / n, b[2] / n];
        // One chart per reference (decided at t = 0), so that q is smooth.
        if (self.b3)(0.0)[2] >= 0.0 {
            q_north(u)
        } else {
            q_south(u)
        }
    }
    /// Body rates: w = 2 Im(q* q'), q' by a central difference.
    fn w(&self, t: f64) -> V3 {
        let h = 1e-5;
        let (qp, qm, q) = (self.q(t + h), self.q(t - h), self.q(t));
        let dq = [0, 1, 2, 3].map(|i| (qp[i] - qm[i]) / (2.0 * h));
        let p = qmul([q[0], -q[1], -q[2], -q[3]], dq);
        [2.0 * p[1], 2.0 * p[2], 2.0 * p[3]]
    }
    fn state(&self, t: f64) -> State {
        let (r, v, a) = (self.kin)(t);
        let m = self.vehicle.mass;
        let j = self.vehicle.inertia;
        let q = self.q(t);
        let w = self.w(t);
        let h = 1e-4;
        let (wp, wm) = (self.w(t + h), self.w(t - h));
        let wd = [0, 1, 2].map(|i| (wp[i] - wm[i]) / (2.0 * h));
        // Eq. 1: f = F . b3 with F = m (a + g e3); eq. 2: M = J w' + w x J w.
        let f = [m * a[0], m * a[1], m * (a[2] + G)];
        let bq = {
            let b = (self.b3)(t);
            let n = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
            [b[0] / n, b[1] / n, b[2] / n]
        };
        let thrust = f[0] * bq[0] + f[1] * bq[1] + f[2] * bq[2];
        let jw = [j[0] * w[0], j[1] * w[1], j[2] * w[2]];
        let wxjw = [
            w[1] * jw[2] - w[2] * jw[1],
            w[2] * jw[0] - w[0] * jw[2],
            w[0] * jw[1] - w[1] * jw[0],
        ];
        let moments = [0, 1, 2].map(|i| j[i] * wd[i] + wxjw[i]);
        State {
            t,
            mode: Mode {
                posture: (self.posture)(t),
                chart: if (self.b3)(0.0)[2] >= 0.0 {
                    Chart::N
                } else {
                    Chart::S
                },
            },
            position: r,
            velocity: v,
            acceleration: a,
            jerk: [0.0; 3],
            snap: [0.0; 3],
            yaw: 0.0,
            quaternion: q,
            angular_velocity: w,
            angular_acceleration: wd,
            thrust,
            moments,
            rotor_speeds: allocate(&self.vehicle, moments, thrust),
        }
    }
}

fn opts(controller: Controller) -> SimOptions {
    SimOptions {
        controller,
        ..SimOptions::default()
    }
}

/// Hover at (1, 2, 3).
fn hover() -> Reference<impl Fn(f64) -> (V3, V3, V3), impl Fn(f64) -> V3, impl Fn(f64) -> Posture> {
    Reference {
        kin: |_t| ([1.0, 2.0, 3.0], [0.0; 3], [0.0; 3]),
        b3: |_t| [0.0, 0.0, 1.0],
        posture: |_t| Posture::Plus,
        vehicle: Vehicle::crazyflie2(),
    }
}

/// A smooth upright figure: sinusoids in x, y, z; b3 = F / |F|.
fn wiggle() -> Reference<impl Fn(f64) -> (V3, V3, V3), impl Fn(f64) -> V3, impl Fn(f64) -> Posture>
{
    wiggle_in(Posture::Plus)
}

/// The same figure flown in `posture`: b3 = eta F / |F| (inverted for `-`, negative thrust).
fn wiggle_in(
    posture: Posture,
) -> Reference<impl Fn(f64) -> (V3, V3, V3), impl Fn(f64) -> V3, impl Fn(f64) -> Posture> {
    let kin = |t: f64| {
        let (ax, wx, ay, wy, az, wz) = (0.5, 2.0, 0.3, 3.0, 0.2, 1.5);
        (
            [
                ax * (wx * t).sin(),
                ay * (wy * t).cos(),
                az * (wz * t).sin(),
            ],
            [
                ax * wx * (wx * t).cos(),
                -ay * wy * (wy * t).sin(),
                az * wz * (wz * t).cos(),
            ],
            [
                -ax * wx * wx * (wx * t).sin(),
                -ay * wy * wy * (wy * t).cos(),
                -az * wz * wz * (wz * t).sin(),
            ],
        )
    };
    let eta = posture.eta();
    Reference {
        kin,
        b3: move |t| {
            let (_, _, a) = kin(t);
            [eta * a[0], eta * a[1], eta * (a[2] + G)]
        },
        posture: move |_t| posture,
        vehicle: Vehicle::crazyflie2(),
    }
}

/// Through a free-fall switch at ts = 1 s: a(t) = (t - ts) d(t) - g e3, so F = m (t - ts) d
/// vanishes transversally; b3 = -d / |d| is smooth, the posture is + before and - after, the
/// thrust f = -(t - ts) m |d| changes sign.
fn flip() -> Reference<impl Fn(f64) -> (V3, V3, V3), impl Fn(f64) -> V3, impl Fn(f64) -> Posture> {
    let ts = 1.0;
    // d(t) = [0.5, 2 + 1.5 t, -6]; a = (t - ts) d - g e3, integrated from r(0) = 0, v(0) = v0.
    let v0 = [0.0, 1.0, 8.0];
    let kin = move |t: f64| {
        // a_x = 0.5 (t - ts); a_y = (t - ts)(2 + 1.5 t) = 1.5 t^2 + (2 - 1.5 ts) t - 2 ts;
        // a_z = -6 (t - ts) - g.
        let ax = [-0.5 * ts, 0.5, 0.0];
        let ay = [-2.0 * ts, 2.0 - 1.5 * ts, 1.5];
        let az = [6.0 * ts - G, -6.0, 0.0];
        let eval = |c: [f64; 3], v0: f64| {
            let a = c[0] + c[1] * t + c[2] * t * t;
            let v = v0 + c[0] * t + c[1] * t * t / 2.0 + c[2] * t.powi(3) / 3.0;
            let r = v0 * t + c[0] * t * t / 2.0 + c[1] * t.powi(3) / 6.0 + c[2] * t.powi(4) / 12.0;
            (r, v, a)
        };
        let (x, y, z) = (eval(ax, v0[0]), eval(ay, v0[1]), eval(az, v0[2]));
        ([x.0, y.0, z.0], [x.1, y.1, z.1], [x.2, y.2, z.2])
    };
    Reference {
        kin,
        b3: |t| [-0.5, -(2.0 + 1.5 * t), 6.0],
        posture: move |t| {
            if t < ts {
                Posture::Plus
            } else {
                Posture::Minus
            }
        },
        vehicle: Vehicle::crazyflie2(),
    }
}

#[test]
fn reference_is_consistent() {
    // The test-local flatness map itself: R(q) e3 = b3, f b3 = F, and eta F . b3 > 0.
    let r = flip();
    for &t in &[0.3, 0.99, 1.01, 1.7] {
        let s = r.state(t);
        let q = s.quaternion;
        let b3 = qmul(qmul(q, [0.0, 0.0, 0.0, 1.0]), [q[0], -q[1], -q[2], -q[3]]);
        let f = [s.acceleration[0], s.acceleration[1], s.acceleration[2] + G]
            .map(|x| x * r.vehicle.mass);
        for i in 0..3 {
            assert!(
                (b3[i + 1] * s.thrust - f[i]).abs() < 1e-9,
                "t={t}: f b3 != F"
            );
        }
        assert!(
            s.mode.posture.eta() * s.thrust > 0.0,
            "t={t}: thrust sign vs posture"
        );
    }
}

#[test]
fn hover_is_exact() {
    let r = hover();
    for c in [Controller::FeedForward, Controller::Se3] {
        let rep = simulate_reference(|t| r.state(t), 3.0, &[], G, &r.vehicle, &opts(c)).unwrap();
        assert!(rep.max_position_error < 1e-9, "{c:?}: {rep:?}");
        assert!(rep.max_attitude_error < 1e-9, "{c:?}: {rep:?}");
        assert_eq!(rep.steps, 1500);
        // Hover rotor speed sqrt(m g / (4 kf)).
        let s = (r.vehicle.mass * G / (4.0 * r.vehicle.k_f)).sqrt();
        assert!((rep.max_abs_rotor_speed - s).abs() < 1e-6 * s);
        assert!(!rep.rotor_limit_exceeded && !rep.diverged);
    }
}

#[test]
fn wrong_thrust_is_detected() {
    // A reference whose rotor speeds are 0.5 % too fast: the feed-forward drifts up by
    // a t^2 / 2 with a = 1 % of g, ~0.44 m at 3 s; a simulator that ignored its inputs would
    // not see it.
    let r = hover();
    let bad = |t: f64| {
        let mut s = r.state(t);
        s.rotor_speeds = s.rotor_speeds.map(|x| x * 1.005);
        s
    };
    let rep =
        simulate_reference(bad, 3.0, &[], G, &r.vehicle, &opts(Controller::FeedForward)).unwrap();
    let expected = 0.5 * (1.005f64.powi(2) - 1.0) * G * 9.0;
    assert!(
        (rep.final_position_error - expected).abs() < 1e-3 * expected,
        "{rep:?} vs {expected}"
    );
    // The closed loop rejects it (a steady offset of (1.005^2 - 1) g / kx ~ 6 mm).
    let rep = simulate_reference(bad, 3.0, &[], G, &r.vehicle, &opts(Controller::Se3)).unwrap();
    assert!(rep.final_position_error < 0.01, "{rep:?}");
}

#[test]
fn smooth_upright_feedforward_and_closed_loop() {
    let r = wiggle();
    let ff = SimOptions {
        duration: Some(1.0),
        ..opts(Controller::FeedForward)
    };
    let rep = simulate_reference(|t| r.state(t), 4.0, &[], G, &r.vehicle, &ff).unwrap();
    assert!(rep.max_position_error < 0.01, "feed-forward: {rep:?}");
    let rep = simulate_reference(
        |t| r.state(t),
        4.0,
        &[],
        G,
        &r.vehicle,
        &opts(Controller::Se3),
    )
    .unwrap();
    assert!(rep.rms_position_error < 1e-3, "se3: {rep:?}");
    assert!(rep.max_attitude_error < 1e-3, "se3: {rep:?}");
}

#[test]
fn closed_loop_corrects_an_initial_offset() {
    let r = wiggle();
    let o = SimOptions {
        initial_position_offset: [0.1, -0.05, 0.08],
        ..opts(Controller::Se3)
    };
    let rep = simulate_reference(|t| r.state(t), 4.0, &[], G, &r.vehicle, &o).unwrap();
    let e0 = (0.1f64 * 0.1 + 0.05 * 0.05 + 0.08 * 0.08).sqrt();
    assert!((rep.max_position_error - e0).abs() < 0.02, "{rep:?}");
    assert!(rep.final_position_error < 1e-3, "{rep:?}");
    // Open loop keeps (at least) the offset.
    let o = SimOptions {
        initial_position_offset: [0.1, -0.05, 0.08],
        ..opts(Controller::FeedForward)
    };
    let rep = simulate_reference(|t| r.state(t), 4.0, &[], G, &r.vehicle, &o).unwrap();
    assert!(rep.final_position_error > 0.9 * e0, "{rep:?}");
}

#[test]
fn inverted_flight_is_tracked_with_negative_thrust() {
    // Posture -: b3 = -F/|F|, f < 0. The commanded thrust direction eta F_c/|F_c| keeps the
    // vehicle inverted; a unidirectional controller (b3_c = F_c/|F_c|) would try to flip it.
    let r = wiggle_in(Posture::Minus);
    assert!(r.state(0.3).thrust < 0.0 && r.state(0.3).mode.chart == Chart::S);
    let ff = SimOptions {
        duration: Some(1.0),
        ..opts(Controller::FeedForward)
    };
    let rep = simulate_reference(|t| r.state(t), 4.0, &[], G, &r.vehicle, &ff).unwrap();
    assert!(rep.max_position_error < 0.01, "feed-forward: {rep:?}");
    let o = SimOptions {
        initial_position_offset: [0.1, -0.05, 0.08],
        ..opts(Controller::Se3)
    };
    let rep = simulate_reference(|t| r.state(t), 4.0, &[], G, &r.vehicle, &o).unwrap();
    assert!(rep.final_position_error < 1e-3, "{rep:?}");
    assert!(rep.max_attitude_error < 0.5, "stays inverted: {rep:?}");
    let rep = simulate_reference(
        |t| r.state(t),
        4.0,
        &[],
        G,
        &r.vehicle,
        &opts(Controller::Se3),
    )
    .unwrap();
    assert!(rep.rms_position_error < 1e-3, "{rep:?}");
}

#[test]
fn attitude_correction_is_what_corrects_lateral_errors() {
    // Without the correction towards eta F_c/|F_c| the feedback acts only along b3: a lateral
    // offset of a hover stays; with it (the default) it is removed. Both postures.
    for (r, name) in [
        (wiggle_in(Posture::Plus), "+"),
        (wiggle_in(Posture::Minus), "-"),
    ] {
        let base = SimOptions {
            initial_position_offset: [0.1, 0.0, 0.0],
            ..opts(Controller::Se3)
        };
        let mut off = base.clone();
        off.gains.max_correction = 0.0;
        let with = simulate_reference(|t| r.state(t), 4.0, &[], G, &r.vehicle, &base).unwrap();
        let without = simulate_reference(|t| r.state(t), 4.0, &[], G, &r.vehicle, &off).unwrap();
        assert!(with.final_position_error < 1e-3, "{name}: {with:?}");
        assert!(without.final_position_error > 0.05, "{name}: {without:?}");
    }
}

#[test]
fn free_fall_switch_is_tracked() {
    let r = flip();
    // Thrust changes sign at 1 s.
    assert!(r.state(0.9).thrust > 0.0 && r.state(1.1).thrust < 0.0);
    let ff = simulate_reference(
        |t| r.state(t),
        2.0,
        &[],
        G,
        &r.vehicle,
        &opts(Controller::FeedForward),
    )
    .unwrap();
    assert!(ff.max_position_error < 0.01, "feed-forward: {ff:?}");
    let rep = simulate_reference(
        |t| r.state(t),
        2.0,
        &[],
        G,
        &r.vehicle,
        &opts(Controller::Se3),
    )
    .unwrap();
    assert!(rep.rms_position_error < 1e-3, "{rep:?}");
    assert!(rep.max_attitude_error < 1e-3, "{rep:?}");
    // With an offset the closed loop still converges through the switch and the posture flip.
    let o = SimOptions {
        initial_position_offset: [0.03, 0.03, -0.03],
        ..opts(Controller::Se3)
    };
    let rep = simulate_reference(|t| r.state(t), 2.0, &[], G, &r.vehicle, &o).unwrap();
    assert!(!rep.diverged);
    assert!(rep.final_position_error < 0.01, "{rep:?}");
}

#[test]
fn rk4_converges() {
    // Fourth order: halving the step shrinks the feed-forward error by ~16 (until the
    // reference's own finite-difference noise); at 500 Hz it is far below 1 mm.
    let r = wiggle();
    let run = |rate: f64| {
        let o = SimOptions {
            rate_hz: rate,
            ..opts(Controller::FeedForward)
        };
        simulate_reference(|t| r.state(t), 2.0, &[], G, &r.vehicle, &o)
            .unwrap()
            .max_position_error
    };
    let (e10, e20) = (run(10.0), run(20.0));
    assert!(e20 < e10 / 8.0 && e10 > 1e-6, "{e10} {e20}");
    assert!(run(500.0) < 1e-4);
}

#[test]
fn invalid_options_are_errors() {
    let r = hover();
    for rate in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let o = SimOptions {
            rate_hz: rate,
            ..SimOptions::default()
        };
        assert!(simulate_reference(|t| r.state(t), 1.0, &[], G, &r.vehicle, &o).is_err());
    }
    let o = SimOptions {
        duration: Some(-1.0),
        ..SimOptions::default()
    };
    assert!(simulate_reference(|t| r.state(t), 1.0, &[], G, &r.vehicle, &o).is_err());
}

#[test]
fn rotor_limit_is_reported_and_saturation_clips() {
    let mut r = hover();
    // Hover needs sqrt(m g / 4 kf) ~ 1786 rad/s; make the limit lower.
    r.vehicle.max_rotor_speed = 1700.0;
    let o = opts(Controller::Se3);
    let rep = simulate_reference(|t| r.state(t), 1.0, &[], G, &r.vehicle, &o).unwrap();
    assert!(
        rep.rotor_limit_exceeded && rep.max_abs_rotor_speed > 1700.0,
        "{rep:?}"
    );
    let sat = SimOptions {
        saturate: true,
        ..o
    };
    let rep = simulate_reference(|t| r.state(t), 1.0, &[], G, &r.vehicle, &sat).unwrap();
    // The commands are reported (they exceed the limit) but the applied speeds are clipped:
    // all four rotors at the limit cannot hold the hover, the vehicle sinks by
    // (1 - (1700 / s_hover)^2) g t^2 / 2 in the first second.
    assert!(rep.rotor_limit_exceeded, "{rep:?}");
    let s_hover = (r.vehicle.mass * G / (4.0 * r.vehicle.k_f)).sqrt();
    let sink = 0.5 * (1.0 - (1700.0 / s_hover).powi(2)) * G;
    assert!(
        (rep.final_position_error - sink).abs() < 0.01 * sink,
        "{rep:?} vs {sink}"
    );
}
