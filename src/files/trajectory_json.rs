//! Trajectory output format, version 1 (JSON), built from a plan (no I/O here).
//!
//! [`trajectory_json`] writes exactly the format of `spec/trajectory-format.md`;
//! [`read_trajectory`] rebuilds the [`HybridTrajectory`] of an `optimal` (or `limit_reached`)
//! file for `flipsnap simulate` and `flipsnap plot`.
//!
//! Key sets, by what the plan carries:
//! - with a trajectory (`optimal`, and `limit_reached` when the search had an incumbent):
//!   `format problem status message gravity vehicle cost postures switch_waypoints segments
//!   charts yaw search checks samples`;
//! - without (`infeasible`, `not_flyable`, `error`, `limit_reached` without incumbent):
//!   `format problem status message gravity vehicle cost postures switch_waypoints search`,
//!   with `cost: null`, `postures: []`, `switch_waypoints: []`.
//!
//! `limit_reached` is an extension of the spec's status list (a search limit stopped the
//! search; the message gives the gap). JSON has no NaN: every number is checked, and a plan
//! that would need a non-finite number is written with status `error` and a message naming
//! the key instead.

use crate::flatness::HybridTrajectory;
use crate::flatness::charts::ChartInterval;
use crate::flatness::checks::Checks;
use crate::flatness::yaw::YawPiece;
use crate::model::mode::{Chart, Posture};
use crate::model::problem::Vehicle;
use crate::numerics::poly::{NCOEF, Segment, sample_times};
use crate::plan::{Plan, Status};
use crate::search::SearchStats;
use serde_json::{Map, Value};

/// Version of the output format written by [`trajectory_json`].
pub const FORMAT_VERSION: u64 = 1;

/// The `status` string of a plan status (`Status::name`).
pub fn status_name(status: Status) -> &'static str {
    status.name()
}

/// Number writer that remembers the first non-finite value and its key.
struct Nums {
    bad: Option<String>,
}

impl Nums {
    fn f(&mut self, key: &str, x: f64) -> Value {
        match serde_json::Number::from_f64(x) {
            Some(n) => Value::Number(n),
            None => {
                if self.bad.is_none() {
                    self.bad = Some(key.to_string());
                }
                Value::Null
            }
        }
    }
    fn arr(&mut self, key: &str, xs: &[f64]) -> Value {
        Value::Array(xs.iter().map(|&x| self.f(key, x)).collect())
    }
}

fn vehicle_json(n: &mut Nums, v: &Vehicle) -> Value {
    let mut m = Map::new();
    m.insert("mass".into(), n.f("vehicle.mass", v.mass));
    m.insert("inertia".into(), n.arr("vehicle.inertia", &v.inertia));
    m.insert("arm_length".into(), n.f("vehicle.arm_length", v.arm_length));
    m.insert("k_f".into(), n.f("vehicle.k_f", v.k_f));
    m.insert("k_m".into(), n.f("vehicle.k_m", v.k_m));
    m.insert(
        "max_rotor_speed".into(),
        n.f("vehicle.max_rotor_speed", v.max_rotor_speed),
    );
    Value::Object(m)
}

fn search_json(n: &mut Nums, s: &SearchStats) -> Value {
    let mut m = Map::new();
    m.insert("method".into(), Value::from(s.method.name()));
    m.insert("sequences".into(), Value::from(s.sequences));
    m.insert("nodes".into(), Value::from(s.nodes));
    m.insert("qp_solves".into(), Value::from(s.qp_solves));
    m.insert("pruned".into(), Value::from(s.pruned));
    m.insert("infeasible".into(), Value::from(s.infeasible));
    m.insert("rejected".into(), Value::from(s.rejected));
    m.insert(
        "lower_bound".into(),
        match s.lower_bound {
            Some(b) => n.f("search.lower_bound", b),
            None => Value::Null,
        },
    );
    m.insert("seconds".into(), n.f("search.seconds", s.seconds));
    Value::Object(m)
}

