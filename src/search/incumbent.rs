//! A first incumbent for branch-and-bound: a small mixed-integer linear program over posture
//! and switch binaries (good_lp with the pure-Rust `microlp` backend).
//!
//! Variables: `x_j` (1 when segment j flies `-`), `u_i`, `d_i` (a `+ -> -` resp. `- -> +`
//! switch at interior waypoint i) with `x_i - x_{i-1} = u_i - d_i`, `u_i + d_i <= 1`.
//! Objective: estimated cost increases over the root relaxation,
//! `sum_j c_j(x_j) + sum_i (s_i^+ u_i + s_i^- d_i)`, where `c_j(p)` comes from the solve with
//! only segment j fixed to p and `s_i` from the solve with segments i-1, i fixed across a
//! switch at i (its free fall imposed alone), minus the two posture estimates.
//! Constraints: the sequence rules, presolved postures and switches, and the estimates found
//! infeasible (forbidden). The optimum is only a guess; branch-and-bound certifies.

use crate::model::mode::Posture;
use good_lp::{Expression, ProblemVariables, Solution, SolverModel, constraint, microlp, variable};

/// The estimates of the incumbent program.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct MilpModel {
    /// `posture_cost[j][p]` (p: 0 `+`, 1 `-`); `None` when the posture is not allowed.
    pub posture_cost: Vec<[Option<f64>; 2]>,
    /// `switch_cost[i]` for waypoints `0..=n`: `[+ -> -, - -> +]`; `None` when forbidden
    /// (always at the end waypoints).
    pub switch_cost: Vec<[Option<f64>; 2]>,
    /// At most this many switches.
    pub max_switches: usize,
}

/// Solves the incumbent program; `None` when it is infeasible or the solver fails.
pub(crate) fn solve(model: &MilpModel) -> Option<Vec<Posture>> {
    let n = model.posture_cost.len();
    if n == 0 || model.switch_cost.len() != n + 1 {
        return None;
    }
    let mut vars = ProblemVariables::new();
    let x: Vec<_> = (0..n).map(|_| vars.add(variable().binary())).collect();
    let u: Vec<_> = (0..=n).map(|_| vars.add(variable().binary())).collect();
    let d: Vec<_> = (0..=n).map(|_| vars.add(variable().binary())).collect();
    let mut objective = Expression::from(0.0);
    let mut cons = Vec::new();
    for j in 0..n {
        let [cp, cm] = model.posture_cost[j];
        match (cp, cm) {
            (None, None) => return None,
            (Some(a), None) => {
                objective += a;
                cons.push(constraint!(x[j] == 0));
            }
            (None, Some(b)) => {
                objective += b;
                cons.push(constraint!(x[j] == 1));
            }
            (Some(a), Some(b)) => {
                // a (1 - x) + b x
                objective += a + (b - a) * x[j];
            }
        }
    }
    let mut total = Expression::from(0.0);
    for i in 0..=n {
        let [sp, sm] = model.switch_cost[i];
        match sp {
            Some(c) if i > 0 && i < n => objective += c * u[i],
            _ => cons.push(constraint!(u[i] == 0)),
        }
        match sm {
            Some(c) if i > 0 && i < n => objective += c * d[i],
            _ => cons.push(constraint!(d[i] == 0)),
        }
        cons.push(constraint!(u[i] + d[i] <= 1));
        if i > 0 && i < n {
            cons.push(constraint!(x[i] - x[i - 1] == u[i] - d[i]));
        }
        total += u[i] + d[i];
    }
    cons.push(constraint!(total <= model.max_switches as f64));
    let mut problem = vars.minimise(objective).using(microlp);
    for c in cons {
        problem = problem.with(c);
    }
    let sol = problem.solve().ok()?;
    Some(
        (0..n)
            .map(|j| {
                if sol.value(x[j]) > 0.5 {
                    Posture::Minus
                } else {
                    Posture::Plus
                }
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use Posture::{Minus as M, Plus as P};

    #[test]
    fn milp_finds_the_cheapest_sequence_of_its_own_model() {
        // Segment 2 much cheaper in '-', switches cost 1 each, at most 2 switches.
        let model = MilpModel {
            posture_cost: vec![
                [Some(0.0), Some(5.0)],
                [Some(0.0), Some(0.5)],
                [Some(10.0), Some(0.0)],
                [Some(0.0), Some(3.0)],
            ],
            switch_cost: vec![
                [None, None],
                [Some(1.0), Some(1.0)],
                [Some(1.0), Some(1.0)],
                [Some(1.0), Some(1.0)],
                [None, None],
            ],
            max_switches: 2,
        };
        assert_eq!(solve(&model), Some(vec![P, P, M, P]));
        let mut m1 = model.clone();
        m1.max_switches = 1;
        // one switch: "++--" = 0+0+0+3+1 = 4 beats "+---" = 4.5 and "---+" = 6.5.
        assert_eq!(solve(&m1), Some(vec![P, P, M, M]));
        let mut m0 = model;
        m0.max_switches = 0;
        // no switch: "----" = 8.5 beats "++++" = 10.
        assert_eq!(solve(&m0), Some(vec![M, M, M, M]));
        m0.posture_cost[3] = [Some(0.0), None];
        m0.posture_cost[0] = [None, Some(0.0)];
        assert_eq!(solve(&m0), None);
    }
}
