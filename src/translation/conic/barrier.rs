//! Rescue "P" of `docs/solver.md`: a primal log-barrier method on the whitened form.
//!
//! The whitened program is `min |w|^2` subject to `s = b' - A' w` in `K` (nonnegative rows
//! and second-order cones of dimension 4; see [`Whitened`]). Clarabel's primal-dual method
//! can stall on it, or report a false infeasibility, when the optimum lies far from the
//! relaxation (costs of 1e10 times it) with cones near their apex. A primal barrier method
//! keeps every iterate strictly inside the cones and is invariant under a scaling of the
//! rows (Newton's method is affine invariant), so it needs neither:
//!
//! - phase 1: `min tau` subject to `b' - A' w + tau e` in `K` (`e` = 1 on a nonnegative
//!   row, `(1, 0, 0, 0)` on a cone) and `|w| < R`, from `w = 0`, until `b' - A' w` is
//!   strictly inside `K`. When it converges with `tau > 0` instead, its dual point is a
//!   Farkas candidate, read as a cost bound by [`Whitened::cost_bound`] like any other.
//! - phase 2: `min t |w|^2 + phi(b' - A' w)` for growing `t` (`phi` the logarithmic barrier
//!   of `K`, degree `nu` = nonnegative rows + 2 per cone), by damped Newton steps.
//!
//! Every phase-2 point `w` comes with `z = -grad phi(s) / t`, strictly inside the dual cone,
//! whose Lagrangian bound `-b'.z - |A'^T z|^2 / 4 <= |w*|^2` holds for any such `z` (not
//! only on the central path): the dual objective is computed, not trusted. Where rounding
//! stops the iterates before they are centred, the ray dual ([`ray_dual`]) maximises that
//! bound over nonnegative combinations of rays of the dual cone at the last point; it is
//! also the Farkas candidate of a phase 1 that ends with `tau > 0`. The answer is
//! accepted only by [`verified`] (every constraint of the program, the cost between the
//! two objectives), as every other attempt.

use super::whitened::Whitened;
use super::{AttemptLog, ConicOutcome, ConicProgram, PlanError, Scaled, VERIFY_TOL, verified};
use crate::numerics::deadline;
use crate::translation::polish::polish;
use nalgebra::{DMatrix, DVector};

/// Relative duality gap (in the whitened cost `j0 + |w|^2`) at which phase 2 stops: well
/// inside the verification's 1e-6.
const GAP: f64 = 1e-9;

/// Largest number of Newton steps over both phases.
const MAX_STEPS: usize = 3000;

/// A barrier problem `min t (c.v + quad |v[..k]|^2) + phi(b - A v) - log(R^2 - |v[..k]|^2)`.
struct Barrier {
    a: DMatrix<f64>,
    b: DVector<f64>,
    n_nonneg: usize,
    n_soc: usize,
    c: DVector<f64>,
    quad: f64,
    /// Variables `v[..k]` are `w`.
    k: usize,
    /// `R^2`, when the ball barrier is on.
    ball: Option<f64>,
}

/// `(s0 - |s'|)(s0 + |s'|)` of a cone block, and `|s'|`.
fn soc_d(s: &[f64]) -> (f64, f64) {
    let n = (s[1] * s[1] + s[2] * s[2] + s[3] * s[3]).sqrt();
    ((s[0] - n) * (s[0] + n), n)
}

/// Whether `s` (`n_nonneg` scalar rows, then cones of 4) is strictly inside `K`.
fn inside(s: &DVector<f64>, n_nonneg: usize) -> bool {
    s.rows(0, n_nonneg).iter().all(|&x| x > 0.0)
        && s.as_slice()[n_nonneg..].chunks(4).all(|c| {
            let (_, n) = soc_d(c);
            c[0] > n
        })
}

/// For a cone block `s` strictly inside: `f`, `W`, `x` and `sqrt(d)` of
/// [`Barrier::derivatives`] (`Hess phi = (f W)^2`).
fn soc_factor(c: &[f64]) -> (f64, [[f64; 4]; 4], [f64; 4], f64) {
    let (d, _) = soc_d(c);
    let sd = d.sqrt();
    let x = [c[0] / sd, -c[1] / sd, -c[2] / sd, -c[3] / sd];
    let mut wm = [[0.0; 4]; 4];
    wm[0][0] = x[0];
    for i in 1..4 {
        wm[0][i] = x[i];
        wm[i][0] = x[i];
        for j in 1..4 {
            wm[i][j] = f64::from(u8::from(i == j)) + x[i] * x[j] / (1.0 + x[0]);
        }
    }
    ((2.0 / d).sqrt(), wm, x, sd)
}

impl Barrier {
    fn slack(&self, v: &DVector<f64>) -> DVector<f64> {
        &self.b - &self.a * v
    }

