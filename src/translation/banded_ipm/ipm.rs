//! Primal-dual interior-point iteration (Mehrotra predictor-corrector with Nesterov-Todd
//! scaling, the scheme of CVXOPT's `coneqp`) on a [`NodeProgram`]:
//! `min 1/2 z^T P z + q^T z  s.t.  G z + s = h, s in K`, with dual `lambda in K`.
//!
//! Each Newton system is reduced to `(P + G^T W^-2 G) dz = r`: `P` is block-tridiagonal over
//! the knots and every cone's `G_c^T W_c^-2 G_c` is one segment block, so the matrix is
//! block-tridiagonal and its block Cholesky factor costs O(segments); the two solves of an
//! iteration (predictor and corrector) reuse it.

use super::cones::{Scaling, add_identity, jordan, jordan_inv, max_step, min_eig, nt_scaling};
use super::dense::{DENSE_MAX_FREE, Dense, free_count};
use super::dual::{DUAL_MAX_ROWS, Dual, EqSolver, Reduced};
use super::kkt::{BlockLu, BlockTri};
use super::problem::NodeProgram;

/// Iteration limit (a well-scaled node program converges in 10-25).
const MAX_ITER: usize = 50;

/// Residuals not reduced five-fold over this many iterations: stalled.
const STALL_WINDOW: usize = 8;

/// Relative tolerance of the residuals and of the complementarity gap.
const EPS: f64 = 1e-9;

/// A point that stops making progress is still handed to the verification when its
/// residuals and gap are within this (relative).
const NEAR: f64 = 1e-7;

/// Iteration settings: [`Settings::FIRST`] before Clarabel, [`Settings::RESCUE`] after
/// every Clarabel attempt failed.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Settings {
    /// Iteration limit.
    pub max_iter: usize,
    /// Give up on stalled residuals (see [`STALL_WINDOW`]).
    pub stall_exit: bool,
    /// Smallest centring parameter sigma (Mehrotra's `(gap_a/gap)^3` is raised to it).
    pub sigma_min: f64,
    /// Fraction of the step to the cone boundary.
    pub step_fraction: f64,
}

impl Settings {
    /// The first attempt: fast, gives up early.
    pub(super) const FIRST: Settings = Settings {
        max_iter: MAX_ITER,
        stall_exit: true,
        sigma_min: 0.0,
        step_fraction: 0.99,
    };
    /// The rescue: more iterations, no stall exit, more centring, shorter steps.
    pub(super) const RESCUE: Settings = Settings {
        max_iter: 400,
        stall_exit: false,
        sigma_min: 0.05,
        step_fraction: 0.9,
    };
    /// The second rescue: strongly centred, short steps, many iterations.
    pub(super) const RESCUE_SLOW: Settings = Settings {
        max_iter: 1500,
        stall_exit: false,
        sigma_min: 0.3,
        step_fraction: 0.7,
    };
}

/// A converged primal-dual point.
pub(crate) struct IpmPoint {
    pub z: Vec<f64>,
    pub lam: Vec<f64>,
    pub iterations: usize,
    /// The equality KKT factor of the Woodbury form (reused by the dual bound).
    pub eq: Option<EqSolver>,
}

fn inf_norm(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// `x . y`, summed in order (the one dot product of the interior-point forms).
pub(super) fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.iter().zip(y).map(|(a, b)| a * b).sum()
}

/// Iterative-refinement steps per KKT solve.
const REFINE_STEPS: usize = 4;

/// The banded form of the Newton systems: `K = P + G^T W^-2 G` assembled and factorised
/// per iteration.
struct Banded<'a> {
    prog: &'a NodeProgram,
    k: BlockTri,
    chol: BlockLu,
    scratch: Vec<f64>,
    /// Scratch of [`Banded::direction`] over the rows (`t`, `u`, `G dz`).
    t: Vec<f64>,
    u: Vec<f64>,
    gdz: Vec<f64>,
    /// Scratch over z (`G^T u`, `P z`) and the dual residual of the last [`Form::eval`].
    gu: Vec<f64>,
    pz: Vec<f64>,
    rd: Vec<f64>,
}

