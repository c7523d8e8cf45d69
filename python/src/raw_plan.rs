//! `RawPlan`: a [`flipsnap::Plan`] seen from Python (the package's `flipsnap.Plan` wraps it
//! and turns the flat lists into numpy arrays).

use crate::Failure;
use crate::from_json::plan_from_value;
use flipsnap::Plan;
use flipsnap::flatness::HybridTrajectory;
use flipsnap::flatness::State;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use serde_json::Value;
use std::collections::HashMap;

/// The vector-valued keys of a sample, with their widths (the JSON's `samples` keys less `t`,
/// `mode`, `yaw` and `thrust`, which are scalars).
pub(crate) const VECTOR_KEYS: [(&str, usize); 10] = [
    ("position", 3),
    ("velocity", 3),
    ("acceleration", 3),
    ("jerk", 3),
    ("snap", 3),
    ("quaternion", 4),
    ("angular_velocity", 3),
    ("angular_acceleration", 3),
    ("moments", 3),
    ("rotor_speeds", 4),
];

/// Sampled states: the JSON's numeric sample keys as flat columns, and the mode labels.
type Samples = (HashMap<&'static str, Vec<f64>>, Vec<String>);

/// A plan (immutable).
#[pyclass(frozen, module = "flipsnap._flipsnap")]
pub struct RawPlan {
    pub(crate) plan: Plan,
}

impl RawPlan {
    pub(crate) fn new(plan: Plan) -> RawPlan {
        RawPlan { plan }
    }

    pub(crate) fn trajectory(&self) -> Option<&HybridTrajectory> {
        self.plan.found.as_ref().map(|f| &f.trajectory)
    }

    /// The trajectory, or a `ValueError` naming the status.
    pub(crate) fn require_trajectory(&self) -> PyResult<&HybridTrajectory> {
        self.trajectory().ok_or_else(|| {
            PyValueError::new_err(format!(
                "{}: status {}: the plan has no trajectory",
                self.plan.problem,
                self.plan.status.name()
            ))
        })
    }

    /// The planned state at `t` clamped to `[0, end]` (held at the end state after it).
    pub(crate) fn held_state(traj: &HybridTrajectory, t: f64) -> State {
        let end = traj.end_time();
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, end) };
        traj.state(t)
    }

    /// The JSON value of the CLI (`flipsnap solve --rate RATE`).
    fn json_value(&self, rate: f64) -> Value {
        flipsnap::files::trajectory_json(&self.plan, rate)
    }
}

/// The rate check of the CLI's `--rate`.
fn check_rate(rate: f64) -> Result<f64, Failure> {
    if rate.is_finite() && rate > 0.0 && rate <= 1.0e5 {
        Ok(rate)
    } else {
        Err(Failure::input(
            "<arguments>",
            "rate",
            format!("expected a sample rate in Hz, a number in (0, 100000], got `{rate}`"),
        ))
    }
}

#[pymethods]
impl RawPlan {
    /// Problem name.
    #[getter]
    fn problem(&self) -> &str {
        &self.plan.problem
    }