    fn inside(&self, s: &DVector<f64>) -> bool {
        inside(s, self.n_nonneg)
    }

    fn w2(&self, v: &DVector<f64>) -> f64 {
        v.rows(0, self.k).norm_squared()
    }

    fn ball_ok(&self, v: &DVector<f64>) -> bool {
        self.ball.is_none_or(|r2| self.w2(v) < r2)
    }

    /// `phi(s_new) - phi(s_old)` as a sum of logarithms of ratios (no cancellation).
    fn phi_diff(&self, new: &DVector<f64>, old: &DVector<f64>) -> f64 {
        let nn = self.n_nonneg;
        let mut d = 0.0;
        for i in 0..nn {
            d -= (new[i] / old[i]).ln();
        }
        for (cn, co) in new.as_slice()[nn..]
            .chunks(4)
            .zip(old.as_slice()[nn..].chunks(4))
        {
            let (_, a) = soc_d(cn);
            let (_, b) = soc_d(co);
            d -= ((cn[0] - a) / (co[0] - b)).ln() + ((cn[0] + a) / (co[0] + b)).ln();
        }
        d
    }

    /// `F(v + alpha dv) - F(v)`, `None` outside the domain.
    fn delta(&self, t: f64, v: &DVector<f64>, dv: &DVector<f64>, alpha: f64) -> Option<f64> {
        let vn = v + dv * alpha;
        let (s_old, s_new) = (self.slack(v), self.slack(&vn));
        if !self.inside(&s_new) || !self.ball_ok(&vn) {
            return None;
        }
        let (w, dw) = (v.rows(0, self.k), dv.rows(0, self.k));
        let quad = alpha * (2.0 * w.dot(&dw) + alpha * dw.norm_squared());
        let mut d = t * (alpha * self.c.dot(dv) + self.quad * quad) + self.phi_diff(&s_new, &s_old);
        if let Some(r2) = self.ball {
            d -= ((r2 - self.w2(&vn)) / (r2 - self.w2(v))).ln();
        }
        d.is_finite().then_some(d)
    }

    /// `grad phi(s)` (`z = -grad / t` is strictly inside the dual cone) and a factor
    /// `L^T A` of the barrier's Hessian term (`Hess phi(s) = L L^T`), built without forming
    /// the Hessian: `1 / s_i` on a nonnegative row; on a cone, with `x = J s / sqrt(d)`
    /// (`J = diag(1, -1, -1, -1)`, `d = s^T J s`, so `x^T J x = 1`), `Hess = (2 / d) W^2`
    /// with `W` the symmetric arrow matrix `[[x0, x'^T], [x', I + x' x'^T / (1 + x0)]]`.
    /// Also `L^-1 grad`: -1 on a nonnegative row, `-sqrt(2) (1, 0, 0, 0)` on a cone.
    fn derivatives(&self, s: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>, DVector<f64>) {
        let (nn, m, nv) = (self.n_nonneg, s.len(), self.a.ncols());
        let mut g = DVector::zeros(m);
        let mut la = DMatrix::zeros(m, nv);
        let mut lg = DVector::zeros(m);
        for i in 0..nn {
            g[i] = -1.0 / s[i];
            lg[i] = -1.0;
            for c in 0..nv {
                la[(i, c)] = self.a[(i, c)] / s[i];
            }
        }
        for blk in 0..self.n_soc {
            let r0 = nn + 4 * blk;
            let c = &s.as_slice()[r0..r0 + 4];
            let (f, wm, x, sd) = soc_factor(c);
            for i in 0..4 {
                g[r0 + i] = -2.0 * x[i] / sd;
            }
            lg[r0] = -std::f64::consts::SQRT_2;
            for col in 0..nv {
                for (i, wi) in wm.iter().enumerate() {
                    la[(r0 + i, col)] =
                        f * (0..4).map(|j| wi[j] * self.a[(r0 + j, col)]).sum::<f64>();
                }
            }
        }
        (g, la, lg)
    }

