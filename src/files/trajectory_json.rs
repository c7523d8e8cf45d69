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
use crate::flatness::state::State;
use crate::flatness::yaw::YawPiece;
use crate::model::mode::Mode;
use crate::model::mode::{Chart, Posture};
use crate::model::problem::Vehicle;
use crate::numerics::poly::{NCOEF, Segment};
use crate::plan::{Plan, Status};
use crate::search::Found;
use crate::search::SearchStats;
use serde::ser::{self, Serialize, SerializeMap, Serializer};
use serde_json::Value;
use std::cell::RefCell;

/// Version of the output format written by [`trajectory_json`].
pub(crate) const FORMAT_VERSION: u64 = 1;

/// The `status` string of a plan status (`Status::name`).
pub(crate) fn status_name(status: Status) -> &'static str {
    status.name()
}

/// Serialisation context: the first non-finite number stops the writer, its key kept here.
struct Ctx {
    bad: RefCell<Option<String>>,
}

impl Ctx {
    fn new() -> Ctx {
        Ctx {
            bad: RefCell::new(None),
        }
    }
    fn fail<E: ser::Error>(&self, key: &str) -> E {
        if self.bad.borrow().is_none() {
            *self.bad.borrow_mut() = Some(key.to_string());
        }
        E::custom(format!("non-finite value in `{key}`"))
    }
}

/// A number under `key` (non-finite: the writer stops).
struct Num<'c>(&'c Ctx, &'static str, f64);

impl Serialize for Num<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.2.is_finite() {
            s.serialize_f64(self.2)
        } else {
            Err(self.0.fail(self.1))
        }
    }
}

/// An array of numbers under `key`.
struct Nums<'c, 'a>(&'c Ctx, &'static str, &'a [f64]);

impl Serialize for Nums<'_, '_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.2.iter().map(|&x| Num(self.0, self.1, x)))
    }
}

/// A sequence of `n` items made by `item(i)`, written one at a time.
struct Seq<F>(usize, F);

impl<T: Serialize, F: Fn(usize) -> T> Serialize for Seq<F> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq((0..self.0).map(&self.1))
    }
}

/// Largest integer JSON readers hold exactly in a double: `search.sequences` above it is
/// written as a decimal string.
pub(crate) const EXACT_JSON_INTEGER: u128 = 1 << 53;

struct VehicleJ<'c>(&'c Ctx, &'c Vehicle);

impl Serialize for VehicleJ<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (c, v) = (self.0, self.1);
        let mut m = s.serialize_map(Some(6))?;
        m.serialize_entry("mass", &Num(c, "vehicle.mass", v.mass))?;
        m.serialize_entry("inertia", &Nums(c, "vehicle.inertia", &v.inertia))?;
        m.serialize_entry("arm_length", &Num(c, "vehicle.arm_length", v.arm_length))?;
        m.serialize_entry("k_f", &Num(c, "vehicle.k_f", v.k_f))?;
        m.serialize_entry("k_m", &Num(c, "vehicle.k_m", v.k_m))?;
        let max = Num(c, "vehicle.max_rotor_speed", v.max_rotor_speed);
        m.serialize_entry("max_rotor_speed", &max)?;
        m.end()
    }
}

struct SearchJ<'c>(&'c Ctx, &'c SearchStats);

impl Serialize for SearchJ<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (c, st) = (self.0, self.1);
        let mut m = s.serialize_map(Some(9))?;
        m.serialize_entry("method", st.method.name())?;
        if st.sequences <= EXACT_JSON_INTEGER {
            m.serialize_entry("sequences", &(st.sequences as u64))?;
        } else {
            m.serialize_entry("sequences", &st.sequences.to_string())?;
        }
        m.serialize_entry("nodes", &st.nodes)?;
        m.serialize_entry("qp_solves", &st.qp_solves)?;
        m.serialize_entry("pruned", &st.pruned)?;
        m.serialize_entry("infeasible", &st.infeasible)?;
        m.serialize_entry("rejected", &st.rejected)?;
        let lb = st.lower_bound.map(|b| Num(c, "search.lower_bound", b));
        m.serialize_entry("lower_bound", &lb)?;
        m.serialize_entry("seconds", &Num(c, "search.seconds", st.seconds))?;
        m.end()
    }
}