/// The Woodbury form in the variables `z` (for an unsplit `K_eq`: window planes).
struct Woodbury<'a> {
    prog: &'a NodeProgram,
    d: Dual,
    /// `W t` of [`Woodbury::direction`], the dual residual and `P z` of the last eval.
    wt: Vec<f64>,
    rd: Vec<f64>,
    pz: Vec<f64>,
}

/// How the Newton systems are solved (see [`use_woodbury`]).
enum Form<'a> {
    Banded(Box<Banded<'a>>),
    Woodbury(Box<Woodbury<'a>>),
    /// In the coordinates `a` of `z = z0 + Y a` (see [`Reduced`]).
    Reduced(Box<Reduced>),
    /// In the free coordinates `y` of `x = x0 + N y` (see [`Dense`]).
    Dense(Box<Dense>),
}

/// A Newton direction (`dz` over the form's primal coordinates).
struct Dir {
    dz: Vec<f64>,
    dl: Vec<f64>,
    ds: Vec<f64>,
}

impl Dir {
    fn new(nz: usize, nr: usize) -> Dir {
        Dir {
            dz: vec![0.0; nz],
            dl: vec![0.0; nr],
            ds: vec![0.0; nr],
        }
    }
}

impl Banded<'_> {
    /// `K = P + sum G_c^T M_c^T M_c G_c` with `M_c` = `W_c^-1` (or the identity when `w` is
    /// `None`), factorised.
    fn factor(&mut self, w: Option<&[Scaling]>) -> bool {
        self.k.copy_from(&self.prog.p);
        for (ci, c) in self.prog.cons.iter().enumerate() {
            let width = c.g.len() / c.dim;
            let mut m = c.g.clone();
            if let Some(w) = w {
                let mut col = [0.0; 4];
                for j in 0..width {
                    for r in 0..c.dim {
                        col[r] = m[r * width + j];
                    }
                    w[ci].apply_inv(&mut col[..c.dim]);
                    for r in 0..c.dim {
                        m[r * width + j] = col[r];
                    }
                }
            }
            let s = &mut self.scratch;
            s.clear();
            s.resize(width * width, 0.0);
            for r in 0..c.dim {
                let row = &m[r * width..(r + 1) * width];
                for i in 0..width {
                    let ri = row[i];
                    if ri != 0.0 {
                        for j in 0..width {
                            s[i * width + j] += ri * row[j];
                        }
                    }
                }
            }
            self.k.add_segment(c.seg, s);
        }
        self.chol.factor(&self.k)
    }

    /// Newton direction for residuals `rp = G z + s - h`, `rd = P z + q + G^T lambda` (of
    /// the last [`Form::eval`]) and the scaled complementarity right-hand side `rc`
    /// (`lambda~ o (W^-1 ds + W dlambda) = rc`).
    fn direction(&mut self, w: &[Scaling], lt: &[f64], rp: &[f64], rc: &[f64], out: &mut Dir) {
        let Banded {
            prog,
            k,
            chol,
            t,
            u,
            gdz,
            gu,
            rd,
            ..
        } = self;
        let prog: &NodeProgram = prog;
        let sys = Newton {
            gt: |u: &[f64], out: &mut [f64]| {
                out.iter_mut().for_each(|v| *v = 0.0);
                prog.add_gt(u, out);
            },
            g: |z: &[f64], out: &mut [f64]| prog.g_mul(z, out),
            solve: |x: &mut [f64]| refine(x, |v| chol.solve(v), |v, out| k.mul(v, out)),
        };
        let scratch = (&mut t[..], &mut u[..], &mut gdz[..], &mut gu[..]);
        sys.direction(
            prog,
            (w, lt, rp, rc, &rd[..]),
            scratch,
            (&mut out.dz, &mut out.dl, &mut out.ds),
        );
    }

    /// `x <- K^-1 x` with up to [`REFINE_STEPS`] steps of iterative refinement on `K` (the
    /// factor loses accuracy as `W^-2` grows on the active cones).
    fn solve_refined(&self, x: &mut [f64]) {
        refine(x, |v| self.chol.solve(v), |v, out| self.k.mul(v, out));
    }
}

