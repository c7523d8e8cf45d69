//! Problem file format, version 1 (TOML): reading a file into a [`Problem`].
//!
//! Reading a file goes in five steps, each of which can only fail with an [`InputError`]:
//!
//! 1. encoding and TOML syntax: the bytes must be UTF-8 ([`parse_problem_bytes`] names the
//!    line and column of the first bad byte), the text is parsed into a spanned document
//!    (`toml::de::DeTable`);
//! 2. shape: tables where the spec has tables (`vehicle = [...]` is refused, serde would read
//!    it positionally), arrays of tables where it has those, integers in TOML's 64-bit range;
//! 3. layout: the document is deserialised with serde into private `Raw*` structs that mirror
//!    the file (`deny_unknown_fields`, so unknown keys and wrong TOML types are caught here,
//!    with the span of the offending key or value);
//! 4. conversion into a [`Problem`] (presets, defaults, degrees to radians, axes normalised,
//!    the either/or rules of `[timing]`, `[modes]` and `[[attitude]]`), one function per table;
//! 5. [`validate`]: the semantic rules and budgets of [`crate::model::validation`], shared
//!    with problems built in code.
//!
//! Errors of steps 4 and 5 carry a key path such as `waypoints[2].velocity`; the line is then
//! found by looking that path up in the spanned document ([`line_of_key`]), so every error of
//! a file names the file, the key, the line and what was expected.

use crate::model::error::InputError;
use crate::model::mode::Posture;
use crate::model::problem::{
    AttitudeConstraint, AttitudeWhen, BenchSpec, Corridor, Modes, Problem, SearchMethod,
    SequenceRules, Timing, Vehicle, Waypoint, Window, YawObjective,
};
use crate::model::validation::{
    DEFAULT_CHART_HYSTERESIS, DEFAULT_GRAVITY, finite, finite_vec, show_num, validate,
    waypoint_budget,
};
use crate::numerics::vec3;
use serde::Deserialize;
use std::ops::Range;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// The only version of the format this crate reads.
pub(crate) const FORMAT_VERSION: i64 = 1;

/// Top-level keys that the format defines as tables (`[vehicle]`); serde would also accept
/// an array there and read it positionally, so step 2 refuses that.
const TABLES: &[&str] = &["vehicle", "timing", "modes", "bench", "yaw"];