fn checks_json(n: &mut Nums, c: &Checks) -> Value {
    let mut m = Map::new();
    m.insert(
        "max_abs_rotor_speed".into(),
        n.f("checks.max_abs_rotor_speed", c.max_abs_rotor_speed),
    );
    m.insert("flyable".into(), Value::Bool(c.flyable));
    m.insert(
        "max_body_rate".into(),
        n.f("checks.max_body_rate", c.max_body_rate),
    );
    m.insert(
        "min_thrust_norm_off_switch".into(),
        n.f(
            "checks.min_thrust_norm_off_switch",
            c.min_thrust_norm_off_switch,
        ),
    );
    Value::Object(m)
}

fn segments_json(n: &mut Nums, segs: &[Segment]) -> Value {
    Value::Array(
        segs.iter()
            .map(|s| {
                let mut m = Map::new();
                m.insert("start".into(), n.f("segments.start", s.start));
                m.insert("duration".into(), n.f("segments.duration", s.duration));
                m.insert("posture".into(), Value::from(s.posture.symbol()));
                m.insert(
                    "coefficients".into(),
                    Value::Array(
                        s.coeffs
                            .iter()
                            .map(|c| n.arr("segments.coefficients", c))
                            .collect(),
                    ),
                );
                Value::Object(m)
            })
            .collect(),
    )
}

fn charts_json(n: &mut Nums, charts: &[ChartInterval]) -> Value {
    Value::Array(
        charts
            .iter()
            .map(|c| {
                let mut m = Map::new();
                m.insert("start".into(), n.f("charts.start", c.start));
                m.insert("end".into(), n.f("charts.end", c.end));
                m.insert("chart".into(), Value::from(c.chart.symbol()));
                Value::Object(m)
            })
            .collect(),
    )
}

fn yaw_json(n: &mut Nums, yaw: &[YawPiece]) -> Value {
    Value::Array(
        yaw.iter()
            .map(|y| {
                let mut m = Map::new();
                m.insert("start".into(), n.f("yaw.start", y.start));
                m.insert("duration".into(), n.f("yaw.duration", y.duration));
                m.insert("chart".into(), Value::from(y.chart.symbol()));
                m.insert("coefficients".into(), n.arr("yaw.coefficients", &y.coeffs));
                Value::Object(m)
            })
            .collect(),
    )
}

