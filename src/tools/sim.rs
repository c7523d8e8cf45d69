//! Rigid-body simulation (eqs. 1-2) of a planned trajectory: feed-forward rotor speeds or a
//! bidirectional geometric tracking controller.
//!
//! Model (paper eqs. 1-2, quaternion kinematics, no motor dynamics):
//!
//! ```text
//! r' = v,   m v' = -m g e3 + f b3,   b3 = R(q) e3,
//! q' = q (x) [0, w] / 2,   J w' = M - w x J w,
//! [m1, m2, m3, f] = A [sgn(s_i) s_i^2]          (eq. 3, errata 2)
//! ```
//!
//! integrated with classical RK4 at `rate_hz` (500 Hz as in the paper), the inputs evaluated
//! at every stage's time and state, `q` renormalised after every step.
//!
//! Controllers:
//! - [`Controller::FeedForward`]: the trajectory's rotor speeds `s_i(t)` only (open loop);
//! - [`Controller::Se3`]: the geometric tracking controller on SO(3) of Lee, Leok and
//!   McClamroch (2010), made bidirectional (see [`Gains`] and `docs/simulation.md`): the
//!   desired attitude is the planned quaternion, rotated towards `eta F_c / |F_c|` only when
//!   the commanded force `F_c` is well away from zero; the net thrust `f = F_c . b3` is signed.

use crate::flatness::HybridTrajectory;
use crate::flatness::state::State;
use crate::model::problem::Vehicle;
use crate::numerics::quat::{conj, mul as qmul, normalize, rotate, rotate_t};
use crate::numerics::vec3::{cross, dot, norm};

/// Which inputs drive the simulated vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Controller {
    /// The trajectory's rotor speeds, open loop.
    FeedForward,
    /// Bidirectional geometric tracking controller on SE(3).
    Se3,
}

impl Controller {
    /// `"feedforward"` or `"se3"`.
    pub fn name(self) -> &'static str {
        match self {
            Controller::FeedForward => "feedforward",
            Controller::Se3 => "se3",
        }
    }
    /// Parses the names above.
    pub fn from_name(s: &str) -> Option<Controller> {
        match s {
            "feedforward" => Some(Controller::FeedForward),
            "se3" => Some(Controller::Se3),
            _ => None,
        }
    }
}

/// Gains of the SE(3) controller, as natural frequencies and damping ratios (independent of
/// the vehicle): position `kx = wx^2`, `kv = 2 zx wx` (per unit mass), attitude
/// `kR = J wR^2`, `kw = J 2 zR wR` (per axis).
#[derive(Clone, Debug, PartialEq)]
pub struct Gains {
    /// rad/s, position loop natural frequency.
    pub position_frequency: f64,
    /// Position loop damping ratio.
    pub position_damping: f64,
    /// rad/s, attitude loop natural frequency.
    pub attitude_frequency: f64,
    /// Attitude loop damping ratio.
    pub attitude_damping: f64,
    /// Below this `|F_c| / (m g)` the desired attitude is the planned one (no correction).
    pub correction_off: f64,
    /// Above this `|F_c| / (m g)` the full correction towards `eta F_c / |F_c|` applies
    /// (smoothly blended in between).
    pub correction_on: f64,
    /// rad, largest correction of the planned attitude.
    pub max_correction: f64,
}

impl Default for Gains {
    /// Gains for the 30 g Crazyflie: position 4 rad/s, attitude 25 rad/s, both critically
    /// damped; correction blended in between 0.1 and 0.3 m g, at most 0.6 rad.
    fn default() -> Self {
        Gains {
            position_frequency: 4.0,
            position_damping: 1.0,
            attitude_frequency: 25.0,
            attitude_damping: 1.0,
            correction_off: 0.1,
            correction_on: 0.3,
            max_correction: 0.6,
        }
    }
}