struct ChecksJ<'c>(&'c Ctx, &'c Checks);

impl Serialize for ChecksJ<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (c, k) = (self.0, self.1);
        let mut m = s.serialize_map(Some(4))?;
        let max_s = Num(c, "checks.max_abs_rotor_speed", k.max_abs_rotor_speed);
        m.serialize_entry("max_abs_rotor_speed", &max_s)?;
        m.serialize_entry("flyable", &k.flyable)?;
        let max_w = Num(c, "checks.max_body_rate", k.max_body_rate);
        m.serialize_entry("max_body_rate", &max_w)?;
        let key = "checks.min_thrust_norm_off_switch";
        let min_f = Num(c, key, k.min_thrust_norm_off_switch);
        m.serialize_entry("min_thrust_norm_off_switch", &min_f)?;
        m.end()
    }
}

struct SegmentJ<'c>(&'c Ctx, &'c Segment);

impl Serialize for SegmentJ<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (c, g) = (self.0, self.1);
        let mut m = s.serialize_map(Some(4))?;
        m.serialize_entry("start", &Num(c, "segments.start", g.start))?;
        m.serialize_entry("duration", &Num(c, "segments.duration", g.duration))?;
        m.serialize_entry("posture", g.posture.symbol())?;
        let coeffs = Seq(3, |a: usize| {
            Nums(c, "segments.coefficients", g.coeffs[a].as_slice())
        });
        m.serialize_entry("coefficients", &coeffs)?;
        m.end()
    }
}

struct ChartJ<'c>(&'c Ctx, &'c ChartInterval);

impl Serialize for ChartJ<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (c, i) = (self.0, self.1);
        let mut m = s.serialize_map(Some(3))?;
        m.serialize_entry("start", &Num(c, "charts.start", i.start))?;
        m.serialize_entry("end", &Num(c, "charts.end", i.end))?;
        m.serialize_entry("chart", i.chart.symbol())?;
        m.end()
    }
}

struct YawJ<'c>(&'c Ctx, &'c YawPiece);

impl Serialize for YawJ<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (c, y) = (self.0, self.1);
        let mut m = s.serialize_map(Some(4))?;
        m.serialize_entry("start", &Num(c, "yaw.start", y.start))?;
        m.serialize_entry("duration", &Num(c, "yaw.duration", y.duration))?;
        m.serialize_entry("chart", y.chart.symbol())?;
        m.serialize_entry("coefficients", &Nums(c, "yaw.coefficients", &y.coeffs))?;
        m.end()
    }
}

/// The columns of `samples` (after `rate_hz`): output key and the key named in errors.
const SAMPLE_COLUMNS: [(&str, &str); 14] = [
    ("t", "samples.t"),
    ("mode", "samples.mode"),
    ("position", "samples.position"),
    ("velocity", "samples.velocity"),
    ("acceleration", "samples.acceleration"),
    ("jerk", "samples.jerk"),
    ("snap", "samples.snap"),
    ("yaw", "samples.yaw"),
    ("quaternion", "samples.quaternion"),
    ("angular_velocity", "samples.angular_velocity"),
    ("angular_acceleration", "samples.angular_acceleration"),
    ("thrust", "samples.thrust"),
    ("moments", "samples.moments"),
    ("rotor_speeds", "samples.rotor_speeds"),
];

/// Column `k` of the sample at time `t` with state `s` ([`SAMPLE_COLUMNS`]): numbers, or the
/// mode (`None`).
fn column<'s>(t: &'s f64, s: &'s State, k: usize) -> Option<&'s [f64]> {
    Some(match k {
        0 => std::slice::from_ref(t),
        1 => return None,
        2 => &s.position,
        3 => &s.velocity,
        4 => &s.acceleration,
        5 => &s.jerk,
        6 => &s.snap,
        7 => std::slice::from_ref(&s.yaw),
        8 => &s.quaternion,
        9 => &s.angular_velocity,
        10 => &s.angular_acceleration,
        11 => std::slice::from_ref(&s.thrust),
        12 => &s.moments,
        _ => &s.rotor_speeds,
    })
}

