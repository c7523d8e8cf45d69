//! File formats: reading problem TOML files (`problem_toml`) and writing/reading trajectory
//! JSON ([`trajectory_json`]). Strings in, strings out: no file-system access in the library.

pub(crate) mod problem_toml;
pub(crate) mod trajectory_json;

pub use problem_toml::{parse_problem, parse_problem_bytes};
pub use trajectory_json::{
    KEPT_SAMPLES, KEYS_WITH_TRAJECTORY, KEYS_WITHOUT_TRAJECTORY, cost_of, read_trajectory,
    read_vehicle, trajectory_json, trajectory_json_bytes, write_trajectory_json,
    write_trajectory_json_keeping,
};