/// The linear algebra of one Newton direction in primal coordinates `x` (the banded and
/// the dense forms): `gt` (`out = G^T u`), `g` (`out = G x`) and `solve` (`x <- K^-1 x`,
/// `K = P + G^T W^-2 G` of the current scalings).
pub(super) struct Newton<Gt, G, S> {
    pub gt: Gt,
    pub g: G,
    pub solve: S,
}

/// Inputs of [`Newton::direction`]: the scalings, `lambda~`, `rp`, `rc` and `rd`.
pub(super) type DirInputs<'a> = (&'a [Scaling], &'a [f64], &'a [f64], &'a [f64], &'a [f64]);

/// Scratch of [`Newton::direction`]: `t`, `u`, `G dx` over the rows, `G^T u` over `x`.
pub(super) type DirScratch<'a> = (&'a mut [f64], &'a mut [f64], &'a mut [f64], &'a mut [f64]);

impl<Gt, G, S> Newton<Gt, G, S>
where
    Gt: Fn(&[f64], &mut [f64]),
    G: Fn(&[f64], &mut [f64]),
    S: Fn(&mut [f64]),
{
    /// `t_c = lambda~ \ rc`, `u_c = W^-1 (W^-1 rp_c + t_c)`, `K dx = -rd - G^T u`,
    /// `dlambda_c = W^-1 (W^-1 (G dx + rp) + t)`, `ds_c = W (t - W dlambda)`.
    pub(super) fn direction(
        &self,
        prog: &NodeProgram,
        (w, lt, rp, rc, rd): DirInputs,
        (t, u, gdz, gu): DirScratch,
        (dz, dl, ds): (&mut [f64], &mut [f64], &mut [f64]),
    ) {
        for (ci, c) in prog.cons.iter().enumerate() {
            let r = c.row..c.row + c.dim;
            jordan_inv(&lt[r.clone()], &rc[r.clone()], &mut t[r.clone()]);
            let mut v = [0.0; 4];
            v[..c.dim].copy_from_slice(&rp[r.clone()]);
            w[ci].apply_inv(&mut v[..c.dim]);
            for i in 0..c.dim {
                v[i] += t[c.row + i];
            }
            w[ci].apply_inv(&mut v[..c.dim]);
            u[r].copy_from_slice(&v[..c.dim]);
        }
        (self.gt)(u, gu);
        for ((a, b), g) in dz.iter_mut().zip(rd).zip(gu.iter()) {
            *a = -b - g;
        }
        (self.solve)(dz);
        (self.g)(dz, gdz);
        for (ci, c) in prog.cons.iter().enumerate() {
            let mut v = [0.0; 4];
            for i in 0..c.dim {
                v[i] = gdz[c.row + i] + rp[c.row + i];
            }
            let w = &w[ci];
            w.apply_inv(&mut v[..c.dim]);
            for i in 0..c.dim {
                v[i] += t[c.row + i];
            }
            w.apply_inv(&mut v[..c.dim]);
            dl[c.row..c.row + c.dim].copy_from_slice(&v[..c.dim]);
            let mut x = v;
            w.apply(&mut x[..c.dim]);
            for i in 0..c.dim {
                x[i] = t[c.row + i] - x[i];
            }
            w.apply(&mut x[..c.dim]);
            ds[c.row..c.row + c.dim].copy_from_slice(&x[..c.dim]);
        }
    }
}

/// `x <- K^-1 x` by `solve` (`x <- K^-1 x` approximately) with up to [`REFINE_STEPS`]
/// steps of iterative refinement on `mul` (`out = K v`).
pub(super) fn refine(x: &mut [f64], solve: impl Fn(&mut [f64]), mul: impl Fn(&[f64], &mut [f64])) {
    let b = x.to_vec();
    solve(x);
    let bn = inf_norm(&b).max(f64::MIN_POSITIVE);
    let mut r = vec![0.0; x.len()];
    let mut best = f64::INFINITY;
    let mut prev = x.to_vec();
    for _ in 0..=REFINE_STEPS {
        mul(x, &mut r);
        for (ri, bi) in r.iter_mut().zip(&b) {
            *ri = bi - *ri;
        }
        let rn = inf_norm(&r);
        if !(rn < best) {
            // The last step did not reduce the residual: keep the previous point.
            x.copy_from_slice(&prev);
            break;
        }
        best = rn;
        if rn <= 1e-14 * bn {
            break;
        }
        prev.copy_from_slice(x);
        solve(&mut r);
        for (xi, ri) in x.iter_mut().zip(&r) {
            *xi += ri;
        }
    }
}