/// The instants of `poly::sample_times(end, rate_hz)` by index, without the list (the
/// regular instants `i / rate_hz` up to `end`, then `end` itself unless the last one is
/// within 1e-9 of it).
#[derive(Clone, Copy, Debug)]
pub(crate) struct SampleClock {
    rate_hz: f64,
    regular: usize,
    end: f64,
    closing: bool,
}

impl SampleClock {
    pub(crate) fn new(end: f64, rate_hz: f64) -> SampleClock {
        let n = (end * rate_hz + 1e-9).floor() as usize;
        // `i / rate_hz` grows with `i`: the instants up to `end` are a prefix.
        let mut regular = n + 1;
        while regular > 0 && (regular - 1) as f64 / rate_hz > end {
            regular -= 1;
        }
        let last = regular.checked_sub(1).map_or(-1.0, |i| i as f64 / rate_hz);
        SampleClock {
            rate_hz,
            regular,
            end,
            closing: (last - end).abs() > 1e-9,
        }
    }

    /// Number of instants.
    pub(crate) fn len(&self) -> usize {
        self.regular + usize::from(self.closing)
    }

    /// Instant `i` (`i < len`).
    pub(crate) fn at(&self, i: usize) -> f64 {
        if i < self.regular {
            i as f64 / self.rate_hz
        } else {
            self.end
        }
    }
}

/// Largest `samples` block whose states are evaluated once and kept while its columns are
/// written (about 300 bytes a sample: at most about 300 MB). A longer block evaluates each
/// state again for every column (and once before, for the non-finite check), so that its
/// memory does not grow with the number of samples; the bytes are the same.
pub const KEPT_SAMPLES: usize = 1_000_000;

/// One sample's value of a column under `key`, owned: an array of the first `len` numbers
/// (at most 4), or the first number alone when `len` is 0.
struct Small<'c>(&'c Ctx, &'static str, [f64; 4], usize);

impl Serialize for Small<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.3 {
            0 => Num(self.0, self.1, self.2[0]).serialize(s),
            len => Nums(self.0, self.1, &self.2[..len]).serialize(s),
        }
    }
}

/// The states of a `samples` block, kept or evaluated on demand ([`KEPT_SAMPLES`]).
enum Rows<'t> {
    Kept(Vec<State>),
    Evaluated(&'t HybridTrajectory),
}

impl Rows<'_> {
    fn state(&self, clock: &SampleClock, i: usize) -> std::borrow::Cow<'_, State> {
        match self {
            Rows::Kept(states) => std::borrow::Cow::Borrowed(&states[i]),
            Rows::Evaluated(traj) => std::borrow::Cow::Owned(traj.state(clock.at(i))),
        }
    }
}

/// The `samples` block: full states at `poly::sample_times(end, rate_hz)`, written column by
/// column (no JSON tree of the samples); the states are kept in plain structs up to `kept`
/// samples, else evaluated again for each column ([`KEPT_SAMPLES`]).
struct SamplesJ<'c> {
    ctx: &'c Ctx,
    traj: &'c HybridTrajectory,
    rate_hz: f64,
    kept: usize,
}