/// Top-level keys that the format defines as arrays of tables (`[[waypoints]]`).
const ARRAYS_OF_TABLES: &[&str] = &["waypoints", "attitude", "corridor", "window"];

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
    yaw: Option<RawYaw>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawYaw {
    minimize: Option<String>,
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

/// Parses and validates a problem file's bytes: [`parse_problem`] after checking that they
/// are UTF-8 (the error names the line and column of the first byte that is not).
pub fn parse_problem_bytes(bytes: &[u8], file: &str) -> Result<Problem, InputError> {
    match std::str::from_utf8(bytes) {
        Ok(text) => parse_problem(text, file),
        Err(e) => Err(encoding_error(bytes, file, &e)),
    }
}

/// Parses and validates a problem file's text. `file` is the path used in messages; the name
/// defaults to its stem.
pub fn parse_problem(text: &str, file: &str) -> Result<Problem, InputError> {
    // 1. syntax
    let doc = match DeTable::parse(text) {
        Ok(doc) => doc,
        Err(e) => return Err(syntax_error(text, file, &e)),
    };
    // 2. shape (tables, arrays of tables, integer range)
    check_shape(text, file, doc.get_ref())?;
    // 3. layout (unknown keys, TOML types)
    let raw = match RawProblem::deserialize(toml::de::Deserializer::from(doc.clone())) {
        Ok(raw) => raw,
        Err(e) => return Err(layout_error(text, file, doc.get_ref(), &e)),
    };
    // 4. conversion, 5. semantic rules; lines looked up from the key paths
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

// ---------------------------------------------------------------------------------------------
// Step 1: encoding.

fn encoding_error(bytes: &[u8], file: &str, e: &std::str::Utf8Error) -> InputError {
    let at = e.valid_up_to();
    let line_start = bytes[..at]
        .iter()
        .rposition(|b| *b == b'\n')
        .map_or(0, |i| i + 1);
    let line = bytes[..at].iter().filter(|b| **b == b'\n').count() + 1;
    // the column counts characters of the valid part of the line, 1-based
    let column = String::from_utf8_lossy(&bytes[line_start..at])
        .chars()
        .count()
        + 1;
    let key = key_on_line(&String::from_utf8_lossy(bytes), line)
        .filter(|k| !k.is_empty() && !k.starts_with('.'))
        .unwrap_or_else(|| "(document)".to_string());
    InputError {
        file: file.to_string(),
        key,
        line: Some(line),
        expected: format!(
            "UTF-8 text (TOML files are UTF-8), found the byte 0x{:02x} at line {line}, column \
             {column} (byte offset {at}), which is not UTF-8",
            bytes[at]
        ),
    }
}

// ---------------------------------------------------------------------------------------------
// Step 2: shape.

/// Tables where the format has tables, arrays of tables where it has those, and integers in
/// the range TOML allows (64-bit signed; the parser hands larger ones over as text).
fn check_shape(text: &str, file: &str, doc: &DeTable<'_>) -> Result<(), InputError> {
    let at = |key: String, span: Range<usize>, expected: String| InputError {
        file: file.to_string(),
        key,
        line: Some(line_at(text, span.start)),
        expected,
    };
    for (k, v) in doc.iter() {
        let name: &str = k.get_ref().as_ref();
        if TABLES.contains(&name) && !v.get_ref().is_table() {
            let found = match v.get_ref().as_array() {
                Some(a) if header_line(text, k.span()) => format!(
                    "an array of tables where a table belongs ({} [[{name}]] headers; write \
                     [{name}] once)",
                    a.len()
                ),
                Some(_) => "an array (the keys of a table cannot be given by position)".into(),
                None => a_type(v.get_ref()),
            };
            let expected = format!("a table [{name}], found {found}");
            return Err(at(name.to_string(), k.span(), expected));
        }
        if ARRAYS_OF_TABLES.contains(&name) {
            match v.get_ref() {
                DeValue::Array(a) => {
                    if let Some((i, item)) =
                        a.iter().enumerate().find(|(_, x)| !x.get_ref().is_table())
                    {
                        let expected = format!(
                            "a table ([[{name}]], one per entry), found {}",
                            a_type(item.get_ref())
                        );
                        return Err(at(format!("{name}[{i}]"), item.span(), expected));
                    }
                }
                DeValue::Table(_) => {
                    let expected =
                        format!("an array of tables [[{name}]], found a single table [{name}]");
                    return Err(at(name.to_string(), k.span(), expected));
                }
                _ => {}
            }
        }
    }
    integers_in_range(doc, "").map_err(|(key, span, s)| {
        let expected = format!(
            "an integer in TOML's 64-bit range ({}..={}), found {s}",
            i64::MIN,
            i64::MAX
        );
        at(key, span, expected)
    })
}

/// "an integer", "a string", ... for the value's TOML type.
fn a_type(v: &DeValue<'_>) -> String {
    let t = v.type_str();
    let article = if t.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {t}")
}

/// Whether the key at `span` is written in a `[[...]]` header.
fn header_line(text: &str, span: Range<usize>) -> bool {
    let start = text[..span.start.min(text.len())]
        .rfind('\n')
        .map_or(0, |i| i + 1);
    text[start..].trim_start().starts_with("[[")
}

type Located = (String, Range<usize>, String);

fn integers_in_range(table: &DeTable<'_>, prefix: &str) -> Result<(), Located> {
    for (k, v) in table.iter() {
        let key = if prefix.is_empty() {
            k.get_ref().to_string()
        } else {
            format!("{prefix}.{}", k.get_ref())
        };
        integer_in_range(v, &key)?;
    }
    Ok(())
}

fn integer_in_range(v: &Spanned<DeValue<'_>>, key: &str) -> Result<(), Located> {
    match v.get_ref() {
        DeValue::Integer(i) if i64::from_str_radix(i.as_str(), i.radix()).is_err() => {
            return Err((key.to_string(), v.span(), i.as_str().to_string()));
        }
        DeValue::Array(a) => {
            for (n, item) in a.iter().enumerate() {
                integer_in_range(item, &format!("{key}[{n}]"))?;
            }
        }
        DeValue::Table(t) => integers_in_range(t, key)?,
        _ => {}
    }
    Ok(())
}

/// 1-based line where the key path `key` (e.g. `waypoints[2].velocity`, `modes.postures[1]`)
/// is written in the document `doc` parsed from `text`. When the full path is absent (a key
/// left to its default), the line of its deepest present parent is given; `None` when not even
/// the first component is present.
pub(crate) fn line_of_key(text: &str, doc: &DeTable<'_>, key: &str) -> Option<usize> {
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

/// Serde's wording with Rust type names replaced by the format's words, and floats quoted
/// by serde (`floating point \`1e300\``, printed by serde with all 301 digits) shown as
/// [`show_num`] does.
fn friendly(message: &str) -> String {
    let mut m = message.trim().to_string();
    let quote = "floating point `";
    if let Some(i) = m.find(quote)
        && let Some(len) = m[i + quote.len()..].find('`')
    {
        let at = i + quote.len();
        if len > 24
            && let Ok(x) = m[at..at + len].parse::<f64>()
        {
            m.replace_range(at..at + len, &show_num(x));
        }
    }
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
// Step 4: conversion, one function per table.

fn convert(raw: RawProblem, file: &str, stem: &str) -> Result<Problem, InputError> {
    format_version(file, raw.format)?;
    waypoint_budget(file, raw.waypoints.len())?;
    let (modes, chart_hysteresis) = modes_from(file, raw.modes)?;
    Ok(Problem {
        name: raw.name.unwrap_or_else(|| stem.to_string()),
        description: raw.description.unwrap_or_default(),
        gravity: raw.gravity.unwrap_or(DEFAULT_GRAVITY),
        vehicle: vehicle_from(file, raw.vehicle)?,
        timing: timing_from(file, raw.timing)?,
        waypoints: waypoints_from(file, raw.waypoints)?,
        modes,
        chart_hysteresis,
        attitude: list_from(file, "attitude", raw.attitude, attitude_from)?,
        corridors: list_from(file, "corridor", raw.corridor, corridor_from)?,
        windows: list_from(file, "window", raw.window, window_from)?,
        bench: BenchSpec {
            sequences: raw.bench.map(|b| b.sequences).unwrap_or_default(),
        },
        yaw_objective: yaw_from(file, raw.yaw)?,
    })
}

/// `[yaw]`: the objective of the yaw pass.
fn yaw_from(file: &str, raw: Option<RawYaw>) -> Result<YawObjective, InputError> {
    match raw.and_then(|y| y.minimize) {
        None => Ok(YawObjective::default()),
        Some(name) => YawObjective::from_name(&name).ok_or_else(|| {
            InputError::new(
                file,
                "yaw.minimize",
                format!("\"acceleration\", \"jerk\" or \"snap\", found \"{name}\""),
            )
        }),
    }
}

/// Converts each entry of an array of tables with its key (`attitude[2]`).
fn list_from<R, T>(
    file: &str,
    name: &str,
    raw: Vec<R>,
    one: fn(&str, &str, R) -> Result<T, InputError>,
) -> Result<Vec<T>, InputError> {
    raw.into_iter()
        .enumerate()
        .map(|(i, r)| one(file, &format!("{name}[{i}]"), r))
        .collect()
}

fn format_version(file: &str, format: Option<i64>) -> Result<(), InputError> {
    match format {
        Some(FORMAT_VERSION) => Ok(()),
        None => Err(InputError::new(
            file,
            "format",
            format!("format = {FORMAT_VERSION} (required), found nothing"),
        )),
        Some(n) => Err(InputError::new(
            file,
            "format",
            format!("format = {FORMAT_VERSION} (the only version this program reads), found {n}"),
        )),
    }
}

fn vehicle_from(file: &str, raw: Option<RawVehicle>) -> Result<Vehicle, InputError> {
    let Some(rv) = raw else {
        return Ok(Vehicle::crazyflie2());
    };
    let mut v = match rv.preset.as_deref() {
        None | Some("crazyflie2") => Vehicle::crazyflie2(),
        Some(other) => {
            return Err(InputError::new(
                file,
                "vehicle.preset",
                format!("\"crazyflie2\" (the only preset in version 1), found \"{other}\""),
            ));
        }
    };
    if let Some(x) = rv.inertia {
        v.inertia = vec3(file, "vehicle.inertia", &x, "3 numbers [Ixx, Iyy, Izz]")?;
    }
    for (field, value) in [
        (&mut v.mass, rv.mass),
        (&mut v.arm_length, rv.arm_length),
        (&mut v.k_f, rv.k_f),
        (&mut v.k_m, rv.k_m),
        (&mut v.max_rotor_speed, rv.max_rotor_speed),
    ] {
        if let Some(x) = value {
            *field = x;
        }
    }
    Ok(v)
}

fn timing_from(file: &str, raw: Option<RawTiming>) -> Result<Timing, InputError> {
    let err = |key: &str, expected: &str| Err(InputError::new(file, key, expected));
    match raw {
        None => err(
            "timing",
            "a [timing] table with exactly one of nominal_speed or durations, found nothing",
        ),
        Some(RawTiming {
            nominal_speed: Some(v),
            durations: None,
        }) => Ok(Timing::NominalSpeed(v)),
        Some(RawTiming {
            nominal_speed: None,
            durations: Some(d),
        }) => Ok(Timing::Durations(d)),
        Some(RawTiming {
            nominal_speed: Some(_),
            durations: Some(_),
        }) => err(
            "timing.durations",
            "exactly one of timing.nominal_speed or timing.durations, found both",
        ),
        Some(RawTiming {
            nominal_speed: None,
            durations: None,
        }) => err(
            "timing",
            "exactly one of timing.nominal_speed or timing.durations, found neither",
        ),
    }
}

fn waypoints_from(file: &str, raw: Vec<RawWaypoint>) -> Result<Vec<Waypoint>, InputError> {
    let mut waypoints = Vec::with_capacity(raw.len());
    for (i, w) in raw.into_iter().enumerate() {
        let key = format!("waypoints[{i}]");
        let Some(position) = w.position else {
            return Err(InputError::new(
                file,
                &format!("{key}.position"),
                "a position [x, y, z] (required), found nothing",
            ));
        };
        let d = |name: &str, v: Option<Vec<f64>>| -> Result<Option<[f64; 3]>, InputError> {
            v.map(|v| vec3(file, &format!("{key}.{name}"), &v, "3 numbers [x, y, z]"))
                .transpose()
        };
        waypoints.push(Waypoint {
            position: d("position", Some(position))?.unwrap_or_default(),
            velocity: d("velocity", w.velocity)?,
            acceleration: d("acceleration", w.acceleration)?,
            jerk: d("jerk", w.jerk)?,
            yaw: w.yaw,
        });
    }
    Ok(waypoints)
}

/// `[modes]`: a fixed sequence or the search keys, and the chart hysteresis.
fn modes_from(file: &str, raw: Option<RawModes>) -> Result<(Modes, f64), InputError> {
    let Some(m) = raw else {
        return Ok((
            Modes::Search {
                method: SearchMethod::BranchAndBound,
                rules: SequenceRules::default(),
            },
            DEFAULT_CHART_HYSTERESIS,
        ));
    };
    let alpha = m.chart_hysteresis.unwrap_or(DEFAULT_CHART_HYSTERESIS);
    if let Some(p) = m.postures {
        for (name, given) in [
            ("search", m.search.is_some()),
            ("start", m.start.is_some()),
            ("end", m.end.is_some()),
            ("max_switches", m.max_switches.is_some()),
        ] {
            if given {
                return Err(InputError::new(
                    file,
                    &format!("modes.{name}"),
                    format!(
                        "either modes.postures (a fixed sequence) or the search keys \
                         (search, start, end, max_switches), found modes.postures and modes.{name}"
                    ),
                ));
            }
        }
        return Ok((Modes::Fixed(p), alpha));
    }
    let method = match m.search.as_deref() {
        None => SearchMethod::BranchAndBound,
        Some(s) => SearchMethod::from_name(s).ok_or_else(|| {
            InputError::new(
                file,
                "modes.search",
                format!("\"branch-and-bound\" or \"exhaustive\", found \"{s}\""),
            )
        })?,
    };
    let rules = SequenceRules {
        start: m.start,
        end: m.end,
        max_switches: m.max_switches,
    };
    Ok((Modes::Search { method, rules }, alpha))
}

fn attitude_from(file: &str, key: &str, a: RawAttitude) -> Result<AttitudeConstraint, InputError> {
    let err = |k: &str, expected: String| Err(InputError::new(file, k, expected));
    let axis = unit_from_file(file, &format!("{key}.axis"), a.axis)?;
    let half_angle = degrees_from_file(file, &format!("{key}.half_angle_deg"), a.half_angle_deg)?;
    let when = match (a.waypoint, a.time) {
        (Some(_), Some(_)) => {
            return err(
                &format!("{key}.time"),
                "exactly one of waypoint or time, found both".into(),
            );
        }
        (None, None) => return err(key, "exactly one of waypoint or time, found neither".into()),
        (Some(w), None) => {
            if let Some(n) = a.samples {
                return err(
                    &format!("{key}.samples"),
                    format!(
                        "no samples with waypoint (the constraint holds at that one instant), found samples = {n}"
                    ),
                );
            }
            AttitudeWhen::Waypoint(w)
        }
        (None, Some(t)) => {
            if t.len() != 2 {
                return err(
                    &format!("{key}.time"),
                    format!("2 numbers [t0, t1], found {}", t.len()),
                );
            }
            let Some(samples) = a.samples else {
                return err(
                    &format!("{key}.samples"),
                    "samples (an integer >= 2) together with time, found nothing".into(),
                );
            };
            AttitudeWhen::Interval {
                t0: t[0],
                t1: t[1],
                samples,
            }
        }
    };
    Ok(AttitudeConstraint {
        axis,
        half_angle,
        when,
    })
}

fn corridor_from(file: &str, key: &str, c: RawCorridor) -> Result<Corridor, InputError> {
    let segments = required(
        file,
        &format!("{key}.segments"),
        c.segments,
        "a list of segment indices",
    )?;
    let min = required_vec3(file, &format!("{key}.min"), c.min)?;
    let max = required_vec3(file, &format!("{key}.max"), c.max)?;
    let samples = required(
        file,
        &format!("{key}.samples"),
        c.samples,
        "samples (an integer >= 2, required)",
    )?;
    Ok(Corridor {
        segments,
        min,
        max,
        samples,
    })
}

fn window_from(file: &str, key: &str, w: RawWindow) -> Result<Window, InputError> {
    let waypoint = required(
        file,
        &format!("{key}.waypoint"),
        w.waypoint,
        "a waypoint index",
    )?;
    let narrow_axis = unit_from_file(file, &format!("{key}.narrow_axis"), w.narrow_axis)?;
    let half_angle = degrees_from_file(file, &format!("{key}.half_angle_deg"), w.half_angle_deg)?;
    let duration = "a duration >= 0 in s";
    let before = required(file, &format!("{key}.before"), w.before, duration)?;
    let after = required(file, &format!("{key}.after"), w.after, duration)?;
    let samples = required(
        file,
        &format!("{key}.samples"),
        w.samples,
        "samples (an integer >= 1, required)",
    )?;
    Ok(Window {
        waypoint,
        narrow_axis,
        half_angle,
        before,
        after,
        samples,
    })
}

/// A required key: "`what` (required), found nothing" when absent (`what` may say
/// "required" itself, in a closing parenthesis).
fn required<T>(file: &str, key: &str, v: Option<T>, what: &str) -> Result<T, InputError> {
    v.ok_or_else(|| {
        let expected = if what.ends_with("required)") {
            format!("{what}, found nothing")
        } else {
            format!("{what} (required), found nothing")
        };
        InputError::new(file, key, expected)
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
    let v = required(file, key, v, "3 numbers [x, y, z]")?;
    vec3(file, key, &v, "3 numbers [x, y, z]")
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
    let n = vec3::norm(&s);
    Ok([s[0] / n, s[1] / n, s[2] / n])
}

/// A half angle in degrees from the file, checked in (0, 90] and converted to radians.
fn degrees_from_file(file: &str, key: &str, deg: Option<f64>) -> Result<f64, InputError> {
    let deg = required(file, key, deg, "an angle in (0, 90] degrees")?;
    finite(file, key, deg)?;
    if !(deg > 0.0 && deg <= 90.0) {
        return Err(InputError::new(
            file,
            key,
            format!("an angle in (0, 90] degrees, found {}", show_num(deg)),
        ));
    }
    let rad = deg.to_radians();
    if rad == 0.0 {
        return Err(InputError::new(
            file,
            key,
            format!(
                "an angle in (0, 90] degrees, found {} degrees, too small to be represented in \
                 radians (it would be 0)",
                show_num(deg)
            ),
        ));
    }
    Ok(rad.min(std::f64::consts::FRAC_PI_2))
}