impl Woodbury<'_> {
    /// [`Banded::direction`] in the augmented form `[[K_eq, G^T], [G, -W^2]] [dz; dl] =
    /// [-rd; -rp - W t]` (`t = lambda~ \ rc`), by the Schur complement on `K_eq`:
    /// `(W^2 + G Y) dl = G K_eq^-1 (-rd) + rp + W t`, `dz = K_eq^-1 (-rd) - Y dl`,
    /// `ds = W t - W^2 dl`. The multipliers come from the dense solve, not from `W^-2 G dz`
    /// (which amplifies the rounding of `dz` on the active cones).
    fn direction(&mut self, w: &[Scaling], lt: &[f64], rp: &[f64], rc: &[f64], out: &mut Dir) {
        let prog = self.prog;
        let wt = &mut self.wt;
        for (ci, c) in prog.cons.iter().enumerate() {
            let r = c.row..c.row + c.dim;
            jordan_inv(&lt[r.clone()], &rc[r.clone()], &mut wt[r.clone()]);
            w[ci].apply(&mut wt[r]);
        }
        for (a, b) in out.dz.iter_mut().zip(&self.rd) {
            *a = -b;
        }
        let wt = &self.wt;
        self.d
            .solve_augmented(prog, &mut out.dz, &mut out.dl, |i| rp[i] + wt[i]);
        for (ci, c) in prog.cons.iter().enumerate() {
            let r = c.row..c.row + c.dim;
            let mut v = [0.0; 4];
            v[..c.dim].copy_from_slice(&out.dl[r.clone()]);
            w[ci].apply(&mut v[..c.dim]);
            w[ci].apply(&mut v[..c.dim]);
            for i in 0..c.dim {
                out.ds[c.row + i] = wt[c.row + i] - v[i];
            }
        }
    }
}

/// `rd = P z + q + G^T lambda` and `pz = P z`; returns `(|rd|_inf, objective)`.
fn eval_z(
    prog: &NodeProgram,
    z: &[f64],
    lam: &[f64],
    pz: &mut [f64],
    rd: &mut [f64],
) -> (f64, f64) {
    prog.p.mul(z, pz);
    for ((r, p), q) in rd.iter_mut().zip(pz.iter()).zip(&prog.q) {
        *r = p + q;
    }
    prog.add_gt(lam, rd);
    let pobj = 0.5 * dot(z, pz) + dot(&prog.q, z) + prog.c0;
    (inf_norm(rd), pobj)
}

