//! Problem file format, version 1 (TOML): parsing and semantic validation.
//!
//! Reading a file goes in four steps, each of which can only fail with an [`InputError`]:
//!
//! 1. TOML syntax: the text is parsed into a spanned document (`toml::de::DeTable`);
//! 2. layout: the document is deserialised with serde into private `Raw*` structs that mirror
//!    the file (`deny_unknown_fields`, so unknown keys and wrong TOML types are caught here,
//!    with the span of the offending key or value);
//! 3. conversion into a [`Problem`] (presets, defaults, degrees to radians, axes normalised,
//!    the either/or rules of `[timing]`, `[modes]` and `[[attitude]]`);
//! 4. [`validate`]: the semantic rules, shared with problems built in code.
//!
//! Errors of steps 3 and 4 carry a key path such as `waypoints[2].velocity`; the line is then
//! found by looking that path up in the spanned document ([`line_of_key`]), so every error of
//! a file names the file, the key, the line and what was expected.

use crate::model::error::InputError;
use crate::model::mode::Posture;
use crate::model::problem::{
    AttitudeConstraint, AttitudeWhen, BenchSpec, Corridor, Modes, Problem, SearchMethod,
    SequenceRules, Timing, Vehicle, Waypoint, Window,
};
use serde::Deserialize;
use std::ops::Range;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// The only version of the format this crate reads.
pub const FORMAT_VERSION: i64 = 1;

/// Largest `samples` accepted for one constraint (a guard against inputs that would exhaust
/// memory in the conic program; not part of the spec, see docs/problem-format.md).
pub const MAX_SAMPLES: usize = 10_000;

/// Default gravity, m/s^2.
pub const DEFAULT_GRAVITY: f64 = 9.81;

/// Default `chart_hysteresis` (alpha of eqs. 13-14).
pub const DEFAULT_CHART_HYSTERESIS: f64 = 0.5;