    /// `"optimal"`, `"infeasible"`, `"not_flyable"` or `"limit_reached"`.
    #[getter]
    fn status(&self) -> &'static str {
        self.plan.status.name()
    }

    /// Detail ("" when optimal).
    #[getter]
    fn message(&self) -> &str {
        &self.plan.message
    }

    /// m/s^2.
    #[getter]
    fn gravity(&self) -> f64 {
        self.plan.gravity
    }

    /// The posture string (`"++--"`), None without trajectory.
    #[getter]
    fn postures(&self) -> Option<String> {
        self.plan
            .postures()
            .map(flipsnap::model::sequence_string)
    }

    /// Snap cost J, None without trajectory.
    #[getter]
    fn cost(&self) -> Option<f64> {
        self.plan.cost()
    }

    /// Waypoints where the posture changes (empty without trajectory).
    #[getter]
    fn switch_waypoints(&self) -> Vec<usize> {
        self.trajectory()
            .map(|t| t.switch_waypoints.clone())
            .unwrap_or_default()
    }

    /// Knot instants of the waypoints, s (empty without trajectory).
    #[getter]
    fn knots(&self) -> Vec<f64> {
        self.trajectory()
            .map(|t| t.knots.clone())
            .unwrap_or_default()
    }

    /// s, None without trajectory.
    #[getter]
    fn duration(&self) -> Option<f64> {
        self.trajectory().map(|t| t.end_time())
    }

    /// The JSON's `vehicle`, `search` and `checks` blocks (checks null without trajectory),
    /// as one JSON object text.
    fn blocks_json(&self) -> String {
        let v = self.json_value(1.0);
        let pick = |k: &str| v.get(k).cloned().unwrap_or(Value::Null);
        serde_json::json!({
            "vehicle": pick("vehicle"),
            "search": pick("search"),
            "checks": pick("checks"),
        })
        .to_string()
    }

    /// Exactly the CLI's JSON text (`flipsnap solve --rate RATE`).
    #[pyo3(signature = (rate=100.0))]
    fn to_json(&self, py: Python<'_>, rate: f64) -> PyResult<String> {
        let rate = check_rate(rate).map_err(|f| f.into_py(py))?;
        if let Some(end) = self.trajectory().map(|t| t.end_time()) {
            flipsnap::model::output_budget(&self.plan.problem, "rate", end, rate)
                .map_err(|e| Failure::from(e).into_py(py))?;
        }
        py.detach(|| {
            serde_json::to_string_pretty(&self.json_value(rate)).map(|mut s| {
                s.push('\n');
                s
            })
        })
        .map_err(|e| PyValueError::new_err(format!("cannot serialise the trajectory: {e}")))
    }

    /// States at the given instants (each in `[0, duration]`): the JSON's sample keys as
    /// flat lists (vectors row-major), and the mode labels.
    fn sample_flat(&self, py: Python<'_>, times: Vec<f64>) -> PyResult<Samples> {
        let traj = self.require_trajectory()?;
        let end = traj.end_time();
        if let Some(t) = times.iter().find(|t| !(**t >= 0.0 && **t <= end)) {
            return Err(PyValueError::new_err(format!(
                "sample: expected times in [0, {end}] (the trajectory's duration), got {t}"
            )));
        }
        let states: Vec<State> = py.detach(|| times.iter().map(|&t| traj.state(t)).collect());
        let mut out: HashMap<&'static str, Vec<f64>> = HashMap::new();
        out.insert("t", states.iter().map(|s| s.t).collect());
        out.insert("yaw", states.iter().map(|s| s.yaw).collect());
        out.insert("thrust", states.iter().map(|s| s.thrust).collect());
        for (key, _) in VECTOR_KEYS {
            let col: Vec<f64> = states
                .iter()
                .flat_map(|s| vector_of(s, key).to_vec())
                .collect();
            out.insert(key, col);
        }
        let modes = states.iter().map(|s| s.mode.label()).collect();
        Ok((out, modes))
    }

    /// RotorPy's flat outputs at `t`, held at the end state after the last waypoint (and at
    /// the start before 0): `x, x_dot, x_ddot, x_dddot, x_ddddot` (15 numbers) then `yaw,
    /// yaw_dot, yaw_ddot` (chart-local).
    fn flat_output(&self, t: f64) -> PyResult<Vec<f64>> {
        let traj = self.require_trajectory()?;
        let end = traj.end_time();
        let tc = if t.is_nan() { 0.0 } else { t.clamp(0.0, end) };
        let s = traj.state(tc);
        let mut out = Vec::with_capacity(18);
        for v in [s.position, s.velocity, s.acceleration, s.jerk, s.snap] {
            out.extend_from_slice(&v);
        }
        out.extend_from_slice(&traj.yaw_at(tc));
        Ok(out)
    }

    /// Pickling support: the CLI's JSON text (samples at 1 Hz, they are not read back).
    fn __reduce__(slf: &Bound<'_, Self>) -> PyResult<(Py<PyAny>, (String,))> {
        let py = slf.py();
        let json = slf.get().to_json(py, 1.0)?;
        let module = py.import("flipsnap._flipsnap")?;
        Ok((module.getattr("plan_from_json")?.unbind(), (json,)))
    }
}

/// The named vector of a state.
pub(crate) fn vector_of<'a>(s: &'a State, key: &str) -> &'a [f64] {
    match key {
        "position" => &s.position,
        "velocity" => &s.velocity,
        "acceleration" => &s.acceleration,
        "jerk" => &s.jerk,
        "snap" => &s.snap,
        "quaternion" => &s.quaternion,
        "angular_velocity" => &s.angular_velocity,
        "angular_acceleration" => &s.angular_acceleration,
        "moments" => &s.moments,
        _ => &s.rotor_speeds,
    }
}

/// Rebuilds a plan from the CLI's JSON text (what pickling writes).
#[pyfunction]
pub(crate) fn plan_from_json(py: Python<'_>, text: &str) -> PyResult<RawPlan> {
    let value: Value = serde_json::from_str(text)
        .map_err(|e| Failure::input("<json>", "", format!("not JSON: {e}")).into_py(py))?;
    plan_from_value(&value)
        .map(RawPlan::new)
        .map_err(|e| Failure::input("<json>", "", e).into_py(py))
}