impl Serialize for SamplesJ<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (c, traj, rate_hz) = (self.ctx, self.traj, self.rate_hz);
        let clock = SampleClock::new(traj.end_time(), rate_hz);
        let n = clock.len();
        let rows = if n <= self.kept {
            Rows::Kept((0..n).map(|i| traj.state(clock.at(i))).collect())
        } else {
            Rows::Evaluated(traj)
        };
        // The first non-finite number in sample order (as the keys would be read).
        for i in 0..n {
            let (t, st) = (clock.at(i), rows.state(&clock, i));
            for (k, (_, key)) in SAMPLE_COLUMNS.iter().enumerate() {
                if column(&t, &st, k).is_some_and(|xs| xs.iter().any(|x| !x.is_finite())) {
                    return Err(c.fail(key));
                }
            }
        }
        let labels = Mode::ALL.map(|m| (m, m.label()));
        let label = |m: Mode| {
            labels
                .iter()
                .find(|l| l.0 == m)
                .map_or("", |l| l.1.as_str())
        };
        let mut m = s.serialize_map(Some(1 + SAMPLE_COLUMNS.len()))?;
        m.serialize_entry("rate_hz", &Num(c, "samples.rate_hz", rate_hz))?;
        for (k, (name, key)) in SAMPLE_COLUMNS.iter().enumerate() {
            match k {
                0 => m.serialize_entry(*name, &Seq(n, |i: usize| Num(c, key, clock.at(i))))?,
                1 => {
                    m.serialize_entry(*name, &Seq(n, |i: usize| label(rows.state(&clock, i).mode)))?
                }
                _ => {
                    let col = Seq(n, |i: usize| {
                        let (t, st) = (clock.at(i), rows.state(&clock, i));
                        let xs = column(&t, &st, k).unwrap();
                        let mut v = [0.0; 4];
                        v[..xs.len()].copy_from_slice(xs);
                        // `yaw` and `thrust` are numbers, the others arrays.
                        if k == 7 || k == 11 {
                            Small(c, key, v, 0)
                        } else {
                            Small(c, key, v, xs.len())
                        }
                    });
                    m.serialize_entry(*name, &col)?
                }
            }
        }
        m.end()
    }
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

/// One output document: the header, then either the trajectory (`found`, with the sample
/// rate) or the empty `cost`/`postures`/`switch_waypoints`.
struct Doc<'c> {
    ctx: &'c Ctx,
    plan: &'c Plan,
    status: &'c str,
    message: &'c str,
    found: Option<(&'c Found, f64)>,
    /// [`KEPT_SAMPLES`] (lowered by tests).
    kept: usize,
}

impl Serialize for Doc<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let (c, plan) = (self.ctx, self.plan);
        let keys = if self.found.is_some() { 15 } else { 10 };
        let mut m = s.serialize_map(Some(keys))?;
        m.serialize_entry("format", &FORMAT_VERSION)?;
        m.serialize_entry("problem", &plan.problem)?;
        m.serialize_entry("status", self.status)?;
        m.serialize_entry("message", self.message)?;
        m.serialize_entry("gravity", &Num(c, "gravity", plan.gravity))?;
        m.serialize_entry("vehicle", &VehicleJ(c, &plan.vehicle))?;
        let Some((found, rate_hz)) = self.found else {
            m.serialize_entry("cost", &())?;
            m.serialize_entry("postures", &[(); 0])?;
            m.serialize_entry("switch_waypoints", &[(); 0])?;
            m.serialize_entry("search", &SearchJ(c, &plan.stats))?;
            return m.end();
        };
        let traj = &found.trajectory;
        m.serialize_entry("cost", &Num(c, "cost", found.translation.cost))?;
        let postures = Seq(found.postures.len(), |i: usize| found.postures[i].symbol());
        m.serialize_entry("postures", &postures)?;
        m.serialize_entry("switch_waypoints", &traj.switch_waypoints)?;
        let segs = &traj.segments;
        m.serialize_entry(
            "segments",
            &Seq(segs.len(), |i: usize| SegmentJ(c, &segs[i])),
        )?;
        m.serialize_entry(
            "charts",
            &Seq(traj.charts.len(), |i: usize| ChartJ(c, &traj.charts[i])),
        )?;
        m.serialize_entry(
            "yaw",
            &Seq(traj.yaw.len(), |i: usize| YawJ(c, &traj.yaw[i])),
        )?;
        m.serialize_entry("search", &SearchJ(c, &plan.stats))?;
        m.serialize_entry("checks", &ChecksJ(c, &found.checks))?;
        // The samples are only computed for an otherwise finite trajectory (the writer
        // stopped at the first non-finite number before).
        let samples = SamplesJ {
            ctx: c,
            traj,
            rate_hz,
            kept: self.kept,
        };
        m.serialize_entry("samples", &samples)?;
        m.end()
    }
}