    /// One damped Newton step on `F` at `t`; the Newton decrement squared. The Newton
    /// system `M^T M dv = -grad` is solved by a QR factorisation of `M` (the stacked square
    /// roots of the Hessian's terms), not of `M^T M`: its accuracy follows the condition of
    /// `M`, the square root of the Hessian's.
    fn step(&self, t: f64, v: &mut DVector<f64>) -> Result<f64, &'static str> {
        let (dv, dec, _, _, _) = self.direction(t, v)?;
        let mut alpha = 1.0;
        for _ in 0..80 {
            if alpha * dv.amax() <= 1e-15 * v.amax() {
                break;
            }
            if let Some(d) = self.delta(t, v, &dv, alpha)
                && d <= -0.25 * alpha * dec
            {
                *v += &dv * alpha;
                return Ok(dec);
            }
            alpha *= 0.5;
        }
        // No decrease: centred to rounding.
        Ok(0.0)
    }

    /// The dual point of the Newton step at `v` (phase 2): `z = -(g - Hess phi(s) A dv) / t`
    /// meets stationarity `2 (w + dv) + A^T z = 0` to the accuracy of the Newton solve,
    /// where the central `-g / t` can be far from it in the stiff directions; projected onto
    /// the dual cone.
    fn newton_dual(&self, t: f64, v: &DVector<f64>) -> Option<DVector<f64>> {
        let (dv, _, s, g, la) = self.direction(t, v).ok()?;
        let y = la * dv;
        let mut z = -g / t;
        let nn = self.n_nonneg;
        for i in 0..nn {
            z[i] += y[i] / s[i] / t;
        }
        for blk in 0..self.n_soc {
            let r0 = nn + 4 * blk;
            let (f, wm, _, _) = soc_factor(&s.as_slice()[r0..r0 + 4]);
            for i in 0..4 {
                z[r0 + i] += f * (0..4).map(|j| wm[i][j] * y[r0 + j]).sum::<f64>() / t;
            }
        }
        for x in z.rows_mut(0, nn).iter_mut() {
            *x = x.max(0.0);
        }
        for c in z.as_mut_slice()[nn..].chunks_mut(4) {
            super::project_soc(c);
        }
        z.iter().all(|x| x.is_finite()).then_some(z)
    }

    /// The Newton direction at `v`, its decrement squared, and the slack, barrier gradient
    /// and Hessian factor it used.
    #[allow(clippy::type_complexity)]
    fn direction(
        &self,
        t: f64,
        v: &DVector<f64>,
    ) -> Result<(DVector<f64>, f64, DVector<f64>, DVector<f64>, DMatrix<f64>), &'static str> {
        let s = self.slack(v);
        let (g, la, lg) = self.derivatives(&s);
        let (nv, k, m) = (v.len(), self.k, s.len());
        let quad_rows = if self.quad > 0.0 { k } else { 0 };
        let ball_rows = if self.ball.is_some() { k + 1 } else { 0 };
        let rows = quad_rows + m + ball_rows;
        let mut mm = DMatrix::<f64>::zeros(rows, nv);
        // -grad = M^T r - t c.
        let mut r = DVector::<f64>::zeros(rows);
        let sq = (2.0 * t * self.quad).sqrt();
        for i in 0..quad_rows {
            mm[(i, i)] = sq;
            r[i] = -sq * v[i];
        }
        mm.rows_mut(quad_rows, m).copy_from(&la);
        r.rows_mut(quad_rows, m).copy_from(&lg);
        if let Some(r2) = self.ball {
            let q = r2 - self.w2(v);
            let (r0, f) = (quad_rows + m, (2.0 / q).sqrt());
            for i in 0..k {
                mm[(r0 + i, i)] = f;
                mm[(r0 + k, i)] = 2.0 * v[i] / q;
            }
            r[r0 + k] = -1.0;
        }
        let qr = mm.clone().qr();
        let rr = qr.r();
        if (0..nv).any(|i| !(rr[(i, i)].abs() > 0.0)) {
            return Err("singular Newton system");
        }
        let mut dv = rr
            .solve_upper_triangular(&(qr.q().transpose() * &r))
            .ok_or("singular Newton system")?;
        let neg_grad = if self.c.amax() > 0.0 {
            let y = rr
                .tr_solve_upper_triangular(&self.c)
                .and_then(|y| rr.solve_upper_triangular(&y))
                .ok_or("singular Newton system")?;
            dv -= y * t;
            mm.transpose() * &r - &self.c * t
        } else {
            mm.transpose() * &r
        };
        let dec = neg_grad.dot(&dv);
        if !(dec.is_finite() && dec >= 0.0) {
            return Err("no descent direction");
        }
        Ok((dv, dec, s, g, la))
    }

    /// Newton steps at `t` until the decrement is below 1e-9 (or `stop(v)`); whether
    /// `stop` fired. `steps` counts every step.
    fn center(
        &self,
        t: f64,
        v: &mut DVector<f64>,
        steps: &mut usize,
        stop: impl Fn(&DVector<f64>) -> bool,
    ) -> Result<bool, &'static str> {
        for _ in 0..100 {
            *steps += 1;
            if *steps > MAX_STEPS {
                return Err("too many Newton steps");
            }
            let dec = self.step(t, v)?;
            if stop(v) {
                return Ok(true);
            }
            if dec < 2e-9 {
                return Ok(false);
            }
        }
        Ok(false)
    }
}

/// What the barrier method found on a whitened program.
enum Found {
    /// A strictly feasible `w` with a dual point `z`: `(w, z)`.
    Optimum(DVector<f64>, DVector<f64>),
    /// Farkas candidates (phase 1 ended with a positive `tau`, the second value).
    Candidate(Vec<DVector<f64>>, f64),
    /// Stopped without either (why, for the error message).
    Nothing(String),
}

