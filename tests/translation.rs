//! Translational pass: fast path vs Clarabel, analytic optimum, constraint satisfaction,
//! relaxation monotonicity and infeasibility.

use flipsnap::Posture::{Minus, Plus};
use flipsnap::minsnap::{KnotEquality, KnotSystem, hermite_segment};
use flipsnap::poly::{Segment, eval_derivative, locate};
use flipsnap::problem::{AttitudeConstraint, AttitudeWhen, Corridor, Timing, Waypoint, Window};
use flipsnap::translation::{Outcome, Solver, Translation, TranslationProgram};
use flipsnap::{Posture, Problem};
use nalgebra::{DMatrix, DVector};

/// Deterministic xorshift generator.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
    fn vec3(&mut self, s: f64) -> [f64; 3] {
        [self.range(-s, s), self.range(-s, s), self.range(-s, s)]
    }
}

fn solved(o: Outcome) -> Translation {
    match o {
        Outcome::Solved(t) => t,
        Outcome::Infeasible => panic!("unexpected infeasible"),
    }
}

fn some(p: &[Posture]) -> Vec<Option<Posture>> {
    p.iter().copied().map(Some).collect()
}

fn random_problem(rng: &mut Rng, n: usize) -> Problem {
    let mut wps: Vec<Waypoint> = (0..=n).map(|_| Waypoint::at(rng.vec3(3.0))).collect();
    for w in wps.iter_mut().take(n).skip(1) {
        if rng.next() < 0.3 {
            w.velocity = Some(rng.vec3(2.0));
        }
        if rng.next() < 0.2 {
            w.acceleration = Some(rng.vec3(3.0));
        }
        if rng.next() < 0.3 {
            w.jerk = Some(rng.vec3(5.0));
        }
    }
    let d: Vec<f64> = (0..n).map(|_| rng.range(0.3, 3.0)).collect();
    Problem::new("random", wps, Timing::Durations(d))
}

fn random_postures(rng: &mut Rng, p: &Problem) -> Vec<Posture> {
    // No free fall where the file fixes an acceleration (that would be infeasible).
    let n = p.segment_count();
    let mut s = vec![Plus; n];
    for j in 1..n {
        s[j] = if p.waypoints[j].acceleration.is_some() {
            s[j - 1]
        } else if rng.next() < 0.4 {
            s[j - 1].flipped()
        } else {
            s[j - 1]
        };
    }
    s
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

#[test]
fn fast_path_matches_clarabel_on_random_problems() {
    let mut rng = Rng(0x9e3779b97f4a7c15);
    for case in 0..12 {
        let n = 1 + case % 6;
        let p = random_problem(&mut rng, n);
        let prog = TranslationProgram::new(&p).unwrap();
        let post = some(&random_postures(&mut rng, &p));
        let a = solved(prog.solve(&post).unwrap());
        let b = solved(prog.solve_with(&post, Solver::Clarabel).unwrap());
        assert_eq!(a.solver, Solver::FastPath);
        assert_eq!(b.solver, Solver::Clarabel);
        assert!(
            rel(a.cost, b.cost) < 1e-8,
            "case {case}: {} vs {}",
            a.cost,
            b.cost
        );
        for (sa, sb) in a.segments.iter().zip(&b.segments) {
            for ax in 0..3 {
                for d in 0..=4 {
                    for &tau in &[0.0, 0.37 * sa.duration, sa.duration] {
                        let x = eval_derivative(&sa.coeffs[ax], d, tau);
                        let y = eval_derivative(&sb.coeffs[ax], d, tau);
                        assert!(
                            (x - y).abs() < 1e-5 * (1.0 + x.abs()),
                            "case {case} d{d}: {x} vs {y}"
                        );
                    }
                }
            }
        }
    }
}