/// Writes one document with `write` (a serde serialiser); at the first non-finite number the
/// document is replaced as the module doc says. `write` fails only through the document.
fn emit<T, E: std::fmt::Display>(
    plan: &Plan,
    status: &str,
    message: &str,
    found: Option<(&Found, f64)>,
    kept: usize,
    write: &mut dyn FnMut(&Doc) -> Result<T, E>,
) -> T {
    let ctx = Ctx::new();
    let doc = Doc {
        ctx: &ctx,
        plan,
        status,
        message,
        found,
        kept,
    };
    let err = match write(&doc) {
        Ok(t) => return t,
        Err(e) => e,
    };
    let key = ctx.bad.take().unwrap_or_else(|| err.to_string());
    if found.is_some() {
        let msg = format!("non-finite value in `{key}`{}", sep_message(&plan.message));
        return emit(plan, "error", &msg, None, kept, write);
    }
    // Even the header is not finite (a bad vehicle, gravity or timer): write zeros there
    // rather than NaN, with status error.
    let mut fixed = plan.clone();
    fixed.found = None;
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
    emit(&fixed, "error", &msg, None, kept, write)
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

/// The trajectory of a document with its sample rate.
type WithSamples<'a> = Option<(&'a Found, f64)>;

/// Which document a plan gives: (status, trajectory with rate); `Err` for an internal error
/// (status `error` with this message, no trajectory).
fn document_of(plan: &Plan, rate_hz: f64) -> Result<(&'static str, WithSamples<'_>), String> {
    let carries = matches!(plan.status, Status::Optimal | Status::LimitReached);
    let found = match (&plan.found, plan.status) {
        (Some(f), _) if carries => f,
        // "optimal" always carries a trajectory; a plan without one is an internal error.
        (None, Status::Optimal) => {
            return Err(format!(
                "status optimal without a trajectory{}",
                sep_message(&plan.message)
            ));
        }
        _ => return Ok((status_name(plan.status), None)),
    };
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(format!(
            "samples.rate_hz: expected a positive number, got {rate_hz}"
        ));
    }
    let traj = &found.trajectory;
    if traj.segments.is_empty()
        || traj.knots.len() != traj.segments.len() + 1
        || !traj.end_time().is_finite()
    {
        return Err("segments: the trajectory has no valid knots".into());
    }
    Ok((status_name(plan.status), Some((found, rate_hz))))
}

fn render<T, E: std::fmt::Display>(
    plan: &Plan,
    rate_hz: f64,
    kept: usize,
    write: &mut dyn FnMut(&Doc) -> Result<T, E>,
) -> T {
    match document_of(plan, rate_hz) {
        Ok((status, found)) => emit(plan, status, &plan.message, found, kept, write),
        Err(msg) => emit(plan, "error", &msg, None, kept, write),
    }
}

/// The output JSON of a plan as a value, with samples at `rate_hz` (see the module doc for
/// the key sets). Prefer [`trajectory_json_bytes`] for writing: it streams.
///
/// A plan carrying a trajectory is written in full; a non-finite number anywhere (or a rate
/// that is not a positive finite number) turns it into status `error` without trajectory,
/// with a message naming the key.
pub fn trajectory_json(plan: &Plan, rate_hz: f64) -> Value {
    render(plan, rate_hz, KEPT_SAMPLES, &mut |doc| {
        serde_json::to_value(doc)
    })
}

/// [`trajectory_json`] as pretty-printed bytes (two-space indent, no final newline), written
/// by streaming: the samples are evaluated into plain structs and serialised directly, with
/// no JSON tree. The bytes are those of `serde_json::to_vec_pretty(&trajectory_json(..))`.
pub fn trajectory_json_bytes(plan: &Plan, rate_hz: f64) -> Vec<u8> {
    render(plan, rate_hz, KEPT_SAMPLES, &mut |doc| {
        let mut out = Vec::new();
        serde_json::to_writer_pretty(&mut out, doc).map(|()| out)
    })
}

