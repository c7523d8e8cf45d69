//! An active-set method for the node programs (issue 10), measured against the banded
//! interior-point method of [`crate::translation::banded_ipm`] (see `docs/solver.md`,
//! "Active-set method").
//!
//! The program is the knot form of `banded_ipm` (`min 1/2 z^T P z + q^T z + c0`,
//! `h - G z in K`, equalities eliminated). In the multipliers `lambda` alone (the
//! Lagrangian's minimiser in `z` is affine in them, through the equality KKT factor that
//! `banded_ipm` builds once per node), optimality is the complementarity of `lambda` and
//! the slacks, solved by the primal-dual active-set method (semismooth Newton, see
//! `newton`): at every step each cone is inactive (`lambda = 0`), active on its boundary
//! (both on the boundary, a Newton step with the boundary's curvature) or at its apex, as
//! the projection `Pi_K(lambda - s)` says, so constraints are added and dropped as the
//! steps move. Only the constraints in play get multipliers (and columns of the dense
//! system): first those the equality-only optimum violates (most cones are inactive there),
//! or a given set with its multipliers ([`ActiveSet`], e.g. a neighbouring program's);
//! after each solve, every constraint outside that the point violates is brought in. A warm
//! start that fails is retried cold.
//!
//! [`solve`] accepts an answer only after the verification of the banded method: every
//! constraint by [`conic::satisfies`] to [`VERIFY_TOL`], the cost within [`GAP_TOL`] of
//! the dual bound of its multipliers ([`banded_ipm::dual_bound`], exact: `P` factorised),
//! and not below the equality-only optimum. It never claims infeasibility: what it cannot
//! verify (a singular Newton system, no descent, too many additions, an infeasible program) is
//! `None`, and the caller falls back.

// Dense kernels index several arrays in one loop; `!(x > y)` is meant to fail on NaN.
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]

mod newton;
#[cfg(test)]
mod tests;

use crate::translation::banded_ipm::dual::EqSolver;
use crate::translation::banded_ipm::problem::NodeProgram;
use crate::translation::banded_ipm::{self, GAP_TOL, VERIFY_TOL};
use crate::translation::conic::{self, ConicProgram};
use crate::translation::minsnap::hermite_segment;

/// The sample a constraint comes from, stable across programs that share the sample (a
/// child node adds samples, a neighbouring program moves the angles).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Key {
    /// A corridor sample's side on one axis.
    Box {
        segment: usize,
        tau: u64,
        axis: u8,
        upper: bool,
    },
    /// An attitude cone sample (angle excluded).
    Cone {
        segment: usize,
        tau: u64,
        axis: [u64; 3],
        eta: u64,
    },
}

/// The constraints active at an answer, by sample, with their multipliers: a warm start
/// for another program.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct ActiveSet {
    keys: Vec<(Key, [f64; 4])>,
}

/// Limits of one solve.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Settings {
    /// Additions of violated constraints before declining.
    pub max_changes: usize,
    /// Newton steps per set of constraints in play.
    pub max_newton: usize,
}

impl Settings {
    pub(crate) const DEFAULT: Settings = Settings {
        max_changes: 20,
        max_newton: 50,
    };
}

/// A verified optimum.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Answer {
    /// SI monomial coefficients `[segment][axis]`.
    pub coeffs: Vec<[[f64; 8]; 3]>,
    /// Snap cost J (SI) of `coeffs`.
    pub cost: f64,
    /// A lower bound on the optimum from the multipliers (SI).
    pub lower_bound: f64,
    /// Newton steps.
    pub newton: usize,
    /// Active-set changes: constraints brought into play and cones switching between
    /// inactive, boundary and apex.
    pub changes: usize,
    /// The active constraints at the answer.
    pub active: ActiveSet,
}

/// Solves a node program from `warm` (or from the constraints the equality-only optimum
/// violates); `None` when no verified answer is found (see the module doc).
pub(crate) fn solve(p: &ConicProgram, warm: Option<&ActiveSet>) -> Option<Answer> {
    solve_with(p, warm, Settings::DEFAULT)
}