/// The `samples` block: full states at `poly::sample_times(end, rate_hz)`.
fn samples_json(n: &mut Nums, traj: &HybridTrajectory, rate_hz: f64) -> Value {
    let times = sample_times(traj.end_time(), rate_hz);
    let mut cols: [Vec<Value>; 15] = Default::default();
    for &t in &times {
        let s = traj.state(t);
        cols[0].push(n.f("samples.t", t));
        cols[1].push(Value::from(s.mode.label()));
        cols[2].push(n.arr("samples.position", &s.position));
        cols[3].push(n.arr("samples.velocity", &s.velocity));
        cols[4].push(n.arr("samples.acceleration", &s.acceleration));
        cols[5].push(n.arr("samples.jerk", &s.jerk));
        cols[6].push(n.arr("samples.snap", &s.snap));
        cols[7].push(n.f("samples.yaw", s.yaw));
        cols[8].push(n.arr("samples.quaternion", &s.quaternion));
        cols[9].push(n.arr("samples.angular_velocity", &s.angular_velocity));
        cols[10].push(n.arr("samples.angular_acceleration", &s.angular_acceleration));
        cols[11].push(n.f("samples.thrust", s.thrust));
        cols[12].push(n.arr("samples.moments", &s.moments));
        cols[13].push(n.arr("samples.rotor_speeds", &s.rotor_speeds));
    }
    let names = [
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
    let mut m = Map::new();
    m.insert("rate_hz".into(), n.f("samples.rate_hz", rate_hz));
    for (name, col) in names.iter().zip(cols.iter_mut()) {
        m.insert((*name).into(), Value::Array(std::mem::take(col)));
    }
    Value::Object(m)
}

/// The keys of a trajectory-carrying output, in the order they are written.
pub const KEYS_WITH_TRAJECTORY: [&str; 15] = [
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

/// The keys of an output without trajectory (`infeasible`, `not_flyable`, `error`).
pub const KEYS_WITHOUT_TRAJECTORY: [&str; 10] = [
    "format",
    "problem",
    "status",
    "message",
    "gravity",
    "vehicle",
    "cost",
    "postures",
    "switch_waypoints",
    "search",
];

/// Header shared by every status.
fn header(n: &mut Nums, plan: &Plan, status: &str, message: &str) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("format".into(), Value::from(FORMAT_VERSION));
    m.insert("problem".into(), Value::from(plan.problem.clone()));
    m.insert("status".into(), Value::from(status));
    m.insert("message".into(), Value::from(message));
    m.insert("gravity".into(), n.f("gravity", plan.gravity));
    m.insert("vehicle".into(), vehicle_json(n, &plan.vehicle));
    m
}

/// The output without trajectory, with the given status and message.
fn without_trajectory(plan: &Plan, status: &str, message: &str) -> Value {
    let mut n = Nums { bad: None };
    let mut m = header(&mut n, plan, status, message);
    m.insert("cost".into(), Value::Null);
    m.insert("postures".into(), Value::Array(Vec::new()));
    m.insert("switch_waypoints".into(), Value::Array(Vec::new()));
    m.insert("search".into(), search_json(&mut n, &plan.stats));
    if let Some(key) = n.bad {
        // Even the header is not finite (a bad vehicle, gravity or timer): write zeros there
        // rather than NaN, with status error.
        let mut fixed = plan.clone();
        fixed.gravity = finite_or_zero(fixed.gravity);
        let v = &mut fixed.vehicle;
        v.mass = finite_or_zero(v.mass);
        v.inertia = v.inertia.map(finite_or_zero);
        v.arm_length = finite_or_zero(v.arm_length);
        v.k_f = finite_or_zero(v.k_f);
        v.k_m = finite_or_zero(v.k_m);
        v.max_rotor_speed = finite_or_zero(v.max_rotor_speed);
        fixed.stats.lower_bound = fixed.stats.lower_bound.filter(|b| b.is_finite());
        fixed.stats.seconds = finite_or_zero(fixed.stats.seconds);
        let msg = format!(
            "non-finite value in `{key}` (written as 0){}",
            sep_message(message)
        );
        return without_trajectory(&fixed, "error", &msg);
    }
    Value::Object(m)
}

fn finite_or_zero(x: f64) -> f64 {
    if x.is_finite() { x } else { 0.0 }
}

fn sep_message(m: &str) -> String {
    if m.is_empty() {
        String::new()
    } else {
        format!("; {m}")
    }
}

/// The output JSON of a plan, with samples at `rate_hz` (see the module doc for the key sets).
///
/// A plan carrying a trajectory is written in full; a non-finite number anywhere (or a rate
/// that is not a positive finite number) turns it into status `error` without trajectory,
/// with a message naming the key.
pub fn trajectory_json(plan: &Plan, rate_hz: f64) -> Value {
    let carries = matches!(plan.status, Status::Optimal | Status::LimitReached);
    let found = match (&plan.found, plan.status) {
        (Some(f), _) if carries => f,
        (None, Status::Optimal) => {
            // "optimal" always carries a trajectory; a plan without one is an internal error.
            let msg = format!(
                "status optimal without a trajectory{}",
                sep_message(&plan.message)
            );
            return without_trajectory(plan, "error", &msg);
        }
        _ => return without_trajectory(plan, status_name(plan.status), &plan.message),
    };
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return without_trajectory(
            plan,
            "error",
            &format!("samples.rate_hz: expected a positive number, got {rate_hz}"),
        );
    }
    let traj = &found.trajectory;
    if traj.segments.is_empty()
        || traj.knots.len() != traj.segments.len() + 1
        || !traj.end_time().is_finite()
    {
        return without_trajectory(plan, "error", "segments: the trajectory has no valid knots");
    }
    let mut n = Nums { bad: None };
    let mut m = header(&mut n, plan, status_name(plan.status), &plan.message);
    m.insert("cost".into(), n.f("cost", found.translation.cost));
    m.insert(
        "postures".into(),
        Value::Array(
            found
                .postures
                .iter()
                .map(|p| Value::from(p.symbol()))
                .collect(),
        ),
    );
    m.insert(
        "switch_waypoints".into(),
        Value::Array(
            traj.switch_waypoints
                .iter()
                .map(|&w| Value::from(w))
                .collect(),
        ),
    );
    m.insert("segments".into(), segments_json(&mut n, &traj.segments));
    m.insert("charts".into(), charts_json(&mut n, &traj.charts));
    m.insert("yaw".into(), yaw_json(&mut n, &traj.yaw));
    m.insert("search".into(), search_json(&mut n, &plan.stats));
    m.insert("checks".into(), checks_json(&mut n, &found.checks));
    if n.bad.is_none() {
        // The samples are only computed for an otherwise finite trajectory.
        m.insert("samples".into(), samples_json(&mut n, traj, rate_hz));
    }
    match n.bad {
        None => Value::Object(m),
        Some(key) => without_trajectory(
            plan,
            "error",
            &format!("non-finite value in `{key}`{}", sep_message(&plan.message)),
        ),
    }
}