// ---------------------------------------------------------------------------------------------
// The file's layout, as serde sees it.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProblem {
    format: Option<i64>,
    name: Option<String>,
    description: Option<String>,
    gravity: Option<f64>,
    vehicle: Option<RawVehicle>,
    timing: Option<RawTiming>,
    #[serde(default)]
    waypoints: Vec<RawWaypoint>,
    modes: Option<RawModes>,
    #[serde(default)]
    attitude: Vec<RawAttitude>,
    #[serde(default)]
    corridor: Vec<RawCorridor>,
    #[serde(default)]
    window: Vec<RawWindow>,
    bench: Option<RawBench>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVehicle {
    preset: Option<String>,
    mass: Option<f64>,
    inertia: Option<Vec<f64>>,
    arm_length: Option<f64>,
    k_f: Option<f64>,
    k_m: Option<f64>,
    max_rotor_speed: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTiming {
    nominal_speed: Option<f64>,
    durations: Option<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWaypoint {
    position: Option<Vec<f64>>,
    velocity: Option<Vec<f64>>,
    acceleration: Option<Vec<f64>>,
    jerk: Option<Vec<f64>>,
    yaw: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawModes {
    postures: Option<Vec<Posture>>,
    search: Option<String>,
    start: Option<Posture>,
    end: Option<Posture>,
    max_switches: Option<usize>,
    chart_hysteresis: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAttitude {
    axis: Option<Vec<f64>>,
    half_angle_deg: Option<f64>,
    waypoint: Option<usize>,
    time: Option<Vec<f64>>,
    samples: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCorridor {
    segments: Option<Vec<usize>>,
    min: Option<Vec<f64>>,
    max: Option<Vec<f64>>,
    samples: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWindow {
    waypoint: Option<usize>,
    narrow_axis: Option<Vec<f64>>,
    half_angle_deg: Option<f64>,
    before: Option<f64>,
    after: Option<f64>,
    samples: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBench {
    #[serde(default)]
    sequences: Vec<Vec<Posture>>,
}

// ---------------------------------------------------------------------------------------------
// Public entry points.

/// Parses and validates a problem file's text. `file` is the path used in messages; the name
/// defaults to its stem.
pub fn parse_problem(text: &str, file: &str) -> Result<Problem, InputError> {
    // 1. syntax
    let doc = match DeTable::parse(text) {
        Ok(doc) => doc,
        Err(e) => return Err(syntax_error(text, file, &e)),
    };
    // 2. layout (unknown keys, TOML types)
    let raw = match RawProblem::deserialize(toml::de::Deserializer::from(doc.clone())) {
        Ok(raw) => raw,
        Err(e) => return Err(layout_error(text, file, doc.get_ref(), &e)),
    };
    // 3. conversion, 4. semantic rules; lines looked up from the key paths
    let stem = std::path::Path::new(file)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "problem".to_string());
    convert(raw, file, &stem)
        .and_then(|p| validate(&p, file).map(|()| p))
        .map_err(|mut e| {
            if e.line.is_none() {
                e.line = line_of_key(text, doc.get_ref(), &e.key);
            }
            e
        })
}

/// Checks the semantic rules of the format on a problem (built in code or parsed).
///
/// Keys in the errors are the file's key paths (`corridor[0].min`, `window[1].half_angle_deg`);
/// lines are not known here (`None`), [`parse_problem`] adds them.
pub fn validate(problem: &Problem, file: &str) -> Result<(), InputError> {
    let err = |key: &str, expected: String| Err(InputError::new(file, key, expected));

    // gravity and vehicle
    positive(file, "gravity", problem.gravity)?;
    let v = &problem.vehicle;
    positive(file, "vehicle.mass", v.mass)?;
    for (i, x) in v.inertia.iter().enumerate() {
        positive(file, &format!("vehicle.inertia[{i}]"), *x)?;
    }
    positive(file, "vehicle.arm_length", v.arm_length)?;
    positive(file, "vehicle.k_f", v.k_f)?;
    positive(file, "vehicle.k_m", v.k_m)?;
    positive(file, "vehicle.max_rotor_speed", v.max_rotor_speed)?;

    // waypoints
    let k = problem.waypoints.len();
    if k < 2 {
        return err(
            "waypoints",
            format!("at least 2 waypoints ([[waypoints]] tables), found {k}"),
        );
    }
    let segments = k - 1;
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

    // timing
    match &problem.timing {
        Timing::NominalSpeed(speed) => {
            positive(file, "timing.nominal_speed", *speed)?;
            for (j, w) in problem.waypoints.windows(2).enumerate() {
                if w[0].position == w[1].position {
                    return err(
                        &format!("waypoints[{}].position", j + 1),
                        format!(
                            "a position different from waypoints[{j}] (segment {j} has zero length, \
                             which timing.nominal_speed cannot time; use timing.durations), found {}",
                            show_vec(&w[1].position)
                        ),
                    );
                }
            }
        }
        Timing::Durations(d) => {
            if d.len() != segments {
                return err(
                    "timing.durations",
                    format!(
                        "one duration per segment ({segments} for {k} waypoints), found {}",
                        d.len()
                    ),
                );
            }
            for (j, x) in d.iter().enumerate() {
                positive(file, &format!("timing.durations[{j}]"), *x)?;
            }
        }
    }
    let durations = problem.durations();
    for (j, t) in durations.iter().enumerate() {
        if !(t.is_finite() && *t > 0.0) {
            return err(
                "timing",
                format!("a finite, positive duration for every segment; segment {j} gets {t} s"),
            );
        }
    }
    let end = durations.iter().sum::<f64>();
    if !end.is_finite() {
        return err("timing", format!("a finite total duration, found {end} s"));
    }
    let knots = problem.knot_times();
    // instants may exceed [0, end] by rounding of the knot sums only
    let tol = crate::numerics::time_tolerance(end);

    // modes
    match &problem.modes {
        Modes::Fixed(p) => {
            if p.len() != segments {
                return err(
                    "modes.postures",
                    format!(
                        "one posture per segment ({segments} for {k} waypoints), found {}",
                        p.len()
                    ),
                );
            }
        }
        Modes::Search { .. } => {}
    }
    let alpha = problem.chart_hysteresis;
    if !(alpha > 0.0 && alpha < 1.0) {
        return err(
            "modes.chart_hysteresis",
            format!("a number in (0, 1), found {}", alpha),
        );
    }

    // attitude
    for (i, a) in problem.attitude.iter().enumerate() {
        let key = format!("attitude[{i}]");
        unit_axis(file, &format!("{key}.axis"), &a.axis)?;
        half_angle(file, &format!("{key}.half_angle_deg"), a.half_angle)?;
        match &a.when {
            AttitudeWhen::Waypoint(w) => {
                if *w >= k {
                    return err(
                        &format!("{key}.waypoint"),
                        format!("a waypoint index in 0..={}, found {w}", k - 1),
                    );
                }
            }
            AttitudeWhen::Interval { t0, t1, samples } => {
                let tk = format!("{key}.time");
                finite(file, &tk, *t0)?;
                finite(file, &tk, *t1)?;
                if t0 > t1 {
                    return err(&tk, format!("[t0, t1] with t0 <= t1, found [{t0}, {t1}]"));
                }
                if *t0 < -tol || *t1 > end + tol {
                    return err(
                        &tk,
                        format!(
                            "an interval inside [0, {end}] (the trajectory's duration, s), found [{t0}, {t1}]"
                        ),
                    );
                }
                sample_count(file, &format!("{key}.samples"), *samples, 2)?;
            }
        }
    }

    // corridors
    for (i, c) in problem.corridors.iter().enumerate() {
        let key = format!("corridor[{i}]");
        if c.segments.is_empty() {
            return err(
                &format!("{key}.segments"),
                "a non-empty list of segment indices, found []".into(),
            );
        }
        for (n, s) in c.segments.iter().enumerate() {
            if *s >= segments {
                return err(
                    &format!("{key}.segments[{n}]"),
                    format!(
                        "a segment index in 0..={} ({k} waypoints), found {s}",
                        segments - 1
                    ),
                );
            }
        }
        finite_vec(file, &format!("{key}.min"), &c.min)?;
        finite_vec(file, &format!("{key}.max"), &c.max)?;
        for ax in 0..3 {
            if c.min[ax] > c.max[ax] {
                return err(
                    &format!("{key}.max"),
                    format!(
                        "min <= max on every axis, found min[{ax}] = {} > max[{ax}] = {}",
                        c.min[ax], c.max[ax]
                    ),
                );
            }
        }
        sample_count(file, &format!("{key}.samples"), c.samples, 2)?;
    }

    // windows
    for (i, w) in problem.windows.iter().enumerate() {
        let key = format!("window[{i}]");
        if w.waypoint == 0 || w.waypoint + 1 >= k {
            return err(
                &format!("{key}.waypoint"),
                if k > 2 {
                    format!(
                        "an interior waypoint index in 1..={}, found {}",
                        k - 2,
                        w.waypoint
                    )
                } else {
                    format!(
                        "an interior waypoint index (there is none with {k} waypoints), found {}",
                        w.waypoint
                    )
                },
            );
        }
        unit_axis(file, &format!("{key}.narrow_axis"), &w.narrow_axis)?;
        half_angle(file, &format!("{key}.half_angle_deg"), w.half_angle)?;
        non_negative(file, &format!("{key}.before"), w.before)?;
        non_negative(file, &format!("{key}.after"), w.after)?;
        let tw = knots[w.waypoint];
        if tw - w.before < -tol {
            return err(
                &format!("{key}.before"),
                format!(
                    "t_w - before >= 0 (the window's waypoint is passed at t_w = {tw} s), found before = {}",
                    w.before
                ),
            );
        }
        if tw + w.after > end + tol {
            return err(
                &format!("{key}.after"),
                format!(
                    "t_w + after <= {end} s (the end; the window's waypoint is passed at t_w = {tw} s), found after = {}",
                    w.after
                ),
            );
        }
        sample_count(file, &format!("{key}.samples"), w.samples, 1)?;
    }

    // bench
    for (i, s) in problem.bench.sequences.iter().enumerate() {
        if s.len() != segments {
            return err(
                &format!("bench.sequences[{i}]"),
                format!(
                    "one posture per segment ({segments} for {k} waypoints), found {}",
                    s.len()
                ),
            );
        }
    }
    Ok(())
}

/// 1-based line where the key path `key` (e.g. `waypoints[2].velocity`, `modes.postures[1]`)
/// is written in the document `doc` parsed from `text`. When the full path is absent (a key
/// left to its default), the line of its deepest present parent is given; `None` when not even
/// the first component is present.
pub fn line_of_key(text: &str, doc: &DeTable<'_>, key: &str) -> Option<usize> {
    let mut span: Option<Range<usize>> = None;
    let mut table: Option<&DeTable<'_>> = Some(doc);
    let mut value: Option<&DeValue<'_>> = None;
    for part in key.split('.') {
        let (name, indices) = split_indices(part);
        if !name.is_empty() {
            let Some(t) = table else { break };
            let Some((k, v)) = t.iter().find(|(k, _)| k.get_ref().as_ref() == name) else {
                break;
            };
            span = Some(k.span());
            value = Some(v.get_ref());
        }
        let mut ok = true;
        for idx in indices {
            let item = value.and_then(|v| v.as_array()).and_then(|a| a.get(idx));
            match item {
                Some(item) => {
                    span = Some(item.span());
                    value = Some(item.get_ref());
                }
                None => {
                    ok = false;
                    break;
                }
            }
        }
        if !ok {
            break;
        }
        table = value.and_then(|v| v.as_table());
    }
    span.map(|s| line_at(text, s.start))
}

// ---------------------------------------------------------------------------------------------
// Errors of steps 1 and 2.

fn syntax_error(text: &str, file: &str, e: &toml::de::Error) -> InputError {
    let line = e.span().map(|s| line_at(text, s.start));
    let key = line
        .and_then(|l| key_on_line(text, l))
        .filter(|k| !k.is_empty() && !k.starts_with('.'))
        .unwrap_or_else(|| "(document)".to_string());
    let message = e
        .message()
        .trim()
        .replace(", expected nothing", "")
        .replace('\n', "; ");
    InputError {
        file: file.to_string(),
        key,
        line,
        expected: format!("valid TOML: {message}"),
    }
}

fn layout_error(text: &str, file: &str, doc: &DeTable<'_>, e: &toml::de::Error) -> InputError {
    let message = friendly(e.message());
    let span = e.span();
    let mut key = span
        .as_ref()
        .and_then(|s| path_at(doc, s.start))
        .unwrap_or_default();
    // "missing field `x`": the span is that of the table lacking it
    if let Some(field) = e
        .message()
        .strip_prefix("missing field `")
        .and_then(|m| m.split('`').next())
    {
        key = if key.is_empty() {
            field.to_string()
        } else {
            format!("{key}.{field}")
        };
    }
    if key.is_empty() {
        key = "(document)".to_string();
    }
    let line = span.map(|s| line_at(text, s.start));
    InputError {
        file: file.to_string(),
        key,
        line,
        expected: message,
    }
}

/// Serde's wording with Rust type names replaced by the format's words.
fn friendly(message: &str) -> String {
    let mut m = message.trim().to_string();
    // "expected struct RawModes" -> "expected a table"
    while let Some(i) = m.find("struct Raw") {
        let end = m[i + 7..]
            .find(|c: char| !c.is_ascii_alphanumeric())
            .map_or(m.len(), |e| i + 7 + e);
        m.replace_range(i..end, "a table");
    }
    m.replace(
        "invalid type: map, expected",
        "invalid type: table or date-time, expected",
    )
    .replace("expected f64", "expected a number")
    .replace("expected i64", "expected an integer")
    .replace("expected usize", "expected a non-negative integer")
    .replace("expected a sequence", "expected an array")
    .replace('\n', "; ")
}

/// Key path (`waypoints[1].velocity`) of the innermost key or value whose span holds `pos`.
fn path_at(table: &DeTable<'_>, pos: usize) -> Option<String> {
    for (k, v) in table.iter() {
        if in_span(&k.span(), pos) {
            return Some(k.get_ref().to_string());
        }
        if let Some(rest) = value_path_at(v, pos) {
            return Some(format!("{}{rest}", k.get_ref()));
        }
    }
    None
}

fn value_path_at(v: &Spanned<DeValue<'_>>, pos: usize) -> Option<String> {
    match v.get_ref() {
        DeValue::Table(t) => {
            if let Some(p) = path_at(t, pos) {
                return Some(format!(".{p}"));
            }
        }
        DeValue::Array(a) => {
            for (i, item) in a.iter().enumerate() {
                if let Some(p) = value_path_at(item, pos) {
                    return Some(format!("[{i}]{p}"));
                }
            }
        }
        _ => {}
    }
    in_span(&v.span(), pos).then(String::new)
}

fn in_span(s: &Range<usize>, pos: usize) -> bool {
    (s.start <= pos && pos < s.end) || (s.start == s.end && s.start == pos)
}

/// Best-effort key path written on 1-based line `line` of a text that may not be valid TOML:
/// the last `[table]` / `[[array]]` header before it (array headers counted) plus the key
/// left of `=` on the line.
fn key_on_line(text: &str, line: usize) -> Option<String> {
    let mut prefix = String::new();
    let mut counts: Vec<(String, usize)> = Vec::new();
    for (n, l) in text.lines().enumerate() {
        let l = l.trim();
        let header = if let Some(h) = l.strip_prefix("[[") {
            h.split("]]").next().map(|h| {
                let h = h.trim().to_string();
                let c = match counts.iter_mut().find(|(name, _)| *name == h) {
                    Some((_, c)) => {
                        *c += 1;
                        *c
                    }
                    None => {
                        counts.push((h.clone(), 0));
                        0
                    }
                };
                format!("{h}[{c}]")
            })
        } else if let Some(h) = l.strip_prefix('[') {
            h.split(']').next().map(|h| h.trim().to_string())
        } else {
            None
        };
        if n + 1 == line {
            if let Some(h) = header {
                return Some(h);
            }
            let k = l.split('=').next().unwrap_or("").trim();
            let k_ok = !k.is_empty() && l.contains('=');
            return match (prefix.is_empty(), k_ok) {
                (_, false) if !prefix.is_empty() => Some(prefix),
                (_, false) => None,
                (true, true) => Some(k.to_string()),
                (false, true) => Some(format!("{prefix}.{k}")),
            };
        }
        if let Some(h) = header {
            prefix = h;
        }
    }
    None
}

/// `waypoints[2][1]` -> (`waypoints`, [2, 1]); a malformed index ends the list.
fn split_indices(part: &str) -> (&str, Vec<usize>) {
    let (name, mut rest) = match part.find('[') {
        Some(i) => (&part[..i], &part[i..]),
        None => (part, ""),
    };
    let mut out = Vec::new();
    while let Some(r) = rest.strip_prefix('[') {
        let Some(close) = r.find(']') else { break };
        let Ok(i) = r[..close].parse::<usize>() else {
            break;
        };
        out.push(i);
        rest = &r[close + 1..];
    }
    (name, out)
}

/// 1-based line of byte offset `pos`.
fn line_at(text: &str, pos: usize) -> usize {
    let end = pos.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|b| **b == b'\n')
        .count()
        + 1
}

// ---------------------------------------------------------------------------------------------
// Step 3: conversion.

fn convert(raw: RawProblem, file: &str, stem: &str) -> Result<Problem, InputError> {
    let err = |key: &str, expected: String| InputError::new(file, key, expected);

    match raw.format {
        None => {
            return Err(err(
                "format",
                format!("format = {FORMAT_VERSION} (required), found nothing"),
            ));
        }
        Some(FORMAT_VERSION) => {}
        Some(n) => {
            return Err(err(
                "format",
                format!(
                    "format = {FORMAT_VERSION} (the only version this program reads), found {n}"
                ),
            ));
        }
    }

    let vehicle = match raw.vehicle {
        None => Vehicle::crazyflie2(),
        Some(rv) => {
            let mut v = match rv.preset.as_deref() {
                None | Some("crazyflie2") => Vehicle::crazyflie2(),
                Some(other) => {
                    return Err(err(
                        "vehicle.preset",
                        format!("\"crazyflie2\" (the only preset in version 1), found \"{other}\""),
                    ));
                }
            };
            if let Some(x) = rv.mass {
                v.mass = x;
            }
            if let Some(x) = rv.inertia {
                v.inertia = vec3(file, "vehicle.inertia", &x, "3 numbers [Ixx, Iyy, Izz]")?;
            }
            if let Some(x) = rv.arm_length {
                v.arm_length = x;
            }
            if let Some(x) = rv.k_f {
                v.k_f = x;
            }
            if let Some(x) = rv.k_m {
                v.k_m = x;
            }
            if let Some(x) = rv.max_rotor_speed {
                v.max_rotor_speed = x;
            }
            v
        }
    };

    let timing = match raw.timing {
        None => {
            return Err(err(
                "timing",
                "a [timing] table with exactly one of nominal_speed or durations, found nothing"
                    .into(),
            ));
        }
        Some(RawTiming {
            nominal_speed: Some(v),
            durations: None,
        }) => Timing::NominalSpeed(v),
        Some(RawTiming {
            nominal_speed: None,
            durations: Some(d),
        }) => Timing::Durations(d),
        Some(RawTiming {
            nominal_speed: Some(_),
            durations: Some(_),
        }) => {
            return Err(err(
                "timing.durations",
                "exactly one of timing.nominal_speed or timing.durations, found both".into(),
            ));
        }
        Some(RawTiming {
            nominal_speed: None,
            durations: None,
        }) => {
            return Err(err(
                "timing",
                "exactly one of timing.nominal_speed or timing.durations, found neither".into(),
            ));
        }
    };

    let mut waypoints = Vec::with_capacity(raw.waypoints.len());
    for (i, w) in raw.waypoints.into_iter().enumerate() {
        let key = format!("waypoints[{i}]");
        let Some(position) = w.position else {
            return Err(err(
                &format!("{key}.position"),
                "a position [x, y, z] (required), found nothing".into(),
            ));
        };
        let pos = vec3(
            file,
            &format!("{key}.position"),
            &position,
            "3 numbers [x, y, z]",
        )?;
        let d = |name: &str, v: Option<Vec<f64>>| -> Result<Option<[f64; 3]>, InputError> {
            v.map(|v| vec3(file, &format!("{key}.{name}"), &v, "3 numbers [x, y, z]"))
                .transpose()
        };
        waypoints.push(Waypoint {
            position: pos,
            velocity: d("velocity", w.velocity)?,
            acceleration: d("acceleration", w.acceleration)?,
            jerk: d("jerk", w.jerk)?,
            yaw: w.yaw,
        });
    }

    let (modes, chart_hysteresis) = match raw.modes {
        None => (
            Modes::Search {
                method: SearchMethod::BranchAndBound,
                rules: SequenceRules::default(),
            },
            DEFAULT_CHART_HYSTERESIS,
        ),
        Some(m) => {
            let alpha = m.chart_hysteresis.unwrap_or(DEFAULT_CHART_HYSTERESIS);
            let modes = match m.postures {
                Some(p) => {
                    for (name, given) in [
                        ("search", m.search.is_some()),
                        ("start", m.start.is_some()),
                        ("end", m.end.is_some()),
                        ("max_switches", m.max_switches.is_some()),
                    ] {
                        if given {
                            return Err(err(
                                &format!("modes.{name}"),
                                format!(
                                    "either modes.postures (a fixed sequence) or the search keys \
                                     (search, start, end, max_switches), found modes.postures and modes.{name}"
                                ),
                            ));
                        }
                    }
                    Modes::Fixed(p)
                }
                None => {
                    let method = match m.search.as_deref() {
                        None => SearchMethod::BranchAndBound,
                        Some(s) => SearchMethod::from_name(s).ok_or_else(|| {
                            err(
                                "modes.search",
                                format!("\"branch-and-bound\" or \"exhaustive\", found \"{s}\""),
                            )
                        })?,
                    };
                    Modes::Search {
                        method,
                        rules: SequenceRules {
                            start: m.start,
                            end: m.end,
                            max_switches: m.max_switches,
                        },
                    }
                }
            };
            (modes, alpha)
        }
    };

    let mut attitude = Vec::with_capacity(raw.attitude.len());
    for (i, a) in raw.attitude.into_iter().enumerate() {
        let key = format!("attitude[{i}]");
        let axis = unit_from_file(file, &format!("{key}.axis"), a.axis)?;
        let half_angle =
            degrees_from_file(file, &format!("{key}.half_angle_deg"), a.half_angle_deg)?;
        let when = match (a.waypoint, a.time) {
            (Some(_), Some(_)) => {
                return Err(err(
                    &format!("{key}.time"),
                    "exactly one of waypoint or time, found both".into(),
                ));
            }
            (None, None) => {
                return Err(err(
                    &key,
                    "exactly one of waypoint or time, found neither".into(),
                ));
            }
            (Some(w), None) => {
                if let Some(n) = a.samples {
                    return Err(err(
                        &format!("{key}.samples"),
                        format!(
                            "no samples with waypoint (the constraint holds at that one instant), found samples = {n}"
                        ),
                    ));
                }
                AttitudeWhen::Waypoint(w)
            }
            (None, Some(t)) => {
                if t.len() != 2 {
                    return Err(err(
                        &format!("{key}.time"),
                        format!("2 numbers [t0, t1], found {}", t.len()),
                    ));
                }
                let Some(samples) = a.samples else {
                    return Err(err(
                        &format!("{key}.samples"),
                        "samples (an integer >= 2) together with time, found nothing".into(),
                    ));
                };
                AttitudeWhen::Interval {
                    t0: t[0],
                    t1: t[1],
                    samples,
                }
            }
        };
        attitude.push(AttitudeConstraint {
            axis,
            half_angle,
            when,
        });
    }

    let mut corridors = Vec::with_capacity(raw.corridor.len());
    for (i, c) in raw.corridor.into_iter().enumerate() {
        let key = format!("corridor[{i}]");
        let Some(segments) = c.segments else {
            return Err(err(
                &format!("{key}.segments"),
                "a list of segment indices (required), found nothing".into(),
            ));
        };
        let min = required_vec3(file, &format!("{key}.min"), c.min)?;
        let max = required_vec3(file, &format!("{key}.max"), c.max)?;
        let Some(samples) = c.samples else {
            return Err(err(
                &format!("{key}.samples"),
                "samples (an integer >= 2, required), found nothing".into(),
            ));
        };
        corridors.push(Corridor {
            segments,
            min,
            max,
            samples,
        });
    }

    let mut windows = Vec::with_capacity(raw.window.len());
    for (i, w) in raw.window.into_iter().enumerate() {
        let key = format!("window[{i}]");
        let Some(waypoint) = w.waypoint else {
            return Err(err(
                &format!("{key}.waypoint"),
                "a waypoint index (required), found nothing".into(),
            ));
        };
        let narrow_axis = unit_from_file(file, &format!("{key}.narrow_axis"), w.narrow_axis)?;
        let half_angle =
            degrees_from_file(file, &format!("{key}.half_angle_deg"), w.half_angle_deg)?;
        let Some(before) = w.before else {
            return Err(err(
                &format!("{key}.before"),
                "a duration >= 0 in s (required), found nothing".into(),
            ));
        };
        let Some(after) = w.after else {
            return Err(err(
                &format!("{key}.after"),
                "a duration >= 0 in s (required), found nothing".into(),
            ));
        };
        let Some(samples) = w.samples else {
            return Err(err(
                &format!("{key}.samples"),
                "samples (an integer >= 1, required), found nothing".into(),
            ));
        };
        windows.push(Window {
            waypoint,
            narrow_axis,
            half_angle,
            before,
            after,
            samples,
        });
    }

    let bench = BenchSpec {
        sequences: raw.bench.map(|b| b.sequences).unwrap_or_default(),
    };

    Ok(Problem {
        name: raw.name.unwrap_or_else(|| stem.to_string()),
        description: raw.description.unwrap_or_default(),
        gravity: raw.gravity.unwrap_or(DEFAULT_GRAVITY),
        vehicle,
        timing,
        waypoints,
        modes,
        chart_hysteresis,
        attitude,
        corridors,
        windows,
        bench,
    })
}

fn vec3(file: &str, key: &str, v: &[f64], what: &str) -> Result<[f64; 3], InputError> {
    match v {
        [x, y, z] => Ok([*x, *y, *z]),
        _ => Err(InputError::new(
            file,
            key,
            format!("{what}, found {} numbers", v.len()),
        )),
    }
}

fn required_vec3(file: &str, key: &str, v: Option<Vec<f64>>) -> Result<[f64; 3], InputError> {
    match v {
        Some(v) => vec3(file, key, &v, "3 numbers [x, y, z]"),
        None => Err(InputError::new(
            file,
            key,
            "3 numbers [x, y, z] (required), found nothing",
        )),
    }
}

/// A non-zero, finite axis from the file, normalised.
fn unit_from_file(file: &str, key: &str, v: Option<Vec<f64>>) -> Result<[f64; 3], InputError> {
    let v = required_vec3(file, key, v)?;
    finite_vec(file, key, &v)?;
    // scale first so that tiny and huge vectors normalise without under/overflow
    let scale = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if scale == 0.0 {
        return Err(InputError::new(
            file,
            key,
            "a non-zero vector, found [0, 0, 0]",
        ));
    }
    let s = [v[0] / scale, v[1] / scale, v[2] / scale];
    let n = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    Ok([s[0] / n, s[1] / n, s[2] / n])
}

/// A half angle in degrees from the file, checked in (0, 90] and converted to radians.
fn degrees_from_file(file: &str, key: &str, deg: Option<f64>) -> Result<f64, InputError> {
    let Some(deg) = deg else {
        return Err(InputError::new(
            file,
            key,
            "an angle in (0, 90] degrees (required), found nothing",
        ));
    };
    finite(file, key, deg)?;
    if !(deg > 0.0 && deg <= 90.0) {
        return Err(InputError::new(
            file,
            key,
            format!("an angle in (0, 90] degrees, found {deg}"),
        ));
    }
    Ok((deg.to_radians()).min(std::f64::consts::FRAC_PI_2))
}

// ---------------------------------------------------------------------------------------------
// Step 4 helpers.

fn finite(file: &str, key: &str, x: f64) -> Result<(), InputError> {
    if x.is_finite() {
        Ok(())
    } else {
        Err(InputError::new(
            file,
            key,
            format!("a finite number, found {x}"),
        ))
    }
}

fn positive(file: &str, key: &str, x: f64) -> Result<(), InputError> {
    finite(file, key, x)?;
    if x > 0.0 {
        Ok(())
    } else {
        Err(InputError::new(
            file,
            key,
            format!("a number > 0, found {x}"),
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
            format!("a number >= 0, found {x}"),
        ))
    }
}

fn finite_vec(file: &str, key: &str, v: &[f64; 3]) -> Result<(), InputError> {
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
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if (n - 1.0).abs() <= 1e-9 {
        Ok(())
    } else {
        Err(InputError::new(
            file,
            key,
            format!("a unit vector, found {} (norm {n})", show_vec(v)),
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
                rad.to_degrees()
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

fn show_vec(v: &[f64; 3]) -> String {
    format!("[{}, {}, {}]", v[0], v[1], v[2])
}