/// The bytes of [`trajectory_json_bytes`] and a final newline, streamed: serialised straight
/// into a writer (no copy of the document in memory). `open` gives a writer positioned at
/// the start of an empty output; it is called again to start over when a non-finite number
/// turns the document into one with status `error` (as the module doc says). The first
/// I/O error stops the writing and is returned.
///
/// Memory does not grow with the number of samples above [`KEPT_SAMPLES`] (1e6): a longer
/// block evaluates its states again for each column instead of keeping them.
pub fn write_trajectory_json<W: std::io::Write>(
    plan: &Plan,
    rate_hz: f64,
    open: &mut dyn FnMut() -> std::io::Result<W>,
) -> std::io::Result<()> {
    write_trajectory_json_keeping(plan, rate_hz, KEPT_SAMPLES, open)
}

/// [`write_trajectory_json`] keeping the states of at most `kept` samples (tests: the two
/// ways of writing give the same bytes, and the second bounded memory).
#[doc(hidden)]
pub fn write_trajectory_json_keeping<W: std::io::Write>(
    plan: &Plan,
    rate_hz: f64,
    kept: usize,
    open: &mut dyn FnMut() -> std::io::Result<W>,
) -> std::io::Result<()> {
    let mut failure: Option<std::io::Error> = None;
    render(plan, rate_hz, kept, &mut |doc| {
        if failure.is_some() {
            return Ok(());
        }
        let result = open().and_then(|mut w| {
            match serde_json::to_writer_pretty(&mut w, doc) {
                Ok(()) => {}
                Err(e) if e.is_io() => return Err(e.into()),
                Err(e) => return Ok(Err(e)),
            }
            w.write_all(b"\n")?;
            w.flush()?;
            Ok(Ok(()))
        });
        match result {
            Ok(serialised) => serialised,
            Err(e) => {
                failure = Some(e);
                Ok(())
            }
        }
    });
    failure.map_or(Ok(()), Err)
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
    read_status(json)?;
    let gravity = as_positive(get(json, "", "gravity")?, "gravity")?;
    let vehicle = read_vehicle(get(json, "", "vehicle")?)?;
    let (segments, knots) = read_segments(json)?;
    let end = *knots.last().unwrap();
    let switch_waypoints = read_switch_waypoints(json, &segments)?;
    let charts = read_charts(json, end)?;
    let yaw = read_yaw(json, &charts, end)?;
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

/// `format` and `status`: a version-1 file carrying a trajectory.
fn read_status(json: &Value) -> Result<(), String> {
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
    Ok(())
}

/// A segment's start, duration, posture and coefficients.
type SegmentParts = (f64, f64, Posture, [[f64; NCOEF]; 3]);

/// One segment object at `p`.
fn read_segment(s: &Value, p: &str) -> Result<SegmentParts, String> {
    if !s.is_object() {
        return Err(format!("{p}: expected an object, found {}", short(s)));
    }
    let start = as_num(get(s, p, "start")?, &format!("{p}.start"))?;
    let duration = as_positive(get(s, p, "duration")?, &format!("{p}.duration"))?;
    let pv = get(s, p, "posture")?;
    let posture = pv
        .as_str()
        .and_then(Posture::from_symbol)
        .ok_or_else(|| format!("{p}.posture: expected \"+\" or \"-\", found {}", short(pv)))?;
    let ck = format!("{p}.coefficients");
    let c = as_array(get(s, p, "coefficients")?, &ck)?;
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
    Ok((start, duration, posture, coeffs))
}

/// `segments`, contiguous from t = 0, and the knots (segment starts and the last end).
fn read_segments(json: &Value) -> Result<(Vec<Segment>, Vec<f64>), String> {
    let segs = as_array(get(json, "", "segments")?, "segments")?;
    if segs.is_empty() {
        return Err("segments: expected at least one segment".into());
    }
    let mut segments = Vec::with_capacity(segs.len());
    let mut knots = Vec::with_capacity(segs.len() + 1);
    for (j, s) in segs.iter().enumerate() {
        let p = format!("segments[{j}]");
        let (start, duration, posture, coeffs) = read_segment(s, &p)?;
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
    Ok((segments, knots))
}

/// `switch_waypoints`: exactly the interior waypoints where the posture changes.
fn read_switch_waypoints(json: &Value, segments: &[Segment]) -> Result<Vec<usize>, String> {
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
    Ok(switch_waypoints)
}

/// `charts`: consecutive intervals covering `[0, end]`.
fn read_charts(json: &Value, end: f64) -> Result<Vec<ChartInterval>, String> {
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
    Ok(charts)
}

/// `yaw`: consecutive pieces covering `[0, end]`, each inside a chart interval of its chart.
fn read_yaw(json: &Value, charts: &[ChartInterval], end: f64) -> Result<Vec<YawPiece>, String> {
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
    Ok(yaw)
}

/// The `cost` of an output file recomputed from its segments (sum of the exact snap costs).
pub fn cost_of(traj: &HybridTrajectory) -> f64 {
    traj.segments.iter().map(Segment::snap_cost).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numerics::poly::sample_times;

    /// The clock gives exactly the instants of `sample_times`, also where `end x rate` is an
    /// integer, just below one, or has a closing instant within 1e-9 of the last.
    #[test]
    fn sample_clock_is_sample_times_by_index() {
        let mut seed = 11u64;
        let mut cases = vec![
            (1.0, 100.0),
            (0.3, 10.0),
            (20.0, 100.0),
            (7.000000000001, 1.0),
            (6.999999999999, 1.0),
            (1e-12, 1.0),
            (2.5, 0.4),
            (3.0, 100000.0),
        ];
        for _ in 0..300 {
            let end = 50.0 * crate::test_util::uniform(&mut seed);
            let rate = 0.1 + 500.0 * crate::test_util::uniform(&mut seed);
            cases.push((end, rate));
            // An end on the rate's grid, and one a rounding error away.
            let k = (end * rate).floor();
            cases.push((k / rate, rate));
            cases.push((k / rate * (1.0 + 1e-15), rate));
        }
        for (end, rate) in cases {
            let list = sample_times(end, rate);
            let clock = SampleClock::new(end, rate);
            let by_index: Vec<f64> = (0..clock.len()).map(|i| clock.at(i)).collect();
            assert_eq!(by_index, list, "end {end} rate {rate}");
        }
    }

    /// A writer into a shared buffer.
    #[derive(Clone, Default)]
    struct Shared(std::rc::Rc<RefCell<Vec<u8>>>);

    impl std::io::Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.borrow_mut().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// Writing the samples with the states kept and with them evaluated again for every
    /// column gives the same bytes (and `trajectory_json_bytes` with its final newline), on
    /// every shipped problem with a trajectory.
    #[test]
    fn evaluated_samples_give_the_bytes_of_kept_ones() {
        let mut compared = 0;
        for (name, problem) in crate::test_util::shipped_problems() {
            let plan = crate::plan(&problem, &crate::PlanOptions::default()).unwrap();
            if plan.found.is_none() {
                continue;
            }
            let write = |kept: usize| {
                let out = Shared::default();
                write_trajectory_json_keeping(&plan, 50.0, kept, &mut || {
                    out.0.borrow_mut().clear();
                    Ok(out.clone())
                })
                .unwrap();
                out.0.take()
            };
            let evaluated = write(0);
            assert_eq!(evaluated, write(usize::MAX), "{name}");
            let mut bytes = trajectory_json_bytes(&plan, 50.0);
            bytes.push(b'\n');
            assert_eq!(evaluated, bytes, "{name}");
            compared += 1;
        }
        assert!(compared >= 8, "{compared} problems with a trajectory");
    }
}