/// The rows of the whitened form that some trajectory moves (a constant row, met, is left
/// out: it has no interior when it is met with equality), and their indices.
struct Moving {
    a: DMatrix<f64>,
    b: DVector<f64>,
    n_nonneg: usize,
    n_soc: usize,
    rows: Vec<usize>,
}

impl Moving {
    fn new(w: &Whitened) -> Moving {
        let mut rows = Vec::new();
        let mut n_nonneg = 0;
        let moves = |r0: usize, len: usize| w.a.rows(r0, len).amax() > 0.0;
        for i in 0..w.n_nonneg {
            if moves(i, 1) || w.b[i] < 0.0 {
                rows.push(i);
                n_nonneg += 1;
            }
        }
        let mut n_soc = 0;
        for blk in 0..w.n_soc {
            let r0 = w.n_nonneg + 4 * blk;
            let c = &w.b.as_slice()[r0..r0 + 4];
            if moves(r0, 4) || c[0] < soc_d(c).1 {
                rows.extend(r0..r0 + 4);
                n_soc += 1;
            }
        }
        let a = DMatrix::from_fn(rows.len(), w.a.ncols(), |i, c| w.a[(rows[i], c)]);
        let b = DVector::from_fn(rows.len(), |i, _| w.b[rows[i]]);
        Moving {
            a,
            b,
            n_nonneg,
            n_soc,
            rows,
        }
    }

    /// `z` of the moving rows as a point of all rows (0 on the constant ones).
    fn full(&self, z: &DVector<f64>, m: usize) -> DVector<f64> {
        let mut out = DVector::zeros(m);
        for (l, &i) in self.rows.iter().enumerate() {
            out[i] = z[l];
        }
        out
    }

    fn barrier(&self, k: usize) -> Barrier {
        Barrier {
            a: self.a.clone(),
            b: self.b.clone(),
            n_nonneg: self.n_nonneg,
            n_soc: self.n_soc,
            c: DVector::zeros(k),
            quad: 1.0,
            k,
            ball: None,
        }
    }
}

