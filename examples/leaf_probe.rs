//! Times the translational solve of fixed complete sequences of a problem file (the leaves
//! of a search): `cargo run --release --example leaf_probe -- FILE [SEQ ...]`, each `SEQ` a
//! string of `+`/`-` (`+` repeated when shorter than the segments; default: all `-`, then
//! `-----` followed by `+`). Prints the wall and CPU time (this thread's, from Linux's
//! `/proc/thread-self/schedstat`), the solver, the cost and a hash of the coefficients' bits
//! of each solve.
use flipsnap::Posture;
use flipsnap::files::parse_problem;
use flipsnap::translation::{Outcome, TranslationProgram};
use std::hash::{DefaultHasher, Hash, Hasher};
use std::time::Instant;

/// CPU seconds of this thread so far (0 where the file is missing).
fn cpu_secs() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(0.0, |ns| ns * 1e-9)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let file = args.first().expect("usage: leaf_probe FILE [SEQ ...]");
    let text = std::fs::read_to_string(file).expect("read the problem file");
    let problem = parse_problem(&text, file).expect("a valid problem");
    let prog = TranslationProgram::new(&problem).expect("a translational program");
    let n = prog.segment_count();
    let seqs: Vec<String> = if args.len() > 1 {
        args[1..].to_vec()
    } else {
        vec!["-".repeat(n), "-----".to_string()]
    };
    for s in seqs {
        let post: Vec<Posture> = (0..n)
            .map(|j| match s.as_bytes().get(j).copied().unwrap_or(b'+') {
                b'-' => Posture::Minus,
                _ => Posture::Plus,
            })
            .collect();
        let (t, c) = (Instant::now(), cpu_secs());
        let out = prog.solve_fixed(&post);
        let (dt, dc) = (t.elapsed().as_secs_f64(), cpu_secs() - c);
        let what = match out {
            Ok(Outcome::Solved(tr)) => {
                let mut h = DefaultHasher::new();
                for seg in &tr.segments {
                    seg.coeffs
                        .iter()
                        .flatten()
                        .for_each(|v| v.to_bits().hash(&mut h));
                }
                let bits = h.finish();
                format!("{:?} J = {:.15e}, bits {bits:016x}", tr.solver, tr.cost)
            }
            Ok(Outcome::Infeasible) => "infeasible".to_string(),
            Err(e) => format!("error: {e}"),
        };
        let head: String = s.chars().take(8).collect();
        println!("{n} segments {head}...: {dt:.3} s wall, {dc:.3} s CPU, {what}");
    }
}
