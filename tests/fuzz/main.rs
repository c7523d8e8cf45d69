//! Structured fuzzing of the problem reader and the planner (stable toolchain, no extra tools).
//!
//! Every mutant of a shipped problem (byte flips, truncation, type swaps, extreme numbers,
//! huge arrays, array-for-table, duplicate keys, deleted or duplicated tables) goes through
//! parse + validate + (when valid) plan with small node and time limits + the output JSON.
//! It must give an input error naming the file and a key, or a plan: never a panic (caught
//! and reported with the mutant), never a single allocation above [`ALLOC_LIMIT`] (the
//! allocator of this binary refuses it; the process then aborts, and the mutant being run is
//! in `target/fuzz-current.toml`).
//!
//! `cargo test --release --test fuzz` runs [`DEFAULT_CASES`] cases (about 15 s); by hand:
//! `FLIPSNAP_FUZZ_CASES=100000 FLIPSNAP_FUZZ_SEED=7 cargo test --release --test fuzz -- --nocapture`.
//! Inputs that once failed are kept in `tests/data/fuzz/` (see its `manifest.toml`) and
//! replayed by [`regressions_replay`]. A separate test binary, because it installs its own
//! global allocator. See docs/fuzzing.md.

mod mutate;

use flipsnap::files::parse_problem_bytes;
use flipsnap::files::trajectory_json;
use flipsnap::model::output_budget;
use flipsnap::{PlanOptions, plan_validated};
use proptest::test_runner::{RngAlgorithm, TestRng};
use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Largest single allocation allowed in this binary, bytes (1 GiB).
pub const ALLOC_LIMIT: usize = 1 << 30;

/// Cases run by default (CI).
pub const DEFAULT_CASES: usize = 250;

/// Waypoints above which a valid mutant is parsed and validated but not planned (keeps a case
/// short; the scale of long problems is measured by benches, not here).
const PLAN_WAYPOINTS: usize = 40;

/// Constraint sample instants above which a valid mutant is not planned either (a node solve
/// with thousands of cones takes seconds, and the search's time limit is checked between
/// nodes only).
const PLAN_SAMPLES: usize = 1_000;

/// Sample instants of a problem's constraints (as the budget of `model::validation` counts).
fn sample_instants(p: &flipsnap::Problem) -> usize {
    use flipsnap::model::AttitudeWhen;
    let cones: usize = p
        .attitude
        .iter()
        .map(|a| match a.when {
            AttitudeWhen::Waypoint(_) => 1,
            AttitudeWhen::Interval { samples, .. } => samples,
        })
        .sum();
    let windows: usize = p.windows.iter().map(|w| 2 * w.samples).sum();
    let boxes: usize = p
        .corridors
        .iter()
        .map(|c| c.samples * c.segments.len())
        .sum();
    cones + windows + boxes
}