/// Options of [`simulate`].
#[derive(Clone, Debug, PartialEq)]
pub struct SimOptions {
    /// Hz, RK4 steps per second (the step is `end / ceil(end * rate)`).
    pub rate_hz: f64,
    /// Controller.
    pub controller: Controller,
    /// Controller gains (SE(3) only).
    pub gains: Gains,
    /// m, added to the planned initial position (a disturbance for the closed loop).
    pub initial_position_offset: [f64; 3],
    /// Simulate only `[0, min(duration, end)]` (None: the whole trajectory).
    pub duration: Option<f64>,
    /// Clip the applied rotor speeds to `max_rotor_speed` (the report is about the commanded
    /// ones, so it still says whether the limit was exceeded).
    pub saturate: bool,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            rate_hz: 500.0,
            controller: Controller::Se3,
            gains: Gains::default(),
            initial_position_offset: [0.0; 3],
            duration: None,
            saturate: false,
        }
    }
}

/// Tracking errors and actuator use of one simulation.
#[derive(Clone, Debug, PartialEq)]
pub struct SimReport {
    /// Controller used.
    pub controller: Controller,
    /// Hz.
    pub rate_hz: f64,
    /// RK4 steps taken.
    pub steps: usize,
    /// s, simulated time.
    pub duration: f64,
    /// m, root mean square of |r - r_d| over the step instants (0 and the end included).
    pub rms_position_error: f64,
    /// m, max |r - r_d| over the step instants.
    pub max_position_error: f64,
    /// m, |r - r_d| at the end.
    pub final_position_error: f64,
    /// rad, max angle between the simulated and the planned attitude.
    pub max_attitude_error: f64,
    /// Degrees, the same.
    pub max_attitude_error_deg: f64,
    /// rad/s, max |s_i| commanded at the step instants.
    pub max_abs_rotor_speed: f64,
    /// rad/s, the vehicle's limit.
    pub max_rotor_speed: f64,
    /// Whether any commanded |s_i| exceeded the limit.
    pub rotor_limit_exceeded: bool,
    /// Whether the state became non-finite (the simulation stopped there; errors up to then).
    pub diverged: bool,
}

// ---------------------------------------------------------------------------------------
// Small vector / quaternion helpers ([w, x, y, z], Hamilton, body to world); the products
// and rotations are `numerics::{vec3, quat}`.

type V3 = [f64; 3];
type Q = [f64; 4];

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(a: V3, k: f64) -> V3 {
    [a[0] * k, a[1] * k, a[2] * k]
}
fn mul3(k: V3, a: V3) -> V3 {
    [k[0] * a[0], k[1] * a[1], k[2] * a[2]]
}

/// Rotation by `angle` about the unit `axis`.
fn qaxis(axis: V3, angle: f64) -> Q {
    let (s, c) = (0.5 * angle).sin_cos();
    [c, axis[0] * s, axis[1] * s, axis[2] * s]
}
/// Angle of the rotation between two attitudes, in [0, pi].
pub(crate) fn attitude_angle(a: [f64; 4], b: [f64; 4]) -> f64 {
    let d = qmul(&conj(&a), &b);
    2.0 * (norm(&[d[1], d[2], d[3]])).atan2(d[0].abs())
}

// ---------------------------------------------------------------------------------------
// Allocation (eq. 3, errata 2).

/// Body moments and net thrust of signed rotor speeds (the planner's allocation, eq. 3 with
/// errata 2): `A [sgn(s) s^2]`.
pub(crate) use crate::flatness::state::allocate as wrench;

/// Signed rotor speeds producing `moments` and `thrust` (the planner's inverse allocation).
pub(crate) fn allocate(vehicle: &Vehicle, moments: [f64; 3], thrust: f64) -> [f64; 4] {
    crate::flatness::state::rotor_speeds(vehicle, thrust, moments)
}

// ---------------------------------------------------------------------------------------
// Dynamics.

/// `[r, v, q, w]`.
#[derive(Clone, Copy, Debug)]
struct X {
    r: V3,
    v: V3,
    q: Q,
    w: V3,
}

