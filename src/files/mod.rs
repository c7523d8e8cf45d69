//! File formats: reading problem TOML files ([`problem_toml`]) and writing/reading trajectory
//! JSON ([`trajectory_json`]). Strings in, strings out: no file-system access in the library.

pub mod problem_toml;
pub mod trajectory_json;
