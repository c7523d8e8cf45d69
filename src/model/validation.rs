//! The semantic rules of a [`Problem`], its defaults, and its resource budgets.
//!
//! These are the domain rules of the problem format (docs/problem-format.md), shared by
//! problems built in code ([`Problem::validate`]) and problems read from a file
//! ([`crate::files::problem_toml`] converts the file into a [`Problem`], then calls
//! [`validate`]). Keys in the errors are the file's key paths (`corridor[0].min`,
//! `window[1].half_angle_deg`); lines are not known here (`None`): the TOML reader adds them.
//!
//! The budgets bound every allocation proportional to a number the user writes (samples,
//! waypoints, the trajectory's duration, worker threads, the output rate): an input asking
//! for more gets an [`InputError`] before anything is allocated, instead of an abort.

use crate::flatness::checks::CHECK_RATE_HZ;
use crate::model::error::InputError;
use crate::model::problem::{AttitudeWhen, Modes, Problem, Timing, Vehicle};

/// Default `gravity`, m/s^2.
pub const DEFAULT_GRAVITY: f64 = 9.81;

/// Default `modes.chart_hysteresis` (alpha of eqs. 13-14).
pub const DEFAULT_CHART_HYSTERESIS: f64 = 0.5;

/// Largest `samples` of one constraint.
pub(crate) const MAX_SAMPLES: usize = 10_000;

/// Largest number of sample instants of all constraints together (corridor samples count
/// once per listed segment, window samples twice): each is a row block of the conic program
/// (1e6 inactive corridor samples: 1.0 s and 190 MB on exp1-sized problems).
pub(crate) const MAX_TOTAL_SAMPLES: usize = 1_000_000;

/// Largest number of cone instants (attitude and window samples) of all constraints together:
/// each is a second-order cone of every node program (4,000 take 1.5 s and 15,000 take 8.8 s
/// for one fixed-posture solve of exp3-window, release build).
pub(crate) const MAX_CONE_SAMPLES: usize = 10_000;

/// Largest number of waypoints.
pub(crate) const MAX_WAYPOINTS: usize = 100_000;

/// Largest number of instants of the 1 kHz flyability grid: a trajectory of at most
/// 100,000 s (27.8 h). The grid is a work budget, not a memory one: the checks visit it
/// segment by segment without storing it (`flatness::checks`).
pub(crate) const MAX_GRID_INSTANTS: f64 = 1e8;

/// Largest number of rows of the output's `samples` block (duration x rate_hz + 1) when
/// the JSON is streamed into a file (`solve --output`): memory does not grow with the
/// samples past 1e6 (`files::trajectory_json::KEPT_SAMPLES`), so this bounds the file
/// (about 1.4 kB a sample, 14 GB) and the time to write it. 1e7 is the grid budget's
/// longest trajectory, [`MAX_GRID_INSTANTS`] / 1 kHz = 1e5 s, at the default 100 Hz.
pub(crate) const MAX_OUTPUT_SAMPLES: f64 = 1e7;

/// The same for a JSON held in memory before it is written (`solve` to stdout, `batch`):
/// about 1.4 kB a sample, 1.4 GB at the limit.
pub(crate) const MAX_BUFFERED_OUTPUT_SAMPLES: f64 = 1e6;

/// Largest number of worker threads of a search.
pub const MAX_THREADS: usize = 256;

/// Checks every semantic rule of the problem format and the resource budgets, in the order
/// of the file's tables (the first broken rule is reported).
pub(crate) fn validate(problem: &Problem, file: &str) -> Result<(), InputError> {
    positive(file, "gravity", problem.gravity)?;
    vehicle_rules(file, &problem.vehicle)?;
    waypoint_rules(file, problem)?;
    let time = timing_rules(file, problem)?;
    modes_rules(file, problem)?;
    attitude_rules(file, problem, &time)?;
    corridor_rules(file, problem)?;
    window_rules(file, problem, &time)?;
    bench_rules(file, problem)?;
    sample_budget(file, problem)
}

/// The knot instants, the end and the tolerance on instants of a valid timing.
struct TimeFrame {
    knots: Vec<f64>,
    end: f64,
    /// Instants may exceed [0, end] by rounding of the knot sums only.
    tol: f64,
}