impl Form<'_> {
    /// The start `z = argmin 1/2 z'Pz + q'z + 1/2 |G z - h|^2` (in the form's coordinates);
    /// `None` when its matrix is singular.
    fn start(&mut self, prog: &NodeProgram, h: &[f64]) -> Option<Vec<f64>> {
        match self {
            Form::Banded(b) => {
                if !b.factor(None) {
                    return None;
                }
                let mut z: Vec<f64> = prog.q.iter().map(|v| -v).collect();
                prog.add_gt(h, &mut z);
                b.solve_refined(&mut z);
                Some(z)
            }
            Form::Woodbury(wb) => {
                if !wb.d.factor(prog, None) {
                    return None;
                }
                let mut z: Vec<f64> = prog.q.iter().map(|v| -v).collect();
                prog.add_gt(h, &mut z);
                // K = P + G^T G (W = I at the start).
                let mul = |x: &[f64], out: &mut [f64]| {
                    prog.p.mul(x, out);
                    let mut gx = vec![0.0; prog.rows];
                    prog.g_mul(x, &mut gx);
                    prog.add_gt(&gx, out);
                };
                refine(&mut z, |v| wb.d.solve(prog, v), mul);
                Some(z)
            }
            Form::Reduced(r) => r.start(prog, h),
            Form::Dense(d) => d.start(prog, h),
        }
    }

    /// `gz = G z`; returns `(|rd|_inf, objective)`, `rd = P z + q + G^T lambda`.
    fn eval(&mut self, prog: &NodeProgram, z: &[f64], lam: &[f64], gz: &mut [f64]) -> (f64, f64) {
        match self {
            Form::Banded(b) => {
                prog.g_mul(z, gz);
                eval_z(prog, z, lam, &mut b.pz, &mut b.rd)
            }
            Form::Woodbury(wb) => {
                prog.g_mul(z, gz);
                eval_z(prog, z, lam, &mut wb.pz, &mut wb.rd)
            }
            Form::Reduced(r) => r.eval(prog, z, lam, gz),
            Form::Dense(d) => d.eval(z, lam, gz),
        }
    }

    /// Factorises the Newton matrix of the scalings `w`.
    fn factor(&mut self, prog: &NodeProgram, w: &[Scaling]) -> bool {
        match self {
            Form::Banded(b) => b.factor(Some(w)),
            Form::Woodbury(wb) => wb.d.factor(prog, Some(w)),
            Form::Reduced(r) => r.factor(prog, w),
            Form::Dense(d) => d.factor(prog, w),
        }
    }

    /// The Newton direction at the point of the last [`Form::eval`] (see
    /// [`Banded::direction`]).
    fn direction(
        &mut self,
        prog: &NodeProgram,
        w: &[Scaling],
        lt: &[f64],
        rp: &[f64],
        rc: &[f64],
        out: &mut Dir,
    ) {
        match self {
            Form::Banded(b) => b.direction(w, lt, rp, rc, out),
            Form::Woodbury(wb) => wb.direction(w, lt, rp, rc, out),
            Form::Reduced(r) => {
                r.direction(prog, w, lt, rp, rc, (&mut out.dz, &mut out.dl, &mut out.ds))
            }
            Form::Dense(d) => d.direction(
                prog,
                (w, lt, rp, rc),
                (&mut out.dz, &mut out.dl, &mut out.ds),
            ),
        }
    }
}

/// Largest step keeping `s + a ds` and `lambda + a dl` in their cones.
fn step(prog: &NodeProgram, s: &[f64], ds: &[f64], l: &[f64], dl: &[f64]) -> f64 {
    let mut a = f64::INFINITY;
    for c in &prog.cons {
        let r = c.row..c.row + c.dim;
        a = a
            .min(max_step(&s[r.clone()], &ds[r.clone()]))
            .min(max_step(&l[r.clone()], &dl[r]));
    }
    a
}

/// Moves `x` strictly inside the cones when it is not (`x + (1 + t) e`, `t` the largest
/// violation), as CVXOPT's starting point.
fn shift_inside(prog: &NodeProgram, x: &mut [f64]) {
    let t = prog
        .cons
        .iter()
        .map(|c| -min_eig(&x[c.row..c.row + c.dim]))
        .fold(f64::NEG_INFINITY, f64::max);
    if t >= -1e-8 * inf_norm(x).max(1.0) {
        for c in &prog.cons {
            add_identity(&mut x[c.row..c.row + c.dim], 1.0 + t);
        }
    }
}

/// Cost model of the two forms of the Newton systems: the Woodbury form factorises a dense
/// matrix of the constraint rows (`rows^3 / 6` per iteration), the banded form one block
/// chain of blocks up to 15 per knot. Measured at 16 cones (64 rows): the banded form is
/// the faster one on 4 segments, the Woodbury form from 8 segments on.
fn use_woodbury(prog: &NodeProgram) -> bool {
    prog.rows <= DUAL_MAX_ROWS && prog.rows <= WOODBURY_ROWS_PER_KNOT * prog.p.nb.len()
}

/// See [`use_woodbury`].
const WOODBURY_ROWS_PER_KNOT: usize = 12;

/// Runs the interior-point method; `None` when it does not converge (infeasible programs
/// included: infeasibility is left to Clarabel's certificate).
pub(crate) fn solve(prog: &NodeProgram, set: Settings) -> Option<IpmPoint> {
    let woodbury = use_woodbury(prog);
    if !woodbury
        && use_dense(prog)
        && let Some(point) = solve_dense(prog, set)
    {
        return Some(point);
    }
    solve_as(prog, set, woodbury)
}

/// [`solve`] in the dense form; `None` also when the form declines the program (see
/// [`Dense::new`]).
pub(super) fn solve_dense(prog: &NodeProgram, set: Settings) -> Option<IpmPoint> {
    finish(prog, Form::Dense(Box::new(Dense::new(prog)?)), set)
}