impl X {
    fn axpy(&self, h: f64, d: &X) -> X {
        X {
            r: add(self.r, scale(d.r, h)),
            v: add(self.v, scale(d.v, h)),
            q: [
                self.q[0] + h * d.q[0],
                self.q[1] + h * d.q[1],
                self.q[2] + h * d.q[2],
                self.q[3] + h * d.q[3],
            ],
            w: add(self.w, scale(d.w, h)),
        }
    }
    fn finite(&self) -> bool {
        self.r
            .iter()
            .chain(&self.v)
            .chain(&self.q)
            .chain(&self.w)
            .all(|x| x.is_finite())
    }
}

/// Eqs. (1)-(2) with quaternion kinematics.
fn derivative(x: &X, moments: V3, thrust: f64, vehicle: &Vehicle, gravity: f64) -> X {
    let j = vehicle.inertia;
    let b3 = rotate(x.q, [0.0, 0.0, 1.0]);
    let acc = add([0.0, 0.0, -gravity], scale(b3, thrust / vehicle.mass));
    let qd = qmul(&x.q, &[0.0, x.w[0], x.w[1], x.w[2]]).map(|c| 0.5 * c);
    let jw = mul3(j, x.w);
    let rhs = sub(moments, cross(&x.w, &jw));
    X {
        r: x.v,
        v: acc,
        q: qd,
        w: [rhs[0] / j[0], rhs[1] / j[1], rhs[2] / j[2]],
    }
}

/// The planned force `F = m (a + g e3)` (eq. 5).
fn planned_force(s: &State, vehicle: &Vehicle, gravity: f64) -> V3 {
    scale(add(s.acceleration, [0.0, 0.0, gravity]), vehicle.mass)
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// The bidirectional SE(3) controller: rotor speeds for state `x` tracking `d`.
fn se3(x: &X, d: &State, vehicle: &Vehicle, gravity: f64, g: &Gains) -> [f64; 4] {
    let measured = Measured {
        position: x.r,
        velocity: x.v,
        quaternion: x.q,
        angular_velocity: x.w,
    };
    se3_command(&measured, d, vehicle, gravity, g).rotor_speeds
}

/// A measured rigid-body state, the input of [`se3_command`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measured {
    /// m, world frame.
    pub position: [f64; 3],
    /// m/s, world frame.
    pub velocity: [f64; 3],
    /// `[w, x, y, z]`, Hamilton, body to world, unit.
    pub quaternion: [f64; 4],
    /// rad/s, body frame.
    pub angular_velocity: [f64; 3],
}

/// What the SE(3) controller commands at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// rad/s, signed rotor speeds (the allocation of `thrust` and `moments`, eq. 3).
    pub rotor_speeds: [f64; 4],
    /// N, signed net thrust along the measured b3.
    pub thrust: f64,
    /// N m, body moments.
    pub moments: [f64; 3],
    /// `[w, x, y, z]`, the commanded attitude (the planned one, corrected towards the
    /// commanded force away from free fall).
    pub attitude: [f64; 4],
}