fn vehicle_rules(file: &str, v: &Vehicle) -> Result<(), InputError> {
    positive(file, "vehicle.mass", v.mass)?;
    for (i, x) in v.inertia.iter().enumerate() {
        positive(file, &format!("vehicle.inertia[{i}]"), *x)?;
    }
    positive(file, "vehicle.arm_length", v.arm_length)?;
    positive(file, "vehicle.k_f", v.k_f)?;
    positive(file, "vehicle.k_m", v.k_m)?;
    positive(file, "vehicle.max_rotor_speed", v.max_rotor_speed)
}

fn waypoint_rules(file: &str, problem: &Problem) -> Result<(), InputError> {
    let k = problem.waypoints.len();
    if k < 2 {
        return Err(InputError::new(
            file,
            "waypoints",
            format!("at least 2 waypoints ([[waypoints]] tables), found {k}"),
        ));
    }
    waypoint_budget(file, k)?;
    for (i, w) in problem.waypoints.iter().enumerate() {
        finite_vec(file, &format!("waypoints[{i}].position"), &w.position)?;
        for (name, d) in [
            ("velocity", &w.velocity),
            ("acceleration", &w.acceleration),
            ("jerk", &w.jerk),
        ] {
            if let Some(d) = d {
                finite_vec(file, &format!("waypoints[{i}].{name}"), d)?;
            }
        }
        if let Some(y) = w.yaw {
            finite(file, &format!("waypoints[{i}].yaw"), y)?;
        }
    }
    Ok(())
}

/// At most [`MAX_WAYPOINTS`] waypoints (checked by the reader before converting them).
pub(crate) fn waypoint_budget(file: &str, count: usize) -> Result<(), InputError> {
    if count > MAX_WAYPOINTS {
        return Err(InputError::new(
            file,
            "waypoints",
            format!("at most {MAX_WAYPOINTS} waypoints (a documented limit), found {count}"),
        ));
    }
    Ok(())
}

fn timing_rules(file: &str, problem: &Problem) -> Result<TimeFrame, InputError> {
    let k = problem.waypoints.len();
    let segments = k - 1;
    match &problem.timing {
        Timing::NominalSpeed(speed) => {
            positive(file, "timing.nominal_speed", *speed)?;
            for (j, w) in problem.waypoints.windows(2).enumerate() {
                if w[0].position == w[1].position {
                    return Err(InputError::new(
                        file,
                        &format!("waypoints[{}].position", j + 1),
                        format!(
                            "a position different from waypoints[{j}] (segment {j} has zero length, \
                             which timing.nominal_speed cannot time; use timing.durations), found {}",
                            show_vec(&w[1].position)
                        ),
                    ));
                }
            }
        }
        Timing::Durations(d) => {
            if d.len() != segments {
                return Err(InputError::new(
                    file,
                    "timing.durations",
                    format!(
                        "one duration per segment ({segments} for {k} waypoints), found {}",
                        d.len()
                    ),
                ));
            }
            for (j, x) in d.iter().enumerate() {
                positive(file, &format!("timing.durations[{j}]"), *x)?;
            }
        }
    }
    let durations = problem.durations();
    for (j, t) in durations.iter().enumerate() {
        if !(t.is_finite() && *t > 0.0) {
            return Err(InputError::new(
                file,
                "timing",
                format!(
                    "a finite, positive duration for every segment; segment {j} gets {} s",
                    show_num(*t)
                ),
            ));
        }
    }
    let end = durations.iter().sum::<f64>();
    if !end.is_finite() {
        return Err(InputError::new(
            file,
            "timing",
            format!("a finite total duration, found {} s", show_num(end)),
        ));
    }
    grid_budget(file, end)?;
    Ok(TimeFrame {
        knots: problem.knot_times(),
        end,
        tol: crate::numerics::time_tolerance(end),
    })
}

/// The flyability grid of a trajectory lasting `end` s fits [`MAX_GRID_INSTANTS`].
fn grid_budget(file: &str, end: f64) -> Result<(), InputError> {
    let instants = (end * CHECK_RATE_HZ).floor() + 1.0;
    if instants > MAX_GRID_INSTANTS {
        return Err(InputError::new(
            file,
            "timing",
            format!(
                "a trajectory of at most {} s: it lasts {} s, and its {} kHz flyability grid \
                 would need {} instants (limit {})",
                show_num(MAX_GRID_INSTANTS / CHECK_RATE_HZ),
                show_short(end),
                CHECK_RATE_HZ / 1000.0,
                show_short(instants),
                show_short(MAX_GRID_INSTANTS)
            ),
        ));
    }
    Ok(())
}

