//! Python bindings of flipsnap (module `flipsnap._flipsnap`; the Python package `flipsnap`
//! wraps it, see `python/flipsnap/__init__.py` and `docs/python.md`).
//!
//! Only the public API of the crate is bound: `plan`, `Plan`, `PlanOptions`, `Status`, the
//! problem reader, the trajectory JSON writer and reader, and the simulator's SE(3) law.
//! Planning releases the GIL; a panic never crosses into Python (it becomes `PlanError`).

use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

mod control;
mod from_json;
mod raw_plan;

use flipsnap::model::SearchMethod;
use flipsnap::{InputError as CoreInputError, PlanOptions, Status};
use raw_plan::RawPlan;
use rayon::prelude::*;

create_exception!(
    flipsnap,
    InputError,
    PyValueError,
    "Invalid input: a problem file, key or value (the CLI's exit status 2)."
);
create_exception!(
    flipsnap,
    PlanError,
    PyRuntimeError,
    "A planner failure that is not an answer (status `error`, or an internal error)."
);

/// Why a plan could not be returned.
pub(crate) enum Failure {
    /// Bad input: file, key, line, the CLI's message.
    Input {
        file: String,
        key: Option<String>,
        line: Option<usize>,
        message: String,
    },
    /// Planner failure: the message.
    Plan(String),
}

impl From<CoreInputError> for Failure {
    fn from(e: CoreInputError) -> Failure {
        Failure::Input {
            message: e.to_string(),
            file: e.file,
            key: Some(e.key),
            line: e.line,
        }
    }
}

impl Failure {
    pub(crate) fn input(file: &str, key: &str, expected: impl Into<String>) -> Failure {
        CoreInputError::new(file, key, expected).into()
    }

    /// The Python exception: `InputError(message)` with `.file`, `.key`, `.line`, or
    /// `PlanError(message)`.
    pub(crate) fn into_py(self, py: Python<'_>) -> PyErr {
        match self {
            Failure::Input {
                file,
                key,
                line,
                message,
            } => {
                let err = PyErr::new::<InputError, _>(message.clone());
                let value = err.value(py);
                let _ = value.setattr("file", file);
                let _ = value.setattr("key", key);
                let _ = value.setattr("line", line);
                let _ = value.setattr("message", message);
                err
            }
            Failure::Plan(message) => PyErr::new::<PlanError, _>(message),
        }
    }
}

/// Planner options from the Python keywords, checked as the CLI checks them.
fn options(
    search: Option<&str>,
    threads: usize,
    node_limit: Option<usize>,
    time_limit: Option<f64>,
) -> Result<PlanOptions, Failure> {
    let search = match search {
        None => None,
        Some(s) => Some(SearchMethod::from_name(s).ok_or_else(|| {
            Failure::input(
                "<arguments>",
                "search",
                format!("expected `branch-and-bound` or `exhaustive`, got `{s}`"),
            )
        })?),
    };
    if let Some(t) = time_limit.filter(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(Failure::input(
            "<arguments>",
            "time_limit",
            format!("expected a positive number of seconds, got {t}"),
        ));
    }
    Ok(PlanOptions {
        search,
        threads,
        node_limit,
        time_limit,
        ..PlanOptions::default()
    })
}

/// Reads, validates and plans one problem text; `file` names it in errors. A planner
/// failure (status `error`) and a panic are `Failure::Plan`.
pub(crate) fn plan_text(
    text: &[u8],
    file: &str,
    options: &PlanOptions,
) -> Result<RawPlan, Failure> {
    let run = || -> Result<flipsnap::Plan, Failure> {
        let problem = flipsnap::files::parse_problem_bytes(text, file)?;
        Ok(flipsnap::plan_validated(&problem, options)?)
    };
    let plan = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)).map_err(|panic| {
        let what = panic
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "unknown panic".into());
        Failure::Plan(format!("{file}: internal error (panic): {what}"))
    })??;
    if plan.status == Status::Error {
        return Err(Failure::Plan(format!("{file}: {}", plan.message)));
    }
    Ok(RawPlan::new(plan))
}

/// [`plan_text`] for a file: an unreadable file is invalid input, as in the CLI.
pub(crate) fn plan_path(path: &str, options: &PlanOptions) -> Result<RawPlan, Failure> {
    let text = std::fs::read(path).map_err(|e| Failure::Input {
        file: path.to_string(),
        key: None,
        line: None,
        message: format!("{path}: cannot read: {e}"),
    })?;
    plan_text(&text, path, options)
}

/// Plans one problem file (the GIL is released while planning).
#[pyfunction]
#[pyo3(signature = (path, search=None, threads=0, node_limit=None, time_limit=None))]
fn plan_file(
    py: Python<'_>,
    path: std::path::PathBuf,
    search: Option<&str>,
    threads: usize,
    node_limit: Option<usize>,
    time_limit: Option<f64>,
) -> PyResult<RawPlan> {
    let path = path.display().to_string();
    let opts = options(search, threads, node_limit, time_limit).map_err(|f| f.into_py(py))?;
    py.detach(|| plan_path(&path, &opts))
        .map_err(|f| f.into_py(py))
}

/// Plans one problem given as TOML text; `name` stands for the file in errors.
#[pyfunction]
#[pyo3(signature = (text, name="problem", search=None, threads=0, node_limit=None, time_limit=None))]
fn plan_toml(
    py: Python<'_>,
    text: &str,
    name: &str,
    search: Option<&str>,
    threads: usize,
    node_limit: Option<usize>,
    time_limit: Option<f64>,
) -> PyResult<RawPlan> {
    let opts = options(search, threads, node_limit, time_limit).map_err(|f| f.into_py(py))?;
    let text = text.as_bytes().to_vec();
    py.detach(|| plan_text(&text, name, &opts))
        .map_err(|f| f.into_py(py))
}

/// Plans many files in parallel (rayon, `jobs` at once, 0: all cores), each search on one
/// thread as `flipsnap batch` does. Returns, in input order, a `RawPlan` or the exception
/// (not raised) of every file.
#[pyfunction]
#[pyo3(signature = (paths, jobs=0, search=None))]
fn plan_many(
    py: Python<'_>,
    paths: Vec<std::path::PathBuf>,
    jobs: usize,
    search: Option<&str>,
) -> PyResult<Vec<Py<PyAny>>> {
    let mut opts = options(search, 1, None, None).map_err(|f| f.into_py(py))?;
    opts.threads = 1;
    let paths: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| PyRuntimeError::new_err(format!("thread pool: {e}")))?;
    let results: Vec<Result<RawPlan, Failure>> =
        py.detach(|| pool.install(|| paths.par_iter().map(|p| plan_path(p, &opts)).collect()));
    results
        .into_iter()
        .map(|r| match r {
            Ok(plan) => Ok(Py::new(py, plan)?.into_any()),
            Err(f) => Ok(f.into_py(py).into_value(py).into_any()),
        })
        .collect()
}

/// The CLI's version string.
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _flipsnap(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("PlanError", py.get_type::<PlanError>())?;
    m.add_class::<RawPlan>()?;
    m.add_class::<control::RawController>()?;
    m.add_function(wrap_pyfunction!(plan_file, m)?)?;
    m.add_function(wrap_pyfunction!(plan_toml, m)?)?;
    m.add_function(wrap_pyfunction!(plan_many, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    m.add_function(wrap_pyfunction!(raw_plan::plan_from_json, m)?)?;
    Ok(())
}