/// The bidirectional SE(3) tracking law of [`Controller::Se3`] for one measured state
/// tracking the planned state `d`: what [`simulate`] applies at every RK4 stage, for
/// simulators outside this crate (e.g. RotorPy through the Python package).
pub fn se3_command(x: &Measured, d: &State, vehicle: &Vehicle, gravity: f64, g: &Gains) -> Command {
    let x = X {
        r: x.position,
        v: x.velocity,
        q: x.quaternion,
        w: x.angular_velocity,
    };
    let m = vehicle.mass;
    let j = vehicle.inertia;
    let ex = sub(x.r, d.position);
    let ev = sub(x.v, d.velocity);
    let kx = g.position_frequency * g.position_frequency;
    let kv = 2.0 * g.position_damping * g.position_frequency;
    // Commanded force: planned F plus PD feedback (Lee et al. eq. 15, per unit mass gains).
    let fc = sub(
        planned_force(d, vehicle, gravity),
        scale(add(scale(ex, kx), scale(ev, kv)), m),
    );
    let fc_norm = norm(&fc);
    let eta = d.mode.posture.eta();

    // Desired attitude: the planned one, rotated towards b3c = eta F_c / |F_c| when |F_c| is
    // well away from zero (never near a free-fall switch, where F_c's direction is noise).
    let qd = normalize(d.quaternion);
    let b3d = rotate(qd, [0.0, 0.0, 1.0]);
    let weight = smoothstep(
        (fc_norm / (m * gravity) - g.correction_off) / (g.correction_on - g.correction_off),
    );
    let mut qc = qd;
    if weight > 0.0 {
        let b3c = scale(fc, eta / fc_norm);
        let axis = cross(&b3d, &b3c);
        let sin = norm(&axis);
        let angle = sin.atan2(dot(&b3d, &b3c));
        if sin > 1e-12 {
            let turn = (weight * angle).min(g.max_correction);
            qc = qmul(&qaxis(scale(axis, 1.0 / sin), turn), &qd);
        }
    }

    // Signed net thrust along the actual b3.
    let b3 = rotate(x.q, [0.0, 0.0, 1.0]);
    let thrust = dot(&fc, &b3);

    // Attitude errors (Lee et al. eqs. 10-11) in quaternion form: R_c^T R = q_e,
    // e_R = vee(R_e - R_e^T)/2 = 2 w_e v_e.
    let qe = qmul(&conj(&qc), &x.q);
    let er = scale([qe[1], qe[2], qe[3]], 2.0 * qe[0]);
    // Planned rates as feed-forward, expressed in the actual body frame: R^T R_c w_d.
    let wd = rotate_t(x.q, rotate(qc, d.angular_velocity));
    let wdd = rotate_t(x.q, rotate(qc, d.angular_acceleration));
    let ew = sub(x.w, wd);
    let kr = scale(j, g.attitude_frequency * g.attitude_frequency);
    let kw = scale(j, 2.0 * g.attitude_damping * g.attitude_frequency);
    // M = -kR e_R - kw e_w + w x J w - J (hat(w) R^T R_c w_d - R^T R_c w_d').
    let jw = mul3(j, x.w);
    let ff = sub(cross(&x.w, &wd), wdd);
    let moments = sub(
        sub(cross(&x.w, &jw), add(mul3(kr, er), mul3(kw, ew))),
        mul3(j, ff),
    );
    Command {
        rotor_speeds: allocate(vehicle, moments, thrust),
        thrust,
        moments,
        attitude: qc,
    }
}

/// Rotor-speed commands for motors with a first-order lag `s' = (c - s) / tau` (RotorPy's
/// motor model; flipsnap's own simulator has none): the command `c` that makes the measured
/// speeds `s` follow `target` with the feed-forward `target_rate` and a first-order error
/// decay at `bandwidth` (1/s): `s' = target_rate + bandwidth (target - s)`, so
/// `c = s + tau (target_rate + bandwidth (target - s))`. `tau = 0` gives `target`.
pub fn motor_command(
    target: [f64; 4],
    target_rate: [f64; 4],
    measured: [f64; 4],
    time_constant: f64,
    bandwidth: f64,
) -> [f64; 4] {
    if time_constant <= 0.0 {
        return target;
    }
    std::array::from_fn(|i| {
        measured[i] + time_constant * (target_rate[i] + bandwidth * (target[i] - measured[i]))
    })
}

/// Simulates `traj` with `options` (no I/O). Errors only for invalid options. The step grid
/// is aligned with the waypoints and chart switches (see `simulate_reference`).
pub fn simulate(traj: &HybridTrajectory, options: &SimOptions) -> Result<SimReport, String> {
    let mut breaks = traj.knots.clone();
    breaks.extend(traj.charts.iter().map(|c| c.start));
    simulate_reference(
        |t| traj.state(t),
        traj.end_time(),
        &breaks,
        traj.gravity,
        &traj.vehicle,
        options,
    )
}