/// The output `samples` block of a trajectory lasting `end` s at `rate_hz` fits
/// `MAX_BUFFERED_OUTPUT_SAMPLES` (1e6), for a JSON held in memory before it is written.
/// `file` and `key` name where the rate comes from (e.g. `"<command line>"`, `"--rate"`).
pub fn output_budget(file: &str, key: &str, end: f64, rate_hz: f64) -> Result<(), InputError> {
    let held = " for a JSON held in memory (stdout, batch; `solve --output FILE` streams up \
                to 1e7)";
    samples_within(file, key, end, rate_hz, MAX_BUFFERED_OUTPUT_SAMPLES, held)
}

/// [`output_budget`] for a JSON streamed into a file: `MAX_OUTPUT_SAMPLES` (1e7).
pub fn streamed_output_budget(
    file: &str,
    key: &str,
    end: f64,
    rate_hz: f64,
) -> Result<(), InputError> {
    samples_within(file, key, end, rate_hz, MAX_OUTPUT_SAMPLES, "")
}

fn samples_within(
    file: &str,
    key: &str,
    end: f64,
    rate_hz: f64,
    limit: f64,
    held: &str,
) -> Result<(), InputError> {
    let rows = (end * rate_hz).floor() + 1.0;
    if rows.is_nan() || rows > limit {
        return Err(InputError::new(
            file,
            key,
            format!(
                "at most {} output samples (duration x rate + 1){held}: the trajectory lasts \
                 {} s, which at {} Hz gives {} samples; lower the rate",
                show_short(limit),
                show_short(end),
                show_num(rate_hz),
                show_short(rows)
            ),
        ));
    }
    Ok(())
}

/// At most [`MAX_THREADS`] worker threads (0 means the default pool).
pub fn thread_budget(file: &str, key: &str, threads: usize) -> Result<(), InputError> {
    if threads > MAX_THREADS {
        return Err(InputError::new(
            file,
            key,
            format!("at most {MAX_THREADS} worker threads (0: one per core), found {threads}"),
        ));
    }
    Ok(())
}

fn modes_rules(file: &str, problem: &Problem) -> Result<(), InputError> {
    let k = problem.waypoints.len();
    if let Modes::Fixed(p) = &problem.modes
        && p.len() != k - 1
    {
        return Err(InputError::new(
            file,
            "modes.postures",
            format!(
                "one posture per segment ({} for {k} waypoints), found {}",
                k - 1,
                p.len()
            ),
        ));
    }
    let alpha = problem.chart_hysteresis;
    if !(alpha > 0.0 && alpha < 1.0) {
        return Err(InputError::new(
            file,
            "modes.chart_hysteresis",
            format!("a number in (0, 1), found {}", show_num(alpha)),
        ));
    }
    Ok(())
}

fn attitude_rules(file: &str, problem: &Problem, time: &TimeFrame) -> Result<(), InputError> {
    let k = problem.waypoints.len();
    for (i, a) in problem.attitude.iter().enumerate() {
        let key = format!("attitude[{i}]");
        unit_axis(file, &format!("{key}.axis"), &a.axis)?;
        half_angle(file, &format!("{key}.half_angle_deg"), a.half_angle)?;
        match &a.when {
            AttitudeWhen::Waypoint(w) => {
                if *w >= k {
                    return Err(InputError::new(
                        file,
                        &format!("{key}.waypoint"),
                        format!("a waypoint index in 0..={}, found {w}", k - 1),
                    ));
                }
            }
            AttitudeWhen::Interval { t0, t1, samples } => {
                let tk = format!("{key}.time");
                finite(file, &tk, *t0)?;
                finite(file, &tk, *t1)?;
                let shown = format!("[{}, {}]", show_num(*t0), show_num(*t1));
                if t0 > t1 {
                    return Err(InputError::new(
                        file,
                        &tk,
                        format!("[t0, t1] with t0 <= t1, found {shown}"),
                    ));
                }
                if *t0 < -time.tol || *t1 > time.end + time.tol {
                    return Err(InputError::new(
                        file,
                        &tk,
                        format!(
                            "an interval inside [0, {}] (the trajectory's duration, s), found {shown}",
                            show_num(time.end)
                        ),
                    ));
                }
                sample_count(file, &format!("{key}.samples"), *samples, 2)?;
            }
        }
    }
    Ok(())
}