/// The dense form (see [`Dense`]) where the banded form would be used and the program has
/// at most [`DENSE_MAX_FREE`] free coordinates (a few segments): measured at 4 segments
/// with 16 cones (64 rows, 15 free coordinates) the node solve took 2.3x less time than in
/// the banded form (same iterations).
fn use_dense(prog: &NodeProgram) -> bool {
    prog.rows > 0 && free_count(prog) <= DENSE_MAX_FREE
}

/// [`solve`] in the Woodbury form (`woodbury`: reduced when `K_eq` splits into axis chains)
/// or the banded form.
pub(super) fn solve_as(prog: &NodeProgram, set: Settings, woodbury: bool) -> Option<IpmPoint> {
    let nr = prog.rows;
    let nz = prog.p.size();
    let banded = || {
        Form::Banded(Box::new(Banded {
            prog,
            k: prog.p.clone(),
            chol: BlockLu::new(&prog.p),
            scratch: Vec::new(),
            t: vec![0.0; nr],
            u: vec![0.0; nr],
            gdz: vec![0.0; nr],
            gu: vec![0.0; nz],
            pz: vec![0.0; nz],
            rd: vec![0.0; nz],
        }))
    };
    let form = match woodbury.then(|| Dual::new(prog)).flatten() {
        Some(d) if d.split() => Form::Reduced(Box::new(Reduced::new(prog, d))),
        Some(d) => Form::Woodbury(Box::new(Woodbury {
            prog,
            d,
            wt: vec![0.0; nr],
            rd: vec![0.0; nz],
            pz: vec![0.0; nz],
        })),
        None => banded(),
    };
    finish(prog, form, set)
}

/// Runs the iteration in `form` and maps its point back to `z`.
fn finish(prog: &NodeProgram, mut form: Form, set: Settings) -> Option<IpmPoint> {
    let r = run(prog, &mut form, set);
    let (x, lam, iterations) = r?;
    let (z, eq) = match form {
        Form::Banded(_) => (x, None),
        Form::Woodbury(wb) => (x, Some(wb.d.into_eq())),
        Form::Reduced(r) => (r.primal(&x), Some(r.into_eq())),
        Form::Dense(d) => (d.primal(prog, &x), None),
    };
    Some(IpmPoint {
        z,
        lam,
        iterations,
        eq,
    })
}