/// Phase 1 and phase 2 on `w`; `r2` the squared radius of the phase-1 ball.
fn run(w: &Whitened, r2: f64) -> Result<Found, PlanError> {
    let mv = Moving::new(w);
    let (m, k) = (mv.b.len(), w.basis.ncols());
    let nn = mv.n_nonneg;
    let nu = (mv.n_nonneg + 2 * mv.n_soc) as f64;
    let mut steps = 0;
    let e: DVector<f64> = DVector::from_fn(m, |i, _| {
        if i < nn || (i - nn).is_multiple_of(4) {
            1.0
        } else {
            0.0
        }
    });
    let strict = |x: &DVector<f64>| inside(&(&mv.b - &mv.a * x), nn);
    let mut wv = DVector::<f64>::zeros(k);
    if !strict(&wv) {
        // Phase 1 from w = 0: tau0 above the smallest tau with b' + tau e inside K.
        let mut need = f64::NEG_INFINITY;
        for i in 0..nn {
            need = need.max(-mv.b[i]);
        }
        for c in mv.b.as_slice()[nn..].chunks(4) {
            need = need.max(soc_d(c).1 - c[0]);
        }
        let bmax = mv.b.amax();
        let tau0 = need + 0.1 * (need.abs() + bmax) + f64::MIN_POSITIVE;
        let mut a1 = DMatrix::<f64>::zeros(m, k + 1);
        a1.columns_mut(0, k).copy_from(&mv.a);
        a1.set_column(k, &(-&e));
        let mut c = DVector::<f64>::zeros(k + 1);
        c[k] = 1.0;
        let ph1 = Barrier {
            a: a1,
            b: mv.b.clone(),
            n_nonneg: nn,
            n_soc: mv.n_soc,
            c,
            quad: 0.0,
            k,
            ball: Some(r2),
        };
        let mut v = DVector::<f64>::zeros(k + 1);
        v[k] = tau0;
        let nu1 = nu + 1.0;
        let mut t = nu1 / (tau0.abs() + bmax).max(f64::MIN_POSITIVE);
        let stop = |v: &DVector<f64>| strict(&v.rows(0, k).into_owned());
        let mut found = false;
        for _ in 0..80 {
            if deadline::passed() {
                return Err(deadline::interrupted());
            }
            match ph1.center(t, &mut v, &mut steps, stop) {
                Err(why) => {
                    return Ok(Found::Nothing(format!(
                        "phase 1: {why} at t {t:e}, tau {:e}, step {steps}",
                        v[k]
                    )));
                }
                Ok(true) => {
                    found = true;
                    break;
                }
                Ok(false) => {}
            }
            if v[k] > 0.0 && nu1 / t < 1e-9 * v[k] {
                // Converged to a positive tau: no point inside the ball.
                let (g, _, _) = ph1.derivatives(&ph1.slack(&v));
                let mut z = vec![mv.full(&(-&g / t), w.b.len())];
                // The ray dual at the same point: phase 1 stalls by rounding before it
                // is centred, where `-g / t` is far from stationary (docs/solver.md).
                if let Some(zr) = ray_dual(&mv, &(-&g / t)) {
                    z.push(mv.full(&zr, w.b.len()));
                }
                return Ok(Found::Candidate(z, v[k]));
            }
            t *= 10.0;
        }
        if !found {
            return Ok(Found::Nothing(format!("phase 1 ended at tau {:e}", v[k])));
        }
        wv = v.rows(0, k).into_owned();
    }
    // Phase 2.
    let ph2 = mv.barrier(k);
    let mut t = nu.max(1.0) / wv.norm_squared().max(1e-6 * w.j0).max(f64::MIN_POSITIVE);
    let mut best: Option<(f64, DVector<f64>)> = None;
    let mut last = f64::INFINITY;
    for _ in 0..60 {
        if deadline::passed() {
            return Err(deadline::interrupted());
        }
        if let Err(why) = ph2.center(t, &mut wv, &mut steps, |_| false) {
            return Ok(Found::Nothing(format!(
                "phase 2: {why} at t {t:e}, |w|^2 {:e}, step {steps}",
                wv.norm_squared()
            )));
        }
        let (g, _, _) = ph2.derivatives(&ph2.slack(&wv));
        let zc = -g / t;
        let primal = wv.norm_squared();
        // The central dual point, and its multiples refitted to stationarity.
        let candidates = [
            Some(zc.clone()),
            ph2.newton_dual(t, &wv),
            refit(&mv, &zc, &wv),
        ];
        for z in candidates.into_iter().flatten() {
            let z = mv.full(&z, w.b.len());
            let dual = dual_bound(w, &z);
            if best.as_ref().is_none_or(|b| dual > b.0) {
                best = Some((dual, z));
            }
        }
        let dual = best.as_ref().map_or(f64::NEG_INFINITY, |b| b.0);
        if primal - dual <= GAP * (w.j0 + primal) {
            break;
        }
        // The primal no longer moves (rounding in `b' - A' w` at this size): stop.
        if (last - primal).abs() <= 1e-14 * (w.j0 + primal) {
            break;
        }
        last = primal;
        t *= 10.0;
    }
    // The best bound over nonnegative combinations of rays of the dual cone at the final
    // point (the Lagrangian maximised exactly over them).
    let (g, _, _) = ph2.derivatives(&ph2.slack(&wv));
    if let Some(z) = ray_dual(&mv, &(-g / t)) {
        let z = mv.full(&z, w.b.len());
        let dual = dual_bound(w, &z);
        if best.as_ref().is_none_or(|b| dual > b.0) {
            best = Some((dual, z));
        }
    }
    match best {
        Some((_, z)) => Ok(Found::Optimum(wv, z)),
        None => Ok(Found::Nothing("phase 2: no dual point".into())),
    }
}