fn corridor_rules(file: &str, problem: &Problem) -> Result<(), InputError> {
    let k = problem.waypoints.len();
    let segments = k - 1;
    for (i, c) in problem.corridors.iter().enumerate() {
        let key = format!("corridor[{i}]");
        if c.segments.is_empty() {
            return Err(InputError::new(
                file,
                &format!("{key}.segments"),
                "a non-empty list of segment indices, found []",
            ));
        }
        for (n, s) in c.segments.iter().enumerate() {
            if *s >= segments {
                return Err(InputError::new(
                    file,
                    &format!("{key}.segments[{n}]"),
                    format!(
                        "a segment index in 0..={} ({k} waypoints), found {s}",
                        segments - 1
                    ),
                ));
            }
        }
        finite_vec(file, &format!("{key}.min"), &c.min)?;
        finite_vec(file, &format!("{key}.max"), &c.max)?;
        for ax in 0..3 {
            if c.min[ax] > c.max[ax] {
                return Err(InputError::new(
                    file,
                    &format!("{key}.max"),
                    format!(
                        "min <= max on every axis, found min[{ax}] = {} > max[{ax}] = {}",
                        show_num(c.min[ax]),
                        show_num(c.max[ax])
                    ),
                ));
            }
        }
        sample_count(file, &format!("{key}.samples"), c.samples, 2)?;
    }
    Ok(())
}

fn window_rules(file: &str, problem: &Problem, time: &TimeFrame) -> Result<(), InputError> {
    let k = problem.waypoints.len();
    for (i, w) in problem.windows.iter().enumerate() {
        let key = format!("window[{i}]");
        if w.waypoint == 0 || w.waypoint + 1 >= k {
            let range = if k > 2 {
                format!("in 1..={}", k - 2)
            } else {
                format!("(there is none with {k} waypoints)")
            };
            return Err(InputError::new(
                file,
                &format!("{key}.waypoint"),
                format!("an interior waypoint index {range}, found {}", w.waypoint),
            ));
        }
        unit_axis(file, &format!("{key}.narrow_axis"), &w.narrow_axis)?;
        half_angle(file, &format!("{key}.half_angle_deg"), w.half_angle)?;
        non_negative(file, &format!("{key}.before"), w.before)?;
        non_negative(file, &format!("{key}.after"), w.after)?;
        let tw = time.knots[w.waypoint];
        let (tws, end) = (show_num(tw), show_num(time.end));
        if tw - w.before < -time.tol {
            return Err(InputError::new(
                file,
                &format!("{key}.before"),
                format!(
                    "t_w - before >= 0 (the window's waypoint is passed at t_w = {tws} s), found before = {}",
                    show_num(w.before)
                ),
            ));
        }
        if tw + w.after > time.end + time.tol {
            return Err(InputError::new(
                file,
                &format!("{key}.after"),
                format!(
                    "t_w + after <= {end} s (the end; the window's waypoint is passed at t_w = {tws} s), found after = {}",
                    show_num(w.after)
                ),
            ));
        }
        sample_count(file, &format!("{key}.samples"), w.samples, 1)?;
    }
    Ok(())
}

fn bench_rules(file: &str, problem: &Problem) -> Result<(), InputError> {
    let k = problem.waypoints.len();
    for (i, s) in problem.bench.sequences.iter().enumerate() {
        if s.len() != k - 1 {
            return Err(InputError::new(
                file,
                &format!("bench.sequences[{i}]"),
                format!(
                    "one posture per segment ({} for {k} waypoints), found {}",
                    k - 1,
                    s.len()
                ),
            ));
        }
    }
    Ok(())
}

/// All constraints together have at most [`MAX_TOTAL_SAMPLES`] sample instants, of which at
/// most [`MAX_CONE_SAMPLES`] are cone instants (attitude and window).
fn sample_budget(file: &str, problem: &Problem) -> Result<(), InputError> {
    let cones = problem
        .attitude
        .iter()
        .enumerate()
        .map(|(i, a)| match a.when {
            AttitudeWhen::Waypoint(_) => (format!("attitude[{i}]"), 1),
            AttitudeWhen::Interval { samples, .. } => (format!("attitude[{i}].samples"), samples),
        })
        .chain(
            problem
                .windows
                .iter()
                .enumerate()
                .map(|(i, w)| (format!("window[{i}].samples"), w.samples.saturating_mul(2))),
        );
    let what = "cone instants (attitude samples, or 1 at a waypoint; window samples twice)";
    budget(file, cones.clone(), MAX_CONE_SAMPLES, what)?;
    let boxes = problem.corridors.iter().enumerate().map(|(i, c)| {
        let n = c.samples.saturating_mul(c.segments.len());
        (format!("corridor[{i}].samples"), n)
    });
    let what = "sample instants over all constraints (corridor samples count once per listed \
                segment, window samples twice)";
    budget(file, cones.chain(boxes), MAX_TOTAL_SAMPLES, what)
}