/// The iteration: `(z, lambda, iterations)` of a converged point (`z` in the form's
/// coordinates).
// Kept whole: termination, predictor, corrector and step all exit via `stop` on loop state.
fn run(prog: &NodeProgram, form: &mut Form, set: Settings) -> Option<(Vec<f64>, Vec<f64>, usize)> {
    let nr = prog.rows;
    let h: Vec<f64> = prog
        .cons
        .iter()
        .flat_map(|c| c.h[..c.dim].to_vec())
        .collect();
    // Start: z = argmin 1/2 z'Pz + q'z + 1/2 |G z - h|^2, s = h - G z, lambda = -s, shifted.
    let mut z = form.start(prog, &h)?;
    let nz = z.len();
    if nr == 0 {
        return Some((z, Vec::new(), 0));
    }
    let mut gz = vec![0.0; nr];
    form.eval(prog, &z, &vec![0.0; nr], &mut gz);
    let mut s: Vec<f64> = (0..nr).map(|i| h[i] - gz[i]).collect();
    let mut lam: Vec<f64> = s.iter().map(|v| -v).collect();
    shift_inside(prog, &mut s);
    shift_inside(prog, &mut lam);
    let degree = prog.cons.len() as f64;
    let (hn, qn) = (inf_norm(&h).max(1.0), inf_norm(&prog.q).max(1.0));
    let mut history = Vec::with_capacity(set.max_iter);
    let (mut rp, mut rc) = (vec![0.0; nr], vec![0.0; nr]);
    let (mut pred, mut dir) = (Dir::new(nz, nr), Dir::new(nz, nr));
    let mut w: Vec<Scaling> = Vec::with_capacity(prog.cons.len());
    // Scaled point `lambda~ = W^-1 s = W lambda`.
    let mut lt = vec![0.0; nr];
    for it in 0..set.max_iter {
        if crate::numerics::deadline::passed() {
            return None; // the search's time limit (see numerics::deadline)
        }
        let (rdn, pobj) = form.eval(prog, &z, &lam, &mut gz);
        for i in 0..nr {
            rp[i] = gz[i] + s[i] - h[i];
        }
        let gap = dot(&s, &lam);
        if !(gap.is_finite() && pobj.is_finite()) {
            return None;
        }
        let (erp, erd, egap) = (inf_norm(&rp) / hn, rdn / qn, gap / pobj.abs().max(1.0));
        let near = erp <= NEAR && erd <= NEAR && egap <= NEAR;
        let stop = |z: Vec<f64>, lam: Vec<f64>, ok: bool| ok.then_some((z, lam, it));
        if erp <= EPS && erd <= EPS && egap <= EPS {
            return stop(z, lam, true);
        }
        // Stalled residuals (typically an infeasible program, left to Clarabel's
        // certificate): give up early rather than at the iteration limit.
        let res = erp.max(erd);
        if set.stall_exit && it >= STALL_WINDOW && !near && res > 0.2 * history[it - STALL_WINDOW] {
            return None;
        }
        history.push(res);
        w.clear();
        for c in &prog.cons {
            let r = c.row..c.row + c.dim;
            let Some(sc) = nt_scaling(&s[r.clone()], &lam[r.clone()]) else {
                return stop(z, lam, near);
            };
            let mut l = [0.0; 4];
            l[..c.dim].copy_from_slice(&s[r.clone()]);
            sc.apply_inv(&mut l[..c.dim]);
            lt[r].copy_from_slice(&l[..c.dim]);
            w.push(sc);
        }
        if !form.factor(prog, &w) {
            if crate::numerics::deadline::passed() {
                return None; // the factorisation stopped at the deadline (kkt::BlockLu)
            }
            return stop(z, lam, near);
        }
        // Predictor: rc = -lambda~ o lambda~.
        for c in &prog.cons {
            let r = c.row..c.row + c.dim;
            jordan(&lt[r.clone()], &lt[r.clone()], &mut rc[r.clone()]);
        }
        rc.iter_mut().for_each(|v| *v = -*v);
        form.direction(prog, &w, &lt, &rp, &rc, &mut pred);
        let (dsa, dla) = (&pred.ds, &pred.dl);
        let aa = step(prog, &s, dsa, &lam, dla).min(1.0);
        let gap_a: f64 = (0..nr)
            .map(|i| (s[i] + aa * dsa[i]) * (lam[i] + aa * dla[i]))
            .sum();
        let sigma = (gap_a / gap).clamp(0.0, 1.0).powi(3).max(set.sigma_min);
        let mu = gap / degree;
        // Corrector: rc -= (W^-1 ds_a) o (W dl_a) - sigma mu e.
        for (ci, c) in prog.cons.iter().enumerate() {
            let r = c.row..c.row + c.dim;
            let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
            a[..c.dim].copy_from_slice(&dsa[r.clone()]);
            b[..c.dim].copy_from_slice(&dla[r.clone()]);
            w[ci].apply_inv(&mut a[..c.dim]);
            w[ci].apply(&mut b[..c.dim]);
            let mut p = [0.0; 4];
            jordan(&a[..c.dim], &b[..c.dim], &mut p[..c.dim]);
            for i in 0..c.dim {
                rc[c.row + i] -= p[i];
            }
            add_identity(&mut rc[r], sigma * mu);
        }
        if crate::numerics::deadline::passed() {
            return None; // between the two directions (each O(segments))
        }
        form.direction(prog, &w, &lt, &rp, &rc, &mut dir);
        let (dz, dl, ds) = (&dir.dz, &dir.dl, &dir.ds);
        let alpha = (set.step_fraction * step(prog, &s, ds, &lam, dl)).min(1.0);
        if !(alpha > 1e-12) {
            return stop(z, lam, near);
        }
        for i in 0..nz {
            z[i] += alpha * dz[i];
        }
        for i in 0..nr {
            s[i] += alpha * ds[i];
            lam[i] += alpha * dl[i];
        }
    }
    None
}