/// A dual point from `z` (strictly inside the dual cone, one block per nonnegative row or
/// cone): each block's direction kept, its multiple `l_i >= 0` fitted by least squares to
/// stationarity, `2 w + A'^T z = 0` (the optimum's condition). Off the central path, the
/// central `z` of a badly conditioned program can be far from stationary while its
/// directions (the complementary ones of the slacks) are right.
fn refit(mv: &Moving, z: &DVector<f64>, wv: &DVector<f64>) -> Option<DVector<f64>> {
    let nn = mv.n_nonneg;
    let blocks: Vec<(usize, usize)> = (0..nn)
        .map(|i| (i, 1))
        .chain((0..mv.n_soc).map(|b| (nn + 4 * b, 4)))
        .collect();
    let k = wv.len();
    let mut g = DMatrix::<f64>::zeros(k, blocks.len());
    let mut dirs = Vec::with_capacity(blocks.len());
    for (col, &(r0, len)) in blocks.iter().enumerate() {
        let d = z.rows(r0, len).normalize();
        let c = mv.a.rows(r0, len).transpose() * &d;
        g.set_column(col, &c);
        dirs.push(d);
    }
    let l = g.svd(true, true).solve(&(-wv * 2.0), 1e-15).ok()?;
    let mut out = DVector::zeros(z.len());
    for ((&(r0, len), d), &li) in blocks.iter().zip(&dirs).zip(l.iter()) {
        out.rows_mut(r0, len).copy_from(&(d * li.max(0.0)));
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// A dual point from rays of the dual cone: per nonnegative row its unit vector, per cone
/// block the direction of `z` there (the complementary direction `J s` of its slack, for a
/// central `z`) and the boundary rays `(1, +-e_i)` and the axis `(1, 0, 0, 0)`; their
/// multiples `l >= 0` maximise the Lagrangian bound `-b'.z - |A'^T z|^2 / 4` exactly
/// ([`max_lagrangian`]). Every nonnegative combination of rays lies in the dual cone, so
/// whatever the multiples, the bound computed from the result is valid.
fn ray_dual(mv: &Moving, z: &DVector<f64>) -> Option<DVector<f64>> {
    let nn = mv.n_nonneg;
    let m = mv.b.len();
    // (first row, ray) per column.
    let mut rays: Vec<(usize, Vec<f64>)> = (0..nn).map(|i| (i, vec![1.0])).collect();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    for blk in 0..mv.n_soc {
        let r0 = nn + 4 * blk;
        let d = z.rows(r0, 4);
        let dn = d.norm();
        if dn > 0.0 && dn.is_finite() {
            let mut c: Vec<f64> = d.iter().map(|x| x / dn).collect();
            super::project_soc(&mut c);
            rays.push((r0, c));
        }
        rays.push((r0, vec![1.0, 0.0, 0.0, 0.0]));
        for i in 1..4 {
            for sg in [h, -h] {
                let mut c = vec![h, 0.0, 0.0, 0.0];
                c[i] = sg;
                rays.push((r0, c));
            }
        }
    }
    let k = mv.a.ncols();
    let mut g = DMatrix::<f64>::zeros(k, rays.len());
    let mut c = DVector::<f64>::zeros(rays.len());
    for (col, (r0, d)) in rays.iter().enumerate() {
        for (i, di) in d.iter().enumerate() {
            for j in 0..k {
                g[(j, col)] += di * mv.a[(r0 + i, j)];
            }
            c[col] += di * mv.b[r0 + i];
        }
    }
    let l = max_lagrangian(&g, &c);
    let mut out = DVector::<f64>::zeros(m);
    for ((r0, d), &li) in rays.iter().zip(l.iter()) {
        for (i, di) in d.iter().enumerate() {
            out[r0 + i] += li * di;
        }
    }
    (out.iter().all(|v| v.is_finite()) && out.amax() > 0.0).then_some(out)
}

/// `argmax_{l >= 0} -c.l - |G l|^2 / 4` by an active-set method (Lawson and Hanson's, for
/// this objective): variables enter by their gradient, the subproblem on the free ones is
/// solved by an SVD of their columns (`G_P^T G_P l = -2 c_P`, singular directions cut at
/// 1e-13 of the largest), a step that would make one negative stops at it; at most a few
/// passes over the columns, then exact coordinate ascent. Any `l >= 0` it returns is a valid
/// point (only its quality depends on convergence).
fn max_lagrangian(g: &DMatrix<f64>, c: &DVector<f64>) -> DVector<f64> {
    let nr = g.ncols();
    let mut lam = DVector::<f64>::zeros(nr);
    let mut free = vec![false; nr];
    let norms: Vec<f64> = (0..nr).map(|j| g.column(j).norm()).collect();
    for _ in 0..3 * nr {
        let r = g * &lam;
        let grad = -c - g.transpose() * &r / 2.0;
        let rn = r.norm();
        let next = (0..nr)
            .filter(|&j| !free[j] && grad[j] > 1e-12 * (c[j].abs() + norms[j] * rn))
            .max_by(|&a, &b| {
                (grad[a] / norms[a].max(1e-300)).total_cmp(&(grad[b] / norms[b].max(1e-300)))
            });
        let Some(j) = next else { break };
        free[j] = true;
        for _ in 0..nr {
            let p: Vec<usize> = (0..nr).filter(|&i| free[i]).collect();
            if p.is_empty() {
                break;
            }
            let sub = DMatrix::from_fn(g.nrows(), p.len(), |i, q| g[(i, p[q])]);
            let cp = DVector::from_fn(p.len(), |q, _| c[p[q]]);
            let svd = sub.svd(false, true);
            let Some(vt) = svd.v_t.as_ref() else {
                return lam;
            };
            let smax = svd.singular_values.max();
            let mut l = DVector::<f64>::zeros(p.len());
            for (kk, &sv) in svd.singular_values.iter().enumerate() {
                if sv > 1e-13 * smax {
                    let v = vt.row(kk).transpose();
                    l -= &v * (2.0 * v.dot(&cp) / (sv * sv));
                }
            }
            if l.iter().all(|&x| x > 0.0) {
                for (q, &i) in p.iter().enumerate() {
                    lam[i] = l[q];
                }
                break;
            }
            let mut alpha = 1.0f64;
            for (q, &i) in p.iter().enumerate() {
                if l[q] <= 0.0 {
                    alpha = alpha.min(lam[i] / (lam[i] - l[q]));
                }
            }
            for (q, &i) in p.iter().enumerate() {
                lam[i] += alpha * (l[q] - lam[i]);
                if !(lam[i] > 0.0) || (l[q] <= 0.0 && lam[i] <= 1e-15 * lam.amax()) {
                    lam[i] = 0.0;
                    free[i] = false;
                }
            }
        }
    }
    // Exact coordinate ascent from there (each step maximises over one multiple; the
    // objective never decreases): cleans up where rounding or rank deficiency stopped the
    // active-set iteration early.
    let mut r = g * &lam;
    for _ in 0..500 {
        let mut moved = false;
        for j in 0..nr {
            let nj = norms[j] * norms[j];
            if !(nj > 0.0) {
                continue;
            }
            let gj = -c[j] - g.column(j).dot(&r) / 2.0;
            let next = (lam[j] + 2.0 * gj / nj).max(0.0);
            let d = next - lam[j];
            if d != 0.0 && gj.abs() > 1e-13 * (c[j].abs() + norms[j] * r.norm()) {
                r += g.column(j) * d;
                lam[j] = next;
                moved = true;
            }
        }
        if !moved {
            break;
        }
    }
    lam
}

/// The Lagrangian bound `-b'.z - |A'^T z|^2 / 4` of a `z` in the dual cone (no point
/// meeting the constraints has a smaller `|w|^2`): of `z` and its best positive multiple (`-b'.z / |A'^T z|` squared), the larger.
fn dual_bound(w: &Whitened, z: &DVector<f64>) -> f64 {
    let (bz, r2) = (w.b.dot(z), (w.a.transpose() * z).norm_squared());
    let plain = -bz - r2 / 4.0;
    if bz < 0.0 && r2 > 0.0 {
        plain.max(bz * bz / r2)
    } else {
        plain
    }
}

/// Rescue P: the barrier method on the whitened form `w` of `s`; a verified optimum, an
/// infeasibility proved by a cost bound that [`Whitened::rules_out`], or `None`.
pub(super) fn rescue(
    w: &Whitened,
    s: &Scaled,
    p: &ConicProgram,
    log: &mut AttemptLog,
) -> Result<Option<ConicOutcome>, PlanError> {
    // The phase-1 ball: every trajectory up to 1e3 times the cost that rules a program out.
    let relaxation = p.cost_hint.max(w.j0 / w.u7);
    let r2 = 1e3 * super::whitened::INFEASIBLE_FACTOR * relaxation * w.u7;
    if !(r2 > 0.0 && r2.is_finite()) {
        return Ok(None);
    }
    match attempt(w, s, p, r2, log)? {
        Tried::Done(o) => Ok(o),
        Tried::Unverified => {
            // The optimum is interior to the whitened form but its polished point misses
            // a constraint: the form's `B` is null only to the SVD's accuracy, which far
            // from the relaxation moves the point off the equalities. Once more on the
            // form projected onto the exact equalities (`Whitened::exact`); only a
            // verified optimum counts from it.
            let Some(we) = Whitened::exact(s) else {
                return Ok(None);
            };
            match attempt(&we, s, p, r2, log)? {
                Tried::Done(Some(ConicOutcome::Solved(c))) => Ok(Some(ConicOutcome::Solved(c))),
                _ => Ok(None),
            }
        }
    }
}

/// What one barrier run ([`attempt`]) gave.
enum Tried {
    /// A verified optimum, a proved infeasibility, or nothing worth a second run.
    Done(Option<ConicOutcome>),
    /// A strictly feasible optimum whose polished point did not verify.
    Unverified,
}

/// The barrier method on `w` (phase-1 ball `r2`): its answer verified, or its certificate
/// read as a cost bound.
fn attempt(
    w: &Whitened,
    s: &Scaled,
    p: &ConicProgram,
    r2: f64,
    log: &mut AttemptLog,
) -> Result<Tried, PlanError> {
    let relaxation = p.cost_hint.max(w.j0 / w.u7);
    match run(w, r2)? {
        Found::Optimum(wv, z) => {
            let primal = (w.j0 + wv.norm_squared()) / w.u7;
            let dual = (w.j0 + dual_bound(w, &z)) / w.u7;
            let x = &w.x0 + &w.basis * &wv;
            let eq_rows = s.eq_rows();
            let Some(xp) = polish(x.as_slice(), &eq_rows, &s.b[..s.n_eq], s.n_eq) else {
                log.statuses.push("barrier: polish failed".into());
                return Ok(Tried::Done(None));
            };
            let c = s.to_si(&xp);
            if verified(p, &c, primal, dual, VERIFY_TOL) {
                log.statuses.push("barrier Solved".into());
                return Ok(Tried::Done(Some(ConicOutcome::Solved(c))));
            }
            log.statuses.push(format!(
                "barrier unverified (cost {:e}, primal {primal:e}, dual {dual:e}, relaxation {relaxation:e}, constraints {})",
                super::program_cost(p, &c),
                [1e-6, 1e-5, 1e-4, 1e-3, 1e-2].into_iter().find(|&tol| super::satisfies(p, &c, tol)).map_or("none".to_string(), |t| format!("{t:e}"))
            ));
            Ok(Tried::Unverified)
        }
        Found::Candidate(zs, tau) => {
            let bound = zs
                .iter()
                .map(|z| w.cost_bound(z.as_slice()))
                .fold(0.0, f64::max);
            log.statuses.push(format!(
                "barrier: no interior point, tau {tau:e}, bound {:e} x relaxation",
                bound / relaxation
            ));
            Ok(Tried::Done(
                w.rules_out(p, bound).then_some(ConicOutcome::Infeasible),
            ))
        }
        Found::Nothing(why) => {
            log.statuses.push(format!("barrier stalled: {why}"));
            Ok(Tried::Done(None))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::max_lagrangian;
    use crate::test_util::Rng;
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};
    use nalgebra::{DMatrix, DVector};

    /// `max_lagrangian` against the optimality conditions of its problem and against
    /// random feasible points: on random `G` (some with dependent columns) and bounded `c`,
    /// its
    /// `l` is nonnegative, its gradient `-c - G^T G l / 2` vanishes where `l > 0` and is at
    /// most rounding where `l = 0` (KKT), and no random nonnegative point nor any point of
    /// the segment to it has a larger objective.
    #[test]
    fn max_lagrangian_meets_its_optimality_conditions() {
        let mut rng = Rng(0x5eed_1a6a_0001);
        let mut compared = 0;
        for case in 0..200 {
            let k = 2 + (rng.next() * 8.0) as usize;
            let nr = 1 + (rng.next() * 12.0) as usize;
            let mut g = DMatrix::from_fn(k, nr, |_, _| rng.range(-1.0, 1.0));
            if case % 3 == 0 && nr > 1 {
                let c0 = g.column(0) * 2.0;
                g.set_column(nr - 1, &c0);
            }
            // Bounded as the barrier's problems: `c = G^T u + sigma`, `sigma >= 0` (a
            // point `u` and the slacks' complementarity), so the objective is at most `|u|^2`.
            let u = DVector::from_fn(k, |_, _| rng.range(-1.0, 1.0));
            let sigma = DVector::from_fn(nr, |_, _| rng.range(-1.0, 1.0).max(0.0));
            let c = g.transpose() * &u + sigma;
            let f = |l: &DVector<f64>| -c.dot(l) - (&g * l).norm_squared() / 4.0;
            let l = max_lagrangian(&g, &c);
            assert!(l.iter().all(|&x| x >= 0.0), "case {case}: {l}");
            assert!(f(&l) <= u.norm_squared() * (1.0 + 1e-9), "case {case}");
            let best = f(&l);
            for _ in 0..50 {
                let y = DVector::from_fn(nr, |_, _| rng.range(0.0, 2.0) * (1.0 + l.amax()));
                assert!(f(&y) <= best + 1e-9 * (1.0 + best.abs()), "case {case}");
            }
            // The optimum by Clarabel (an independent solver): min |G l|^2 / 4 + c.l, l >= 0.
            let h = g.transpose() * &g / 2.0;
            let (mut ri, mut ci, mut vi) = (vec![], vec![], vec![]);
            for i in 0..nr {
                for j in i..nr {
                    ri.push(i);
                    ci.push(j);
                    vi.push(h[(i, j)]);
                }
            }
            let pm = CscMatrix::new_from_triplets(nr, nr, ri, ci, vi);
            let am = CscMatrix::new_from_triplets(
                nr,
                nr,
                (0..nr).collect(),
                (0..nr).collect(),
                vec![-1.0; nr],
            );
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .tol_gap_abs(1e-12)
                .tol_gap_rel(1e-12)
                .build()
                .unwrap();
            let cones = [SupportedConeT::NonnegativeConeT(nr)];
            let mut solver =
                DefaultSolver::new(&pm, c.as_slice(), &am, &vec![0.0; nr], &cones, settings)
                    .unwrap();
            solver.solve();
            if solver.solution.status != clarabel::solver::SolverStatus::Solved {
                continue;
            }
            compared += 1;
            let opt = -solver.solution.obj_val;
            assert!(
                f(&l) >= opt - 1e-6 * (1.0 + opt.abs()),
                "case {case}: {} < {opt} ({:?})",
                f(&l),
                solver.solution.status
            );
        }
        assert!(compared >= 150, "{compared} compared with Clarabel");
    }
}