/// [`System`], refusing any single allocation above [`ALLOC_LIMIT`] and recording the largest
/// (over all threads: the other tests of this binary are small).
struct Budgeted;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Budgeted {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        if layout.size() > ALLOC_LIMIT {
            return std::ptr::null_mut();
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        if new_size > ALLOC_LIMIT {
            return std::ptr::null_mut();
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Budgeted = Budgeted;

/// What a mutant gave.
#[derive(Clone, Debug, PartialEq)]
enum Outcome {
    /// An input error with this key.
    InputError(String),
    /// A valid problem, planned with this status (or `None`: too long to plan here).
    Plan(Option<String>),
}

/// Parse + validate + plan + JSON of one input; `Err` describes a broken rule.
fn run_case(bytes: &[u8]) -> Result<Outcome, String> {
    let file = "fuzz/case.toml";
    let problem = match parse_problem_bytes(bytes, file) {
        Err(e) => {
            let lines = bytes.iter().filter(|b| **b == b'\n').count() + 1;
            if e.file != file || e.key.is_empty() || e.expected.trim().is_empty() {
                return Err(format!("error without file, key or message: {e:?}"));
            }
            if e.line.is_some_and(|l| l == 0 || l > lines) {
                return Err(format!("line out of range (1..={lines}): {e}"));
            }
            if longest_digit_run(&e.expected) > 24 {
                return Err(format!("a number shown with more than 24 digits: {e}"));
            }
            if !e.to_string().starts_with("fuzz/case.toml: ") {
                return Err(format!("message does not start with the file: {e}"));
            }
            return Ok(Outcome::InputError(e.key));
        }
        Ok(p) => p,
    };
    if let Err(e) = problem.validate(file) {
        return Err(format!("parsed, but validate refuses it: {e}"));
    }
    if problem.waypoints.len() > PLAN_WAYPOINTS || sample_instants(&problem) > PLAN_SAMPLES {
        return Ok(Outcome::Plan(None));
    }
    let options = PlanOptions {
        threads: 1,
        node_limit: Some(30),
        time_limit: Some(0.3),
        ..PlanOptions::default()
    };
    let plan = plan_validated(&problem, &options).map_err(|e| format!("plan refused: {e}"))?;
    let end = problem.end_time();
    if output_budget(file, "--rate", end, 100.0).is_ok() {
        let json = trajectory_json(&plan, 100.0);
        if json.get("status").and_then(|s| s.as_str()) != Some(plan.status.name()) {
            return Err(format!("JSON status differs from {}", plan.status.name()));
        }
    }
    Ok(Outcome::Plan(Some(plan.status.name().to_string())))
}

/// Longest run of decimal digits in `s` (huge numbers are shown in exponent form).
fn longest_digit_run(s: &str) -> usize {
    s.split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0)
}

/// [`run_case`] with panics caught.
fn guarded(bytes: &[u8]) -> Result<Outcome, String> {
    match catch_unwind(AssertUnwindSafe(|| run_case(bytes))) {
        Ok(r) => r,
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(format!("panic: {what}"))
        }
    }
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

/// The shipped problems, the seeds of every mutant.
fn corpus() -> Vec<(String, String)> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("problems"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect()
}

fn env_number(name: &str, default: u64) -> u64 {
    match std::env::var(name) {
        Ok(v) => v
            .parse()
            .unwrap_or_else(|_| panic!("{name} must be a non-negative integer, got {v:?}")),
        Err(_) => default,
    }
}

#[test]
fn mutants_of_the_shipped_problems_give_an_input_error_or_a_plan() {
    let cases = env_number("FLIPSNAP_FUZZ_CASES", DEFAULT_CASES as u64) as usize;
    let seed = env_number("FLIPSNAP_FUZZ_SEED", 0x5eed);
    let corpus = corpus();
    let current = root().join("target/fuzz-current.toml");
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let mut rng = TestRng::from_seed(RngAlgorithm::ChaCha, &seed_bytes);
    let (mut errors, mut plans, mut unplanned) = (0, 0, 0);
    let mut failures = Vec::new();
    // the largest single allocation while running a case, and which case
    let mut heaviest = (0usize, String::new());
    for case in 0..cases {
        let (name, text) = &corpus[mutate::below(&mut rng, corpus.len())];
        let (mutant, how) = mutate::mutant(&mut rng, text);
        // left behind if the process aborts (e.g. an allocation above the budget)
        let _ = std::fs::write(&current, &mutant);
        LARGEST.store(0, Ordering::Relaxed);
        let outcome = guarded(&mutant);
        let largest = LARGEST.load(Ordering::Relaxed);
        if largest > heaviest.0 {
            heaviest = (
                largest,
                format!(
                    "case {case}, {name}, {how}, {} bytes of input",
                    mutant.len()
                ),
            );
        }
        match outcome {
            Ok(Outcome::InputError(_)) => errors += 1,
            Ok(Outcome::Plan(Some(_))) => plans += 1,
            Ok(Outcome::Plan(None)) => unplanned += 1,
            Err(why) => {
                let keep = root().join(format!("target/fuzz-failure-{seed}-{case}.toml"));
                let _ = std::fs::write(&keep, &mutant);
                failures.push(format!(
                    "case {case} (seed {seed}, {name}, {how}): {why}\n  input: {}",
                    keep.display()
                ));
            }
        }
    }
    let _ = std::fs::remove_file(&current);
    eprintln!(
        "fuzz: {cases} cases (seed {seed}): {errors} input errors, {plans} plans, \
         {unplanned} valid but not planned (> {PLAN_WAYPOINTS} waypoints or > {PLAN_SAMPLES} \
         samples), {} failures; \
         largest allocation {} bytes ({})",
        failures.len(),
        heaviest.0,
        heaviest.1
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // the mutations reach both outcomes (a generator producing only garbage tests nothing)
    if cases >= 100 {
        assert!(
            errors > cases / 10 && plans > cases / 20,
            "{errors} errors, {plans} plans"
        );
    }
}

/// One kept input and its expected outcome.
struct Kept {
    file: String,
    outcome: Outcome,
}

fn kept() -> Vec<Kept> {
    let dir = root().join("tests/data/fuzz");
    let text = std::fs::read_to_string(dir.join("manifest.toml")).unwrap();
    let doc: toml::Table = toml::from_str(&text).unwrap();
    doc["case"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let s = |k: &str| c.get(k).and_then(|v| v.as_str()).map(str::to_string);
            let outcome = match s("outcome").as_deref() {
                Some("input_error") => Outcome::InputError(s("key").expect("key")),
                Some("plan") => Outcome::Plan(s("status")),
                other => panic!("outcome {other:?} in {c:?}"),
            };
            Kept {
                file: s("file").expect("file"),
                outcome,
            }
        })
        .collect()
}

#[test]
fn regressions_replay() {
    let dir = root().join("tests/data/fuzz");
    let cases = kept();
    assert!(!cases.is_empty());
    for k in &cases {
        let bytes = std::fs::read(dir.join(&k.file)).unwrap();
        let got = guarded(&bytes).unwrap_or_else(|why| panic!("{}: {why}", k.file));
        match (&k.outcome, &got) {
            (Outcome::Plan(None), Outcome::Plan(_)) => {}
            (want, got) => assert_eq!(want, got, "{}", k.file),
        }
    }
    let on_disk = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name() != "manifest.toml")
        .count();
    assert_eq!(
        on_disk,
        cases.len(),
        "every file in tests/data/fuzz is in its manifest"
    );
}

#[test]
fn the_mutations_are_reproducible_from_the_seed() {
    let corpus = corpus();
    let run = |seed: u8| {
        let mut rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]);
        (0..50)
            .map(|_| mutate::mutant(&mut rng, &corpus[0].1))
            .collect::<Vec<_>>()
    };
    assert_eq!(run(1), run(1));
    assert_ne!(run(1), run(2));
    // every kind of mutation is drawn
    let kinds: std::collections::BTreeSet<String> = run(3)
        .into_iter()
        .chain(run(4))
        .chain(run(5))
        .flat_map(|(_, how)| {
            how.split(" + ")
                .map(|h| h.split(' ').next().unwrap().to_string())
                .collect::<Vec<_>>()
        })
        .collect();
    for k in mutate::KINDS {
        assert!(kinds.contains(*k), "{k} never drawn: {kinds:?}");
    }
}