/// The running sum of `parts` stays within `limit`; else the error names the part crossing it.
fn budget(
    file: &str,
    parts: impl Iterator<Item = (String, usize)>,
    limit: usize,
    what: &str,
) -> Result<(), InputError> {
    let mut total = 0usize;
    for (key, n) in parts {
        total = total.saturating_add(n);
        if total > limit {
            return Err(InputError::new(
                file,
                &key,
                format!(
                    "at most {limit} {what}; this constraint brings the total to {total} or more"
                ),
            ));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Rule helpers (also used by the TOML reader for the values it converts).

pub(crate) fn finite(file: &str, key: &str, x: f64) -> Result<(), InputError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(InputError::new(
            file,
            key,
            format!("a finite number, found {}", show_num(x)),
        ))
    }
}

pub(crate) fn positive(file: &str, key: &str, x: f64) -> Result<(), InputError> {
    finite(file, key, x)?;
    if x > 0.0 {
        Ok(())
    } else {
        Err(InputError::new(
            file,
            key,
            format!("a number > 0, found {}", show_num(x)),
        ))
    }
}

fn non_negative(file: &str, key: &str, x: f64) -> Result<(), InputError> {
    finite(file, key, x)?;
    if x >= 0.0 {
        Ok(())
    } else {
        Err(InputError::new(
            file,
            key,
            format!("a number >= 0, found {}", show_num(x)),
        ))
    }
}

pub(crate) fn finite_vec(file: &str, key: &str, v: &[f64; 3]) -> Result<(), InputError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(InputError::new(
            file,
            key,
            format!("finite numbers, found {}", show_vec(v)),
        ))
    }
}

fn unit_axis(file: &str, key: &str, v: &[f64; 3]) -> Result<(), InputError> {
    finite_vec(file, key, v)?;
    let n = crate::numerics::vec3::norm(v);
    if (n - 1.0).abs() <= 1e-9 {
        Ok(())
    } else {
        Err(InputError::new(
            file,
            key,
            format!(
                "a unit vector, found {} (norm {})",
                show_vec(v),
                show_num(n)
            ),
        ))
    }
}

fn half_angle(file: &str, key: &str, rad: f64) -> Result<(), InputError> {
    finite(file, key, rad)?;
    if rad > 0.0 && rad <= std::f64::consts::FRAC_PI_2 * (1.0 + 1e-12) {
        Ok(())
    } else {
        Err(InputError::new(
            file,
            key,
            format!(
                "an angle in (0, 90] degrees, found {} degrees",
                show_num(rad.to_degrees())
            ),
        ))
    }
}

fn sample_count(file: &str, key: &str, n: usize, at_least: usize) -> Result<(), InputError> {
    if n < at_least {
        Err(InputError::new(
            file,
            key,
            format!("an integer >= {at_least}, found {n}"),
        ))
    } else if n > MAX_SAMPLES {
        Err(InputError::new(
            file,
            key,
            format!("an integer <= {MAX_SAMPLES}, found {n}"),
        ))
    } else {
        Ok(())
    }
}