/// Simulates any reference given as its full state (the planned flat-output state and inputs)
/// at every instant of `[0, end]`. `breaks` are the instants where the inputs may jump (the
/// waypoints: at a free-fall switch the angular acceleration, hence the moments, is
/// discontinuous): the steps are aligned with them, so RK4 keeps its order, and the stage at
/// a break uses the left limit. [`simulate`] is this with `HybridTrajectory::state`.
pub(crate) fn simulate_reference<F: Fn(f64) -> State>(
    reference: F,
    end: f64,
    breaks: &[f64],
    gravity: f64,
    vehicle: &Vehicle,
    options: &SimOptions,
) -> Result<SimReport, String> {
    let end = checked_end(end, options)?;
    let (intervals, steps) = step_grid(breaks, end, options.rate_hz)?;

    let start = reference(0.0);
    let mut x = X {
        r: add(start.position, options.initial_position_offset),
        v: start.velocity,
        q: normalize(start.quaternion),
        w: start.angular_velocity,
    };
    // Commanded rotor speeds (reported) ...
    let command = |x: &X, d: &State| -> [f64; 4] {
        match options.controller {
            Controller::FeedForward => d.rotor_speeds,
            Controller::Se3 => se3(x, d, vehicle, gravity, &options.gains),
        }
    };
    // ... and applied ones (clipped to the limit with `saturate`).
    let applied = |s: [f64; 4]| -> [f64; 4] {
        if options.saturate {
            s.map(|si| si.clamp(-vehicle.max_rotor_speed, vehicle.max_rotor_speed))
        } else {
            s
        }
    };
    let inputs = |x: &X, d: &State| applied(command(x, d));
    let f = |x: &X, s: [f64; 4]| {
        let (m, thrust) = wrench(vehicle, s);
        derivative(x, m, thrust, vehicle, gravity)
    };

    let mut errors = Errors::default();
    let mut diverged = false;
    'outer: for &(a, b, n) in &intervals {
        let h = (b - a) / n as f64;
        // Right limit at the interval's start (an instant at a waypoint belongs to the segment
        // that starts there), left limit at its end.
        let mut d0 = if a == 0.0 {
            start.clone()
        } else {
            reference(a)
        };
        for i in 0..n {
            let t = a + i as f64 * h;
            let t1 = if i + 1 == n {
                b - b.abs().max(1.0) * 4.0 * f64::EPSILON
            } else {
                t + h
            };
            let (dm, d1) = (reference(t + 0.5 * h), reference(t1));
            // Errors at the step instant, inputs at every stage's time and state (RK4).
            let s1 = command(&x, &d0);
            errors.record(&x, &d0, s1);
            let next = rk4_step(&x, h, applied(s1), (&dm, &d1), &f, &inputs);
            if !next.finite() {
                diverged = true;
                break 'outer;
            }
            x = next;
            d0 = d1;
        }
    }
    if !diverged {
        // The end instant.
        let d_end = reference(end);
        let s = command(&x, &d_end);
        errors.record(&x, &d_end, s);
    }
    Ok(errors.report(options, vehicle, steps, end, diverged))
}

/// One RK4 step of length `h` from `x`: inputs `s1` at the start, `inputs(stage, reference)`
/// at the midpoint reference `dm` and the end reference `d1`; the quaternion renormalised.
fn rk4_step(
    x: &X,
    h: f64,
    s1: [f64; 4],
    (dm, d1): (&State, &State),
    f: &impl Fn(&X, [f64; 4]) -> X,
    inputs: &impl Fn(&X, &State) -> [f64; 4],
) -> X {
    let k1 = f(x, s1);
    let x2 = x.axpy(0.5 * h, &k1);
    let k2 = f(&x2, inputs(&x2, dm));
    let x3 = x.axpy(0.5 * h, &k2);
    let k3 = f(&x3, inputs(&x3, dm));
    let x4 = x.axpy(h, &k3);
    let k4 = f(&x4, inputs(&x4, d1));
    let mut next = *x;
    for (k, wgt) in [(&k1, 1.0), (&k2, 2.0), (&k3, 2.0), (&k4, 1.0)] {
        next = next.axpy(h * wgt / 6.0, k);
    }
    next.q = normalize(next.q);
    next
}