// ---------------------------------------------------------------------------------------
// Reading back.

fn get<'a>(obj: &'a Value, parent: &str, key: &str) -> Result<&'a Value, String> {
    obj.get(key)
        .ok_or_else(|| format!("{}: missing key", join(parent, key)))
}

fn join(parent: &str, key: &str) -> String {
    if parent.is_empty() {
        key.to_string()
    } else {
        format!("{parent}.{key}")
    }
}

fn as_num(v: &Value, key: &str) -> Result<f64, String> {
    v.as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| format!("{key}: expected a finite number, found {}", short(v)))
}

fn as_positive(v: &Value, key: &str) -> Result<f64, String> {
    let x = as_num(v, key)?;
    if x > 0.0 {
        Ok(x)
    } else {
        Err(format!("{key}: expected a positive number, found {x}"))
    }
}

fn as_array<'a>(v: &'a Value, key: &str) -> Result<&'a Vec<Value>, String> {
    v.as_array()
        .ok_or_else(|| format!("{key}: expected an array, found {}", short(v)))
}

fn nums<const N: usize>(v: &Value, key: &str) -> Result<[f64; N], String> {
    let a = as_array(v, key)?;
    if a.len() != N {
        return Err(format!(
            "{key}: expected an array of {N} numbers, found {} elements",
            a.len()
        ));
    }
    let mut out = [0.0; N];
    for (i, x) in a.iter().enumerate() {
        out[i] = as_num(x, &format!("{key}[{i}]"))?;
    }
    Ok(out)
}

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 40 {
        format!(
            "{}...",
            &s[..s.char_indices().nth(37).map(|c| c.0).unwrap_or(s.len())]
        )
    } else {
        s
    }
}

fn chart_of(v: &Value, key: &str) -> Result<Chart, String> {
    match v.as_str() {
        Some("N") => Ok(Chart::N),
        Some("S") => Ok(Chart::S),
        _ => Err(format!(
            "{key}: expected \"N\" or \"S\", found {}",
            short(v)
        )),
    }
}

/// Two instants are the same knot when they differ by at most this (relative to the end).
fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-9 * scale.max(1.0)
}

/// Reads the vehicle block (every parameter positive).
pub fn read_vehicle(v: &Value) -> Result<Vehicle, String> {
    let p = "vehicle";
    if !v.is_object() {
        return Err(format!("{p}: expected an object, found {}", short(v)));
    }
    let inertia = nums::<3>(get(v, p, "inertia")?, "vehicle.inertia")?;
    if let Some(i) = inertia.iter().position(|&x| x <= 0.0) {
        return Err(format!(
            "vehicle.inertia[{i}]: expected a positive number, found {}",
            inertia[i]
        ));
    }
    Ok(Vehicle {
        mass: as_positive(get(v, p, "mass")?, "vehicle.mass")?,
        inertia,
        arm_length: as_positive(get(v, p, "arm_length")?, "vehicle.arm_length")?,
        k_f: as_positive(get(v, p, "k_f")?, "vehicle.k_f")?,
        k_m: as_positive(get(v, p, "k_m")?, "vehicle.k_m")?,
        max_rotor_speed: as_positive(get(v, p, "max_rotor_speed")?, "vehicle.max_rotor_speed")?,
    })
}

