//! A [`Plan`] rebuilt from the CLI's trajectory JSON, so that a pickled `Plan` (pickled as
//! its JSON) comes back unchanged: the same `to_json` text at every rate, the same samples.
//!
//! Every key the writer reads from the plan is read back (numbers round-trip exactly through
//! serde_json's shortest representation); the trajectory itself is the crate's own
//! `read_trajectory`. Keys the JSON does not carry (the translation's solver, the search's
//! internal counters) are not part of any output.

use flipsnap::files::{read_trajectory, read_vehicle};
use flipsnap::flatness::Checks;
use flipsnap::model::Posture;
use flipsnap::search::{Found, Method, SearchStats};
use flipsnap::translation::{Solver, Translation};
use flipsnap::{Plan, Status};
use serde_json::Value;

fn key<'a>(v: &'a Value, parent: &str, k: &str) -> Result<&'a Value, String> {
    v.get(k).ok_or_else(|| format!("{parent}{k}: missing"))
}

fn num(v: &Value, parent: &str, k: &str) -> Result<f64, String> {
    key(v, parent, k)?
        .as_f64()
        .ok_or_else(|| format!("{parent}{k}: expected a number"))
}

fn count(v: &Value, parent: &str, k: &str) -> Result<u64, String> {
    key(v, parent, k)?
        .as_u64()
        .ok_or_else(|| format!("{parent}{k}: expected a non-negative integer"))
}

/// `search.sequences`: a JSON number up to 2^53, a decimal string above (trajectory-format).
fn sequence_count(v: &Value, parent: &str, k: &str) -> Result<u128, String> {
    let value = key(v, parent, k)?;
    value
        .as_u64()
        .map(u128::from)
        .or_else(|| value.as_str().and_then(|s| s.parse::<u128>().ok()))
        .ok_or_else(|| format!("{parent}{k}: expected a non-negative integer or a decimal string"))
}

fn text(v: &Value, parent: &str, k: &str) -> Result<String, String> {
    key(v, parent, k)?
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| format!("{parent}{k}: expected a string"))
}

fn status_of(name: &str) -> Result<Status, String> {
    [
        Status::Optimal,
        Status::Infeasible,
        Status::NotFlyable,
        Status::LimitReached,
        Status::Error,
    ]
    .into_iter()
    .find(|s| s.name() == name)
    .ok_or_else(|| format!("status: unknown status `{name}`"))
}

fn method_of(name: &str) -> Result<Method, String> {
    [Method::BranchAndBound, Method::Exhaustive, Method::Fixed]
        .into_iter()
        .find(|m| m.name() == name)
        .ok_or_else(|| format!("search.method: unknown method `{name}`"))
}

fn search_stats(v: &Value) -> Result<SearchStats, String> {
    let p = "search.";
    let lower_bound = match key(v, p, "lower_bound")? {
        Value::Null => None,
        b => Some(
            b.as_f64()
                .ok_or("search.lower_bound: expected a number or null")?,
        ),
    };
    Ok(SearchStats {
        method: method_of(&text(v, p, "method")?)?,
        sequences: sequence_count(v, p, "sequences")?,
        nodes: count(v, p, "nodes")?,
        qp_solves: count(v, p, "qp_solves")?,
        pruned: count(v, p, "pruned")?,
        infeasible: count(v, p, "infeasible")?,
        rejected: count(v, p, "rejected")?,
        lower_bound,
        seconds: num(v, p, "seconds")?,
        ..SearchStats::default()
    })
}

fn checks(v: &Value) -> Result<Checks, String> {
    let p = "checks.";
    Ok(Checks {
        max_abs_rotor_speed: num(v, p, "max_abs_rotor_speed")?,
        flyable: key(v, p, "flyable")?
            .as_bool()
            .ok_or("checks.flyable: expected a boolean")?,
        max_body_rate: num(v, p, "max_body_rate")?,
        min_thrust_norm_off_switch: num(v, p, "min_thrust_norm_off_switch")?,
    })
}

fn postures(v: &Value) -> Result<Vec<Posture>, String> {
    key(v, "", "postures")?
        .as_array()
        .ok_or("postures: expected an array")?
        .iter()
        .map(|p| {
            p.as_str()
                .and_then(Posture::from_symbol)
                .ok_or_else(|| format!("postures: expected \"+\" or \"-\", found {p}"))
        })
        .collect()
}

/// The plan a trajectory JSON was written from (as far as any output shows).
pub(crate) fn plan_from_value(v: &Value) -> Result<Plan, String> {
    let status = status_of(&text(v, "", "status")?)?;
    let found = if v.get("segments").is_some() {
        let trajectory = read_trajectory(v)?;
        let translation = Translation {
            segments: trajectory.segments.clone(),
            cost: num(v, "", "cost")?,
            solver: Solver::Clarabel,
        };
        Some(Found {
            postures: postures(v)?,
            translation,
            checks: checks(key(v, "", "checks")?)?,
            trajectory,
        })
    } else {
        None
    };
    Ok(Plan {
        problem: text(v, "", "problem")?,
        status,
        message: text(v, "", "message")?,
        gravity: num(v, "", "gravity")?,
        vehicle: read_vehicle(key(v, "", "vehicle")?)?,
        found,
        stats: search_stats(key(v, "", "search")?)?,
    })
}