/// The simulated duration: the reference's `end`, or `options.duration` when shorter.
fn checked_end(end: f64, options: &SimOptions) -> Result<f64, String> {
    if !(options.rate_hz.is_finite() && options.rate_hz > 0.0) {
        return Err(format!(
            "rate: expected a positive number of steps per second, found {}",
            options.rate_hz
        ));
    }
    let end = match options.duration {
        Some(d) if d.is_finite() && d > 0.0 => d.min(end),
        Some(d) => {
            return Err(format!(
                "duration: expected a positive number of seconds, found {d}"
            ));
        }
        None => end,
    };
    if !(end.is_finite() && end > 0.0) {
        return Err(format!(
            "end time: expected a positive number of seconds, found {end}"
        ));
    }
    Ok(end)
}

/// An interval of the step grid: start, end, number of equal steps.
type Interval = (f64, f64, usize);

/// The step grid: equal steps of at most `1/rate` inside every interval between breaks (the
/// instants where the inputs may jump, e.g. the angular acceleration at a free-fall switch),
/// so that no RK4 step straddles a discontinuity. `(start, end, steps)` per interval, and the
/// total step count.
fn step_grid(breaks: &[f64], end: f64, rate_hz: f64) -> Result<(Vec<Interval>, usize), String> {
    let mut grid_breaks: Vec<f64> = breaks
        .iter()
        .copied()
        .filter(|b| b.is_finite() && *b > 0.0 && *b < end)
        .collect();
    grid_breaks.push(0.0);
    grid_breaks.push(end);
    grid_breaks.sort_by(|a, b| a.total_cmp(b));
    grid_breaks.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * end.max(1.0));
    let intervals: Vec<Interval> = grid_breaks
        .windows(2)
        .map(|w| {
            (
                w[0],
                w[1],
                (((w[1] - w[0]) * rate_hz - 1e-9).ceil() as usize).max(1),
            )
        })
        .collect();
    let steps: usize = intervals.iter().map(|i| i.2).sum();
    if steps > 100_000_000 {
        return Err(format!("rate: {steps} steps over {end} s is too many"));
    }
    Ok((intervals, steps))
}

/// The tracking errors and rotor speeds recorded at the step instants.
#[derive(Default)]
struct Errors {
    sum_sq: f64,
    samples: usize,
    max_pos: f64,
    max_att: f64,
    max_rotor: f64,
    final_pos: f64,
}

impl Errors {
    /// Records the state `x` against the reference `d` with commanded rotor speeds `s`.
    fn record(&mut self, x: &X, d: &State, s: [f64; 4]) {
        let e = norm(&sub(x.r, d.position));
        self.sum_sq += e * e;
        self.samples += 1;
        self.max_pos = self.max_pos.max(e);
        self.max_att = self
            .max_att
            .max(attitude_angle(x.q, normalize(d.quaternion)));
        self.max_rotor = s.iter().fold(self.max_rotor, |a, &si| a.max(si.abs()));
        self.final_pos = e;
    }

    fn report(
        &self,
        options: &SimOptions,
        vehicle: &Vehicle,
        steps: usize,
        end: f64,
        diverged: bool,
    ) -> SimReport {
        SimReport {
            controller: options.controller,
            rate_hz: options.rate_hz,
            steps,
            duration: end,
            rms_position_error: (self.sum_sq / self.samples as f64).sqrt(),
            max_position_error: self.max_pos,
            final_position_error: self.final_pos,
            max_attitude_error: self.max_att,
            max_attitude_error_deg: self.max_att.to_degrees(),
            max_abs_rotor_speed: self.max_rotor,
            max_rotor_speed: vehicle.max_rotor_speed,
            rotor_limit_exceeded: self.max_rotor > vehicle.max_rotor_speed,
            diverged,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_rotation_is_hamilton_body_to_world() {
        // 90 degrees about z maps e1 to e2.
        let q = qaxis([0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2);
        let v = rotate(q, [1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12);
        assert!(
            (attitude_angle(q, [1.0, 0.0, 0.0, 0.0]) - std::f64::consts::FRAC_PI_2).abs() < 1e-12
        );
    }
}