/// Rebuilds the trajectory of an output file (status `optimal` or `limit_reached`): segments,
/// knots (segment starts and the last end), switch waypoints, charts, yaw pieces, vehicle and
/// gravity. Errors name the key and what was expected; the result is checked to be a valid
/// trajectory (contiguous segments, charts and yaw pieces covering `[0, end]`, each yaw piece
/// inside a chart interval of its chart), so that evaluating it cannot fail.
pub fn read_trajectory(json: &Value) -> Result<HybridTrajectory, String> {
    if !json.is_object() {
        return Err(format!("expected a JSON object, found {}", short(json)));
    }
    let format = get(json, "", "format")?;
    if format.as_u64() != Some(FORMAT_VERSION) {
        return Err(format!(
            "format: expected {FORMAT_VERSION}, found {}",
            short(format)
        ));
    }
    let status = get(json, "", "status")?;
    match status.as_str() {
        Some("optimal") => {}
        Some("limit_reached") if json.get("segments").is_some() => {}
        Some("limit_reached") => {
            return Err(
                "status: \"limit_reached\" without a trajectory (the search found no incumbent)"
                    .into(),
            );
        }
        Some(s @ ("infeasible" | "not_flyable" | "error")) => {
            let msg = json.get("message").and_then(|m| m.as_str()).unwrap_or("");
            return Err(format!(
                "status: expected \"optimal\" (a trajectory), found \"{s}\"{}",
                if msg.is_empty() {
                    String::new()
                } else {
                    format!(" ({msg})")
                }
            ));
        }
        _ => {
            return Err(format!(
                "status: expected one of \"optimal\" \"infeasible\" \"not_flyable\" \"error\" \"limit_reached\", found {}",
                short(status)
            ));
        }
    }
    let gravity = as_positive(get(json, "", "gravity")?, "gravity")?;
    let vehicle = read_vehicle(get(json, "", "vehicle")?)?;

    // Segments and knots.
    let segs = as_array(get(json, "", "segments")?, "segments")?;
    if segs.is_empty() {
        return Err("segments: expected at least one segment".into());
    }
    let mut segments = Vec::with_capacity(segs.len());
    let mut knots = Vec::with_capacity(segs.len() + 1);
    for (j, s) in segs.iter().enumerate() {
        let p = format!("segments[{j}]");
        if !s.is_object() {
            return Err(format!("{p}: expected an object, found {}", short(s)));
        }
        let start = as_num(get(s, &p, "start")?, &format!("{p}.start"))?;
        let duration = as_positive(get(s, &p, "duration")?, &format!("{p}.duration"))?;
        let pv = get(s, &p, "posture")?;
        let posture = pv
            .as_str()
            .and_then(Posture::from_symbol)
            .ok_or_else(|| format!("{p}.posture: expected \"+\" or \"-\", found {}", short(pv)))?;
        let ck = format!("{p}.coefficients");
        let c = as_array(get(s, &p, "coefficients")?, &ck)?;
        if c.len() != 3 {
            return Err(format!(
                "{ck}: expected 3 arrays (x, y, z) of {NCOEF} numbers, found {} elements",
                c.len()
            ));
        }
        let mut coeffs = [[0.0; NCOEF]; 3];
        for axis in 0..3 {
            coeffs[axis] = nums::<NCOEF>(&c[axis], &format!("{ck}[{axis}]"))?;
        }
        match knots.last() {
            None => {
                if start != 0.0 {
                    return Err(format!(
                        "{p}.start: expected 0 (the first segment starts at t = 0), found {start}"
                    ));
                }
            }
            Some(&prev_end) => {
                if !close(start, prev_end, prev_end) {
                    return Err(format!(
                        "{p}.start: expected the previous segment's end {prev_end}, found {start}"
                    ));
                }
            }
        }
        if j == 0 {
            knots.push(start);
        } else {
            // The segment's own start is the knot (it was written from the knot).
            *knots.last_mut().unwrap() = start;
        }
        knots.push(start + duration);
        segments.push(Segment {
            start,
            duration,
            posture,
            coeffs,
        });
    }
    let end = *knots.last().unwrap();
    if !end.is_finite() {
        return Err("segments: the end time is not finite".into());
    }

    let sw = as_array(get(json, "", "switch_waypoints")?, "switch_waypoints")?;
    let mut switch_waypoints = Vec::with_capacity(sw.len());
    for (i, w) in sw.iter().enumerate() {
        let k = w
            .as_u64()
            .map(|k| k as usize)
            .filter(|&k| k >= 1 && k < segments.len())
            .ok_or_else(|| {
                format!(
                    "switch_waypoints[{i}]: expected an interior waypoint index 1..{}, found {}",
                    segments.len() - 1,
                    short(w)
                )
            })?;
        if segments[k - 1].posture == segments[k].posture {
            return Err(format!(
                "switch_waypoints[{i}]: the postures of segments {} and {k} are equal",
                k - 1
            ));
        }
        switch_waypoints.push(k);
    }
    for k in 1..segments.len() {
        if segments[k - 1].posture != segments[k].posture && !switch_waypoints.contains(&k) {
            return Err(format!(
                "switch_waypoints: expected waypoint {k}, where the posture changes"
            ));
        }
    }

    // Charts.
    let ch = as_array(get(json, "", "charts")?, "charts")?;
    if ch.is_empty() {
        return Err("charts: expected at least one chart interval".into());
    }
    let mut charts: Vec<ChartInterval> = Vec::with_capacity(ch.len());
    for (i, c) in ch.iter().enumerate() {
        let p = format!("charts[{i}]");
        if !c.is_object() {
            return Err(format!("{p}: expected an object, found {}", short(c)));
        }
        let start = as_num(get(c, &p, "start")?, &format!("{p}.start"))?;
        let cend = as_num(get(c, &p, "end")?, &format!("{p}.end"))?;
        let chart = chart_of(get(c, &p, "chart")?, &format!("{p}.chart"))?;
        let expected = charts.last().map(|c| c.end).unwrap_or(0.0);
        if !close(start, expected, end) {
            return Err(format!(
                "{p}.start: expected {expected} (consecutive intervals from 0), found {start}"
            ));
        }
        if cend < start {
            return Err(format!(
                "{p}.end: expected at least the start {start}, found {cend}"
            ));
        }
        charts.push(ChartInterval {
            start,
            end: cend,
            chart,
        });
    }
    let last_chart_end = charts.last().unwrap().end;
    if !close(last_chart_end, end, end) {
        return Err(format!(
            "charts[{}].end: expected the trajectory's end {end}, found {last_chart_end}",
            charts.len() - 1
        ));
    }

    // Yaw pieces.
    let yw = as_array(get(json, "", "yaw")?, "yaw")?;
    if yw.is_empty() {
        return Err("yaw: expected at least one yaw piece".into());
    }
    let mut yaw: Vec<YawPiece> = Vec::with_capacity(yw.len());
    for (i, y) in yw.iter().enumerate() {
        let p = format!("yaw[{i}]");
        if !y.is_object() {
            return Err(format!("{p}: expected an object, found {}", short(y)));
        }
        let start = as_num(get(y, &p, "start")?, &format!("{p}.start"))?;
        let duration = as_positive(get(y, &p, "duration")?, &format!("{p}.duration"))?;
        let chart = chart_of(get(y, &p, "chart")?, &format!("{p}.chart"))?;
        let coeffs = nums::<NCOEF>(get(y, &p, "coefficients")?, &format!("{p}.coefficients"))?;
        let expected = yaw.last().map(|y| y.start + y.duration).unwrap_or(0.0);
        if !close(start, expected, end) {
            return Err(format!(
                "{p}.start: expected {expected} (consecutive pieces from 0), found {start}"
            ));
        }
        let mid = start + 0.5 * duration;
        let inside = charts.iter().any(|c| {
            c.chart == chart
                && c.start <= mid
                && mid <= c.end
                && start >= c.start - crate::numerics::time_tolerance(end)
                && start + duration <= c.end + crate::numerics::time_tolerance(end)
        });
        if !inside {
            return Err(format!(
                "{p}: expected a piece inside one chart interval of chart {chart}"
            ));
        }
        yaw.push(YawPiece {
            start,
            duration,
            chart,
            coeffs,
        });
    }
    let last_yaw = yaw.last().unwrap();
    if !close(last_yaw.start + last_yaw.duration, end, end) {
        return Err(format!(
            "yaw[{}]: expected the pieces to end at the trajectory's end {end}, found {}",
            yaw.len() - 1,
            last_yaw.start + last_yaw.duration
        ));
    }

    Ok(HybridTrajectory {
        gravity,
        vehicle,
        segments,
        knots,
        switch_waypoints,
        charts,
        yaw,
    })
}

/// The `cost` of an output file recomputed from its segments (sum of the exact snap costs).
pub fn cost_of(traj: &HybridTrajectory) -> f64 {
    traj.segments.iter().map(Segment::snap_cost).sum()
}