/// A number as messages show it: plain when of ordinary size, in exponent form when huge or
/// tiny (`1e300`, not a 301-digit number; `5e-324`, not 0.000...).
pub(crate) fn show_num(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && x != 0.0 && !(1e-5..1e15).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// A count or duration shown with 2 significant digits in exponent form when large
/// (`2.1e12`), plainly otherwise.
fn show_short(x: f64) -> String {
    if x.abs() >= 1e6 {
        let s = format!("{x:.1e}");
        s.replace(".0e", "e")
    } else {
        show_num((x * 100.0).round() / 100.0)
    }
}

/// A vector as messages show it.
pub(crate) fn show_vec(v: &[f64; 3]) -> String {
    format!(
        "[{}, {}, {}]",
        show_num(v[0]),
        show_num(v[1]),
        show_num(v[2])
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::problem::Waypoint;

    #[test]
    fn numbers_are_shown_in_exponent_form_when_huge_or_tiny() {
        assert_eq!(show_num(1e300), "1e300");
        assert_eq!(show_num(5e-324), "5e-324");
        assert_eq!(show_num(-1.5), "-1.5");
        assert_eq!(show_num(0.0), "0");
        assert_eq!(show_num(f64::NAN), "NaN");
        assert_eq!(show_num(123456.0), "123456");
        assert_eq!(show_short(2.1e12), "2.1e12");
        assert_eq!(show_short(1e7), "1e7");
    }

    #[test]
    fn a_long_trajectory_is_refused_before_its_grid_is_built() {
        let far = Waypoint::at([4294967296.0, 0.0, 0.0]);
        let p = Problem::new(
            "far",
            vec![Waypoint::at([0.0; 3]), far],
            Timing::NominalSpeed(2.0),
        );
        let e = p.validate("<memory>").unwrap_err();
        assert_eq!(e.key, "timing");
        assert!(e.expected.contains("2.1e9 s"), "{e}");
        assert!(e.expected.contains("2.1e12 instants (limit 1e8)"), "{e}");
        // just inside the budget: accepted (100,000 s at 1 kHz = 1e8 + 1 instants is over)
        let mut p = p;
        p.timing = Timing::Durations(vec![99_999.0]);
        assert_eq!(p.validate("<memory>"), Ok(()));
        p.timing = Timing::Durations(vec![100_000.0]);
        assert_eq!(p.validate("<memory>").unwrap_err().key, "timing");
    }

    #[test]
    fn waypoint_and_cone_budgets() {
        assert!(waypoint_budget("f", MAX_WAYPOINTS).is_ok());
        let e = waypoint_budget("f", MAX_WAYPOINTS + 1).unwrap_err();
        assert_eq!(e.key, "waypoints");
        // a problem built in code with one waypoint too many is refused by validate too
        let wps = (0..=MAX_WAYPOINTS)
            .map(|i| Waypoint::at([i as f64 * 1e-3, 0.0, 0.0]))
            .collect();
        let p = Problem::new("many", wps, Timing::NominalSpeed(1.0));
        assert_eq!(p.validate("<memory>").unwrap_err().key, "waypoints");
        // cone instants: 2 x 5000 window samples fit, one more attitude instant does not
        let wps = (0..3).map(|i| Waypoint::at([i as f64, 0.0, 0.0])).collect();
        let mut p = Problem::new("cones", wps, Timing::NominalSpeed(1.0));
        p.windows.push(crate::model::problem::Window {
            waypoint: 1,
            narrow_axis: [1.0, 0.0, 0.0],
            half_angle: 0.2,
            before: 0.5,
            after: 0.5,
            samples: MAX_CONE_SAMPLES / 2,
        });
        assert_eq!(p.validate("<memory>"), Ok(()));
        p.attitude.push(crate::model::problem::AttitudeConstraint {
            axis: [0.0, 0.0, 1.0],
            half_angle: 1.0,
            when: AttitudeWhen::Waypoint(0),
        });
        let e = p.validate("<memory>").unwrap_err();
        assert_eq!(e.key, "window[0].samples", "{e}");
        assert!(e.expected.contains("at most 10000 cone instants"), "{e}");
    }

    #[test]
    fn output_and_thread_budgets() {
        assert!(output_budget("f", "--rate", 10.0, 100.0).is_ok());
        let e = output_budget("f", "--rate", 100.0, 100_000.0).unwrap_err();
        assert_eq!(e.key, "--rate");
        assert!(e.expected.contains("1e7 samples"), "{e}");
        assert!(output_budget("f", "--rate", 9_999.0, 100.0).is_ok());
        // Held in memory: 1e6 samples; streamed: 1e7 (the edges exactly).
        assert!(output_budget("f", "--rate", 9_999.99, 100.0).is_ok());
        let e = output_budget("f", "--rate", 10_000.0, 100.0).unwrap_err();
        assert!(e.expected.starts_with("at most 1e6 output samples"), "{e}");
        assert!(e.expected.contains("streams up to 1e7"), "{e}");
        assert!(streamed_output_budget("f", "--rate", 10_000.0, 100.0).is_ok());
        assert!(streamed_output_budget("f", "--rate", 99_999.99, 100.0).is_ok());
        let e = streamed_output_budget("f", "--rate", 100_000.0, 100.0).unwrap_err();
        assert!(
            e.expected.starts_with("at most 1e7 output samples ("),
            "{e}"
        );
        assert!(e.expected.contains("gives 1e7 samples"), "{e}");
        assert!(thread_budget("f", "--threads", MAX_THREADS).is_ok());
        let e = thread_budget("f", "--threads", 1_000_000).unwrap_err();
        assert!(e.expected.contains("found 1000000"), "{e}");
    }
}