/// [`solve`] with explicit limits.
pub(crate) fn solve_with(
    p: &ConicProgram,
    warm: Option<&ActiveSet>,
    set: Settings,
) -> Option<Answer> {
    let prog = NodeProgram::new(p)?;
    let eq = EqSolver::new(&prog)?;
    let mut work = Work::new(&prog, &eq)?;
    let keys = keys(p, &prog);
    let ncons = prog.cons.len();
    let violated: Vec<bool> = (0..ncons)
        .map(|ci| work.violation(ci, &work.s0) > 0.0)
        .collect();
    // The warm start (its constraints with their multipliers), then the cold one.
    let mut starts = Vec::new();
    if let (Some(w), Some(keys)) = (warm, &keys) {
        let (mut inu, mut lam) = (violated.clone(), vec![0.0; prog.rows]);
        for (ci, k) in keys.iter().enumerate() {
            let c = &prog.cons[ci];
            if let Some((_, l)) = w.keys.iter().find(|(wk, _)| wk == k) {
                inu[ci] = true;
                lam[c.row..c.row + c.dim].copy_from_slice(&l[..c.dim]);
            }
        }
        starts.push((inu, lam));
    }
    starts.push((violated, vec![0.0; prog.rows]));
    for (inu, mut lam) in starts {
        let Some(stats) = run(&mut work, inu, &mut lam, set) else {
            continue;
        };
        let Some((coeffs, cost, lower_bound)) = verify(p, &prog, &eq, &mut lam, work.j0) else {
            continue;
        };
        let active = ActiveSet {
            keys: keys.as_ref().map_or_else(Vec::new, |k| {
                (0..ncons)
                    .filter_map(|ci| {
                        let c = &prog.cons[ci];
                        let l = &lam[c.row..c.row + c.dim];
                        l.iter().any(|v| *v != 0.0).then(|| {
                            let mut v = [0.0; 4];
                            v[..c.dim].copy_from_slice(l);
                            (k[ci], v)
                        })
                    })
                    .collect()
            }),
        };
        return Some(Answer {
            coeffs,
            cost,
            lower_bound,
            newton: stats.0,
            changes: stats.1,
            active,
        });
    }
    None
}

/// The outer loop: Newton on the constraints in play (`inu`), then every constraint
/// outside that the point violates is brought in, until none is. `(Newton steps, changes
/// (piece switches and additions))`, `None` when a Newton solve fails or after
/// `set.max_changes` additions.
fn run(
    work: &mut Work,
    mut inu: Vec<bool>,
    lam: &mut [f64],
    set: Settings,
) -> Option<(usize, usize)> {
    let (mut newton, mut changes, mut additions) = (0, 0, 0);
    loop {
        if crate::numerics::deadline::passed() {
            return None;
        }
        let cons: Vec<usize> = (0..inu.len()).filter(|&ci| inu[ci]).collect();
        if !cons.is_empty() {
            let st = newton::solve_dual(work, &cons, lam, set.max_newton)?;
            newton += st.iterations;
            changes += st.switches;
        }
        let s = work.slack(lam);
        let add: Vec<usize> = (0..inu.len())
            .filter(|&ci| !inu[ci] && work.violation(ci, &s) > 0.0)
            .collect();
        if add.is_empty() {
            return Some((newton, changes));
        }
        debug(|| format!("in play {cons:?}: add {add:?}"));
        additions += 1;
        changes += add.len();
        if additions > set.max_changes {
            return None;
        }
        add.iter().for_each(|&ci| inu[ci] = true);
    }
}

/// Development trace (`AS_DEBUG=1`, tests only).
fn debug(f: impl FnOnce() -> String) {
    if cfg!(test) && std::env::var_os("AS_DEBUG").is_some() {
        eprintln!("active_set: {}", f());
    }
}

/// A slack outside its cone by more than `FEAS_TOL (1 + |s|)` is violated.
const FEAS_TOL: f64 = 1e-11;

/// The solve's data: the equality-only optimum's slacks and the columns of `M` formed so
/// far.
pub(super) struct Work<'a> {
    pub prog: &'a NodeProgram,
    eq: &'a EqSolver,
    /// `h - G z0`.
    pub s0: Vec<f64>,
    /// The equality-only optimum (scaled objective).
    pub j0: f64,
    /// Column `r` of `M = G K_eq^-1 G^T` once formed.
    pub mcol: Vec<Option<Vec<f64>>>,
    /// The constraint of each row.
    owner: Vec<usize>,
}

impl<'a> Work<'a> {
    fn new(prog: &'a NodeProgram, eq: &'a EqSolver) -> Option<Work<'a>> {
        let mut z0: Vec<f64> = prog.q.iter().map(|v| -v).collect();
        eq.solve(&mut z0);
        let j0 = prog.c0 + 0.5 * prog.q.iter().zip(&z0).map(|(a, b)| a * b).sum::<f64>();
        let mut s0 = vec![0.0; prog.rows];
        prog.g_mul(&z0, &mut s0);
        for c in &prog.cons {
            for i in 0..c.dim {
                s0[c.row + i] = c.h[i] - s0[c.row + i];
            }
        }
        let owner = prog
            .cons
            .iter()
            .enumerate()
            .flat_map(|(ci, c)| std::iter::repeat_n(ci, c.dim))
            .collect();
        (j0.is_finite() && s0.iter().all(|v| v.is_finite())).then(|| Work {
            prog,
            eq,
            s0,
            j0,
            mcol: vec![None; prog.rows],
            owner,
        })
    }

    /// Forms column `r` of `M` (one banded solve); `None` when it is not finite.
    pub(super) fn column(&mut self, r: usize) -> Option<()> {
        if self.mcol[r].is_some() {
            return Some(());
        }
        let prog = self.prog;
        let c = &prog.cons[self.owner[r]];
        let mut e = vec![0.0; prog.rows];
        e[r] = 1.0;
        let mut y = vec![0.0; prog.q.len()];
        // G^T e_r, then K_eq^-1 (G^T e_r), then G of that.
        prog.add_gt(&e, &mut y);
        debug_assert!(c.row <= r && r < c.row + c.dim);
        self.eq.solve(&mut y);
        let mut col = vec![0.0; prog.rows];
        prog.g_mul(&y, &mut col);
        if !col.iter().all(|v| v.is_finite()) {
            return None;
        }
        self.mcol[r] = Some(col);
        Some(())
    }

    /// `s0 + M lam` (over the formed columns: `lam` is zero elsewhere).
    pub(super) fn slack(&self, lam: &[f64]) -> Vec<f64> {
        let mut s = self.s0.clone();
        for (r, l) in lam.iter().enumerate() {
            if *l != 0.0 {
                let col = self.mcol[r]
                    .as_deref()
                    .expect("column of a nonzero multiplier");
                for (si, m) in s.iter_mut().zip(col) {
                    *si += l * m;
                }
            }
        }
        s
    }

    /// How far constraint `ci`'s slack in `s` is outside its cone beyond the tolerance
    /// (positive when violated).
    fn violation(&self, ci: usize, s: &[f64]) -> f64 {
        let c = &self.prog.cons[ci];
        let x = &s[c.row..c.row + c.dim];
        let (v, size) = if c.dim == 1 {
            (-x[0], x[0].abs())
        } else {
            let nb = (x[1] * x[1] + x[2] * x[2] + x[3] * x[3]).sqrt();
            (nb - x[0], nb.max(x[0].abs()))
        };
        v - FEAS_TOL * (1.0 + size)
    }
}

/// The sample of every constraint of `prog`, in order: the rows `NodeProgram` builds (per
/// corridor sample and axis the upper then the lower side, then the cones), skipping
/// constant ones it dropped. `None` when they cannot be matched (no warm start then).
fn keys(p: &ConicProgram, prog: &NodeProgram) -> Option<Vec<Key>> {
    let boxes = p.boxes.iter().flat_map(|b| {
        (0..3u8).flat_map(move |axis| {
            [true, false].map(|upper| {
                let key = Key::Box {
                    segment: b.segment,
                    tau: b.tau.to_bits(),
                    axis,
                    upper,
                };
                (key, b.segment, 1)
            })
        })
    });
    let cones = p.cones.iter().map(|c| {
        let key = Key::Cone {
            segment: c.segment,
            tau: c.tau.to_bits(),
            axis: c.axis.map(f64::to_bits),
            eta: c.eta.to_bits(),
        };
        (key, c.segment, if c.cos_half_angle > 0.0 { 4 } else { 1 })
    });
    let mut expected = boxes.chain(cones);
    prog.cons
        .iter()
        .map(|c| {
            expected
                .find(|&(_, seg, dim)| seg == c.seg && dim == c.dim)
                .map(|(k, _, _)| k)
        })
        .collect()
}

/// A verified answer: `(coeffs, cost, lower bound)`.
type Verified = (Vec<[[f64; 8]; 3]>, f64, f64);

/// The answer of multipliers `lam` (moved into the dual cone by rounding only), verified
/// as the banded method's: `(coeffs, cost, lower bound)` or `None`.
fn verify(
    p: &ConicProgram,
    prog: &NodeProgram,
    eq: &EqSolver,
    lam: &mut [f64],
    j0: f64,
) -> Option<Verified> {
    for c in &prog.cons {
        let l = &mut lam[c.row..c.row + c.dim];
        if c.dim == 1 {
            l[0] = l[0].max(0.0);
        } else {
            l[0] = l[0].max((l[1] * l[1] + l[2] * l[2] + l[3] * l[3]).sqrt());
        }
    }
    // z = -K_eq^-1 (q + G^T lam): the Lagrangian's minimiser, by one fresh solve.
    let mut z = prog.q.clone();
    prog.add_gt(lam, &mut z);
    z.iter_mut().for_each(|v| *v = -*v);
    eq.solve(&mut z);
    let knots = prog.knot_values(&z);
    let coeffs: Vec<[[f64; 8]; 3]> = p
        .durations
        .iter()
        .enumerate()
        .map(|(j, &t)| std::array::from_fn(|a| hermite_segment(knots[j][a], knots[j + 1][a], t)))
        .collect();
    let finite = coeffs.iter().flatten().flatten().all(|c| c.is_finite());
    if !finite || !conic::satisfies(p, &coeffs, VERIFY_TOL) {
        debug(|| "verification: constraints".into());
        return None;
    }
    let cost = conic::program_cost(p, &coeffs);
    let bound = banded_ipm::dual_bound(prog, lam, Some(eq))? / prog.to_cost;
    // Never below the equality-only optimum (the given hint or the one computed here).
    let floor = p.cost_hint.max(j0 / prog.to_cost);
    let tol = GAP_TOL * cost.abs().max(floor) + 1e-12;
    let ok = cost.is_finite() && (bound - cost).abs() <= tol && cost >= floor - tol;
    if !ok {
        debug(|| format!("verification: cost {cost:e} bound {bound:e} floor {floor:e}"));
    }
    ok.then_some((coeffs, cost, bound))
}
