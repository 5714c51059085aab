//! The planner's survey of its bounded signals at one iterate (Sec. 3 of the
//! paper: the "for all t" bounds on T_q, T_u, T_v, T_v' as a semi-infinite
//! program, kept finite by the samples that matter).
//!
//! From the dense-grid values of some bounded components (each divided by its
//! bound, so that 1.0 sits on the bound), the survey finds every local peak of
//! |x| / eps at or above a floor, moves each interior peak to the continuous
//! local maximum between its grid neighbours by a few parabolic steps (each
//! step one evaluation of the inverse at the live peaks' trial times), and
//! returns each component's peak ratio and time, the refined peaks, and (with
//! derivatives) each peak's value and coefficient gradient: the rows
//! `|h_i + G_i (c - c_lin)| <= level` of the convex subproblems.
//!
//! [`survey`] takes any evaluator of the components (tests use closed forms);
//! [`survey_linear`] evaluates them by the closed-form stable inverse
//! (11)-(15). [`grid_peaks`] is the survey's first stage alone (the exchange's
//! search for violated grid samples). The Python planner's reference
//! implementation is `tests/python/test_planner_survey.py`.

use crate::error::{check_finite, Error, Result};
use crate::family::OutputFamily;
use crate::inversion::{
    check_samples_size, prepared_for, InverseSamples, PreparedInverse, TorqueModel,
};
use crate::model::Robot;
use crate::zero_dynamics::ZeroDynamics;

/// The most parabolic steps a survey takes per peak (3 is the planner's default).
pub const MAX_ROUNDS: usize = 64;

/// A bounded signal group of the inverse, as the planner names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    /// The elastic coordinates q (2 n_modes).
    Q,
    /// The joint torques u (2).
    U,
    /// The station pose v = (x0, y0, th0).
    V,
    /// Its time derivative v'.
    Dv,
}

impl Group {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "q" => Ok(Group::Q),
            "u" => Ok(Group::U),
            "v" => Ok(Group::V),
            "dv" => Ok(Group::Dv),
            _ => Err(Error::invalid(
                "groups",
                "one of 'q', 'u', 'v', 'dv'",
                format!("{s:?}"),
            )),
        }
    }

    /// (values (m, width), coefficient derivatives (m, width, n_c), width) of this group.
    pub(crate) fn of<'a>(&self, s: &'a InverseSamples) -> (&'a [f64], &'a [f64], usize) {
        match self {
            Group::Q => (&s.q, &s.dq_dc, s.n_q),
            Group::U => (&s.u, &s.du_dc, 2),
            Group::V => (&s.v, &s.dv_dc, 3),
            Group::Dv => (&s.dv, &s.ddv_dc, 3),
        }
    }

    pub fn width(&self, n_q: usize) -> usize {
        match self {
            Group::Q => n_q,
            Group::U => 2,
            Group::V | Group::Dv => 3,
        }
    }
}

/// One bounded component: entry `index` of `group`, bounded by `eps` (> 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Component {
    pub group: Group,
    pub index: usize,
    pub eps: f64,
}

/// The survey's result for k components and P candidate peaks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Survey {
    /// (k,) each component's peak |x| / eps (grid and refined peaks).
    pub ratios: Vec<f64>,
    /// (k,) where each component peaks [s].
    pub times: Vec<f64>,
    /// (P,) the refined peaks: times [s], component (index into the k), ratio.
    pub peak_t: Vec<f64>,
    pub peak_component: Vec<usize>,
    pub peak_ratio: Vec<f64>,
    /// (P,) signed x / eps and (P, n_c) row-major its gradient in the
    /// coefficients, when surveyed with derivatives.
    pub peak_h: Option<Vec<f64>>,
    pub peak_g: Option<Vec<f64>>,
}

/// (values (L,), gradients (L, n_c) row-major): what an [`Evaluate`] returns.
pub type Evaluated = Result<(Vec<f64>, Vec<f64>)>;

/// Evaluates components at times: (times (L,), component of each (L,) as an
/// index into the survey's components, derivatives) -> (values (L,),
/// gradients (L, n_c) row-major, empty without derivatives), raw (not divided
/// by the bounds).
pub trait Evaluate {
    fn evaluate(&mut self, t: &[f64], component: &[usize], derivatives: bool) -> Evaluated;
    /// n_c, the number of coefficients the gradients have.
    fn n_coeffs(&self) -> usize;
}

/// Indices of the local maxima of |x| that reach `floor`, endpoints included
/// (every sample of a plateau counts, unless it is zero).
fn local_peaks(a: &[f64], floor: f64, out: &mut Vec<usize>) {
    let m = a.len();
    if m == 1 {
        if a[0] >= floor {
            out.push(0);
        }
        return;
    }
    for i in 0..m {
        // The floor first: most samples of a high floor's survey fail it.
        if !(a[i] >= floor) {
            continue;
        }
        let left = i == 0 || a[i] >= a[i - 1];
        let right = i == m - 1 || a[i] > a[i + 1] || (a[i] == a[i + 1] && a[i] > 0.0);
        if left && right {
            out.push(i);
        }
    }
}

fn check_values(values: &[f64], m: usize, k: usize) -> Result<()> {
    if values.len() != m * k {
        return Err(Error::shape(
            "values",
            format!("({m}, {k}): grid samples x components"),
            format!("{} numbers", values.len()),
        ));
    }
    check_finite("values", values)
}

/// The dense values of the groups affine in the coefficients at fixed tf
/// (q, v, v', (13)-(14)) at c, from their values `x_ref` (n,) and Jacobian
/// `jac` (n, p) row-major at c_ref: `x_ref + jac dc`, dc = c - c_ref (p,).
pub fn affine_values(x_ref: &[f64], jac: &[f64], dc: &[f64]) -> Result<Vec<f64>> {
    let p = dc.len();
    if jac.len() != x_ref.len() * p {
        return Err(Error::shape(
            "jac",
            format!(
                "({}, {p}) for {} values and {p} coefficients",
                x_ref.len(),
                x_ref.len()
            ),
            format!("{} numbers", jac.len()),
        ));
    }
    check_finite("dc", dc)?;
    if p == 0 {
        return Ok(x_ref.to_vec());
    }
    Ok(x_ref
        .iter()
        .zip(jac.chunks_exact(p))
        .map(|(x, row)| x + row.iter().zip(dc).map(|(a, b)| a * b).sum::<f64>())
        .collect())
}

/// Cubic Hermite samples of node values between the nodes (the nonlinear
/// provider's interpolation of a solve's signals and tangents): row j of the
/// result is `w[0][j] f[i_j] + w[1][j] left[i_j] + w[2][j] f[i_j + 1] +
/// w[3][j] right[i_j]`, summed in that order (numpy's order for the same
/// expression, so the same numbers), for rows of `r` values: `f` (n, r) the
/// node values, `left` and `right` (n - 1, r) each step's slopes times its
/// length at its left and right node, `idx` (m,) each sample's step and `w`
/// (4, m) its Hermite weights.
pub fn hermite_samples(
    f: &[f64],
    left: &[f64],
    right: &[f64],
    r: usize,
    idx: &[i64],
    w: &[f64],
) -> Result<Vec<f64>> {
    let n = f.len().checked_div(r).unwrap_or(0);
    if r == 0 || n < 2 || f.len() != n * r {
        return Err(Error::shape(
            "f",
            "(n, r) node values, n >= 2 nodes of r > 0 values",
            format!("{} numbers in rows of {r}", f.len()),
        ));
    }
    for (what, s) in [("left", left), ("right", right)] {
        if s.len() != (n - 1) * r {
            return Err(Error::shape(
                what,
                format!("({}, {r}): one row per step", n - 1),
                format!("{} numbers", s.len()),
            ));
        }
    }
    let m = idx.len();
    if w.len() != 4 * m {
        return Err(Error::shape(
            "w",
            format!("(4, {m}): four weights per sample"),
            format!("{} numbers", w.len()),
        ));
    }
    if let Some(&bad) = idx.iter().find(|&&i| i < 0 || i as usize > n - 2) {
        return Err(Error::invalid(
            "idx",
            format!("step indices 0 ..= {}", n - 2),
            bad,
        ));
    }
    let (w0, rest) = w.split_at(m);
    let (w1, rest) = rest.split_at(m);
    let (w2, w3) = rest.split_at(m);
    let mut out = vec![0.0; m * r];
    for (j, row) in out.chunks_exact_mut(r).enumerate() {
        let i = idx[j] as usize;
        let (a, b) = (&f[i * r..(i + 1) * r], &f[(i + 1) * r..(i + 2) * r]);
        let (l, rt) = (&left[i * r..(i + 1) * r], &right[i * r..(i + 1) * r]);
        let (c0, c1, c2, c3) = (w0[j], w1[j], w2[j], w3[j]);
        for (k, o) in row.iter_mut().enumerate() {
            *o = a[k] * c0 + l[k] * c1 + b[k] * c2 + rt[k] * c3;
        }
    }
    Ok(out)
}

/// The local peaks of |R[:, k]| (R (m, k) row-major) at or above `floors[k]`,
/// component by component, samples ascending: (sample indices, components).
pub fn grid_peaks(r: &[f64], m: usize, floors: &[f64]) -> Result<(Vec<usize>, Vec<usize>)> {
    let k = floors.len();
    check_values(r, m, k)?;
    if floors.iter().any(|f| f.is_nan()) {
        return Err(Error::invalid("floors", "numbers (not NaN)", "NaN"));
    }
    let (mut idx, mut comp) = (Vec::new(), Vec::new());
    let mut col = vec![0.0; m];
    for c in 0..k {
        for (j, x) in col.iter_mut().enumerate() {
            *x = r[j * k + c].abs();
        }
        local_peaks(&col, floors[c], &mut idx);
        comp.resize(idx.len(), c);
    }
    Ok((idx, comp))
}

/// Abscissa of the vertex of the parabola through (ta, fa), (tb, fb), (tc, fc), clipped to [ta, tc].
fn parabola_vertex(ta: f64, tb: f64, tc: f64, fa: f64, fb: f64, fc: f64) -> f64 {
    let p = (tb - ta) * (tb - ta) * (fb - fc) - (tb - tc) * (tb - tc) * (fb - fa);
    let q = (tb - ta) * (fb - fc) - (tb - tc) * (fb - fa);
    let x = tb - 0.5 * p / q;
    let x = if x.is_finite() { x } else { tb };
    x.max(ta).min(tc)
}

/// What a survey looks at: components `comps` with dense values `values`
/// (m, k) row-major on `grid` (m,), and how it refines their peaks.
#[derive(Debug, Clone, Copy)]
pub struct Request<'a> {
    pub grid: &'a [f64],
    pub values: &'a [f64],
    pub comps: &'a [Component],
    /// Peaks of a ratio below this are left out (None: 95% of each component's own maximum).
    pub floor: Option<f64>,
    /// Parabolic steps per peak.
    pub rounds: usize,
    /// Whether the peaks' rows (values and gradients) come back too.
    pub derivatives: bool,
}

impl<'a> Request<'a> {
    /// The planner's defaults: peaks within 5% of each component's maximum, 3 steps, no rows.
    pub fn new(grid: &'a [f64], values: &'a [f64], comps: &'a [Component]) -> Self {
        Request {
            grid,
            values,
            comps,
            floor: None,
            rounds: 3,
            derivatives: false,
        }
    }
}

/// The survey of a [`Request`], at one coefficient set (the evaluator's).
///
/// Every local peak of |x| / eps at or above `floor` (at least 1e-12) is
/// refined by `rounds` parabolic steps; with `floor` None, each component's
/// peaks within 5% of its own grid maximum are. With `derivatives`, each
/// peak's signed value and gradient at its refined time come back too.
pub fn survey<E: Evaluate>(req: &Request<'_>, eval: &mut E) -> Result<Survey> {
    let Request {
        grid,
        values,
        comps,
        floor,
        rounds,
        derivatives,
    } = *req;
    let (m, k) = (grid.len(), comps.len());
    check_finite("grid", grid)?;
    if m == 0 || grid.windows(2).any(|w| !(w[1] > w[0])) {
        return Err(Error::invalid(
            "grid",
            "non-empty and strictly increasing",
            format!("{m} samples"),
        ));
    }
    check_values(values, m, k)?;
    if let Some(c) = comps.iter().find(|c| !(c.eps.is_finite() && c.eps > 0.0)) {
        return Err(Error::invalid("eps", "finite and > 0 (every bound)", c.eps));
    }
    if let Some(f) = floor {
        if !f.is_finite() {
            return Err(Error::invalid("floor", "finite (or None)", f));
        }
    }
    if rounds > MAX_ROUNDS {
        return Err(Error::invalid("rounds", format!("<= {MAX_ROUNDS}"), rounds));
    }
    let p = eval.n_coeffs();
    // R = X / eps; each component's grid maximum of |R| (first one on ties).
    let r: Vec<f64> = (0..m * k).map(|i| values[i] / comps[i % k].eps).collect();
    let mut ratios = vec![0.0; k];
    let mut times = vec![grid[0]; k];
    for c in 0..k {
        let mut best = (f64::NEG_INFINITY, 0);
        for j in 0..m {
            let a = r[j * k + c].abs();
            if a > best.0 {
                best = (a, j);
            }
        }
        ratios[c] = best.0;
        times[c] = grid[best.1];
    }
    let floors: Vec<f64> = (0..k)
        .map(|c| floor.unwrap_or(0.95 * ratios[c]).max(1e-12))
        .collect();
    let (j, kk) = grid_peaks(&r, m, &floors)?;
    let n = j.len();
    if n == 0 {
        return Ok(Survey {
            ratios,
            times,
            peak_h: derivatives.then(Vec::new),
            peak_g: derivatives.then(Vec::new),
            ..Default::default()
        });
    }
    let at = |j: usize, c: usize| r[j * k + c];
    let sg: Vec<f64> = (0..n).map(|w| signum(at(j[w], kk[w]))).collect();
    // The best point of each peak so far: time and signed-and-ranked value f = sg x / eps.
    let mut t_pk: Vec<f64> = j.iter().map(|&i| grid[i]).collect();
    let mut f_pk: Vec<f64> = (0..n).map(|w| sg[w] * at(j[w], kk[w])).collect();
    // What each peak's evaluations found best (time, value x / eps, gradient).
    let mut seen: Vec<Option<(f64, f64, Vec<f64>)>> = vec![None; n];
    let interior: Vec<usize> = (0..n).filter(|&w| j[w] > 0 && j[w] < m - 1).collect();
    // Brackets (a, b, c) and their values, b the best point so far.
    let mut br: Vec<[f64; 6]> = interior
        .iter()
        .map(|&w| {
            let (i, c) = (j[w], kk[w]);
            [
                grid[i - 1],
                grid[i],
                grid[i + 1],
                sg[w] * at(i - 1, c),
                sg[w] * at(i, c),
                sg[w] * at(i + 1, c),
            ]
        })
        .collect();
    let mut live = vec![true; interior.len()];
    for _ in 0..rounds {
        let mut xs = Vec::new();
        let mut ks = Vec::new();
        for (s, b) in br.iter().enumerate() {
            let x = parabola_vertex(b[0], b[1], b[2], b[3], b[4], b[5]);
            live[s] &= (x - b[1]).abs() > 1e-12 * b[1].abs().max(1.0);
            if live[s] {
                xs.push(x);
                ks.push(s);
            }
        }
        if ks.is_empty() {
            break;
        }
        let which: Vec<usize> = ks.iter().map(|&s| kk[interior[s]]).collect();
        let (v, g) = eval.evaluate(&xs, &which, derivatives)?;
        for (l, &s) in ks.iter().enumerate() {
            let w = interior[s];
            let e = comps[kk[w]].eps;
            let val = v[l] / e;
            let better_seen = match &seen[w] {
                None => true,
                Some((_, prev, _)) => sg[w] * val > sg[w] * prev,
            };
            if better_seen {
                let grad = if derivatives {
                    g[l * p..(l + 1) * p].iter().map(|x| x / e).collect()
                } else {
                    Vec::new()
                };
                seen[w] = Some((xs[l], val, grad));
            }
            let (fx, x) = (sg[w] * val, xs[l]);
            let b = &mut br[s];
            let (better, left) = (fx > b[4], x < b[1]);
            match (better, left) {
                (true, true) => *b = [b[0], x, b[1], b[3], fx, b[4]],
                (true, false) => *b = [b[1], x, b[2], b[4], fx, b[5]],
                (false, true) => {
                    b[0] = x;
                    b[3] = fx;
                }
                (false, false) => {
                    b[2] = x;
                    b[5] = fx;
                }
            }
        }
    }
    for (s, &w) in interior.iter().enumerate() {
        t_pk[w] = br[s][1];
        f_pk[w] = br[s][4];
    }
    // Each component's best refined peak (the first on ties), if above its grid maximum.
    for c in 0..k {
        let mut best: Option<usize> = None;
        for w in (0..n).filter(|&w| kk[w] == c) {
            if best.is_none_or(|b| f_pk[w] > f_pk[b]) {
                best = Some(w);
            }
        }
        if let Some(b) = best {
            if f_pk[b] > ratios[c] {
                ratios[c] = f_pk[b];
                times[c] = t_pk[b];
            }
        }
    }
    let (mut peak_h, mut peak_g) = (None, None);
    if derivatives {
        let mut h: Vec<f64> = (0..n).map(|w| sg[w] * f_pk[w]).collect();
        let mut g = vec![0.0; n * p];
        let mut missing = Vec::new();
        for w in 0..n {
            match &seen[w] {
                Some((t, _, grad)) if *t == t_pk[w] => g[w * p..(w + 1) * p].copy_from_slice(grad),
                _ => missing.push(w),
            }
        }
        if !missing.is_empty() {
            let ts: Vec<f64> = missing.iter().map(|&w| t_pk[w]).collect();
            let cs: Vec<usize> = missing.iter().map(|&w| kk[w]).collect();
            let (v, gg) = eval.evaluate(&ts, &cs, true)?;
            for (l, &w) in missing.iter().enumerate() {
                let e = comps[kk[w]].eps;
                h[w] = v[l] / e;
                for i in 0..p {
                    g[w * p + i] = gg[l * p + i] / e;
                }
            }
        }
        peak_h = Some(h);
        peak_g = Some(g);
    }
    Ok(Survey {
        ratios,
        times,
        peak_t: t_pk,
        peak_component: kk,
        peak_ratio: f_pk,
        peak_h,
        peak_g,
    })
}

/// numpy's sign: -1, 0 or 1.
fn signum(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The components of the closed-form stable inverse (11)-(15) of one family member.
pub struct LinearEvaluator<'a> {
    pub robot: &'a Robot,
    pub zd: &'a ZeroDynamics,
    pub family: &'a OutputFamily,
    pub torque: TorqueModel,
    pub comps: &'a [Component],
    /// The inverse, built at the first evaluation and kept for the survey's
    /// later rounds (building it costs more than evaluating a round's few times).
    inverse: Option<PreparedInverse<'a>>,
}

impl<'a> LinearEvaluator<'a> {
    pub fn new(
        robot: &'a Robot,
        zd: &'a ZeroDynamics,
        family: &'a OutputFamily,
        torque: TorqueModel,
        comps: &'a [Component],
    ) -> Self {
        LinearEvaluator {
            robot,
            zd,
            family,
            torque,
            comps,
            inverse: None,
        }
    }
}

impl Evaluate for LinearEvaluator<'_> {
    fn evaluate(&mut self, t: &[f64], component: &[usize], derivatives: bool) -> Evaluated {
        check_samples_size(self.robot, self.zd, self.family, t.len(), derivatives)?;
        let inverse = match &mut self.inverse {
            Some(inv) => inv,
            slot => slot.insert(PreparedInverse::new(
                self.robot,
                self.zd,
                self.family,
                self.torque,
            )?),
        };
        // Rows of q, v, v' alone need neither the torque nor its derivatives
        // on dual numbers (most of a sample's cost): the station's signals
        // with their columns, the same numbers as the full evaluation's.
        let station = derivatives && component.iter().all(|&c| self.comps[c].group != Group::U);
        let s = if station {
            inverse.evaluate_station(t)?
        } else {
            inverse.evaluate(t, derivatives)?
        };
        let p = s.n_c;
        let mut v = Vec::with_capacity(t.len());
        let mut g = Vec::with_capacity(if derivatives { t.len() * p } else { 0 });
        for (l, &c) in component.iter().enumerate() {
            let Component { group, index, .. } = self.comps[c];
            let (x, dx, width) = group.of(&s);
            v.push(x[l * width + index]);
            if derivatives {
                let row = (l * width + index) * p;
                g.extend_from_slice(&dx[row..row + p]);
            }
        }
        Ok((v, g))
    }

    fn n_coeffs(&self) -> usize {
        self.family.n_coeffs()
    }
}

/// [`survey`] with the components evaluated by the closed-form stable inverse
/// of `family` on `zd` (the torque by `torque`), as the planner's linear
/// provider evaluates them. Checks that every component exists on this robot.
pub fn survey_linear(
    robot: &Robot,
    zd: &ZeroDynamics,
    family: &OutputFamily,
    torque: TorqueModel,
    req: &Request<'_>,
) -> Result<Survey> {
    zd.check_robot(robot)?;
    let comps = req.comps;
    for c in comps {
        let width = c.group.width(zd.n_q());
        if c.index >= width {
            return Err(Error::invalid(
                "index",
                format!("< {width} for group {:?}", c.group),
                c.index,
            ));
        }
    }
    survey(
        req,
        &mut LinearEvaluator::new(robot, zd, family, torque, comps),
    )
}

/// What one exchange round of the planner's fixed-tf loop finds at a
/// subproblem's solution c (Sec. 3: the semi-infinite bounds kept finite
/// by the samples that matter).
pub enum Round {
    /// Grid samples (indices, components) whose |x| / eps reaches the
    /// round's level, component by component: rows for the next subproblem.
    Violations(Vec<usize>, Vec<usize>),
    /// None does: the survey of every component at c (peaks refined between
    /// the samples, with their rows).
    Survey(Survey),
}

/// One exchange round at c from the affine maps of q, v, v' at fixed tf:
/// their dense values x_ref + jac (c - c_ref) ([`affine_values`], returned
/// first), the grid samples at or above `level` ([`grid_peaks`] of |x| / eps)
/// and, when there are none, the survey of `req` (its values those dense
/// values) refined by the closed-form inverse of `family` (the member at c).
/// The planner's exchange in one call instead of three round trips.
#[allow(clippy::too_many_arguments)]
pub fn exchange_round(
    robot: &Robot,
    zd: &ZeroDynamics,
    family: &OutputFamily,
    torque: TorqueModel,
    x_ref: &[f64],
    jac: &[f64],
    dc: &[f64],
    level: f64,
    req: &Request<'_>,
) -> Result<(Vec<f64>, Round)> {
    let (m, comps) = (req.grid.len(), req.comps);
    if !level.is_finite() {
        return Err(Error::invalid("level", "finite", level));
    }
    if x_ref.len() != m * comps.len() {
        return Err(Error::shape(
            "x_ref",
            format!("({m}, {}): grid samples x components", comps.len()),
            format!("{} numbers", x_ref.len()),
        ));
    }
    let x = affine_values(x_ref, jac, dc)?;
    let k = comps.len();
    let r: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, v)| v / comps[i % k].eps)
        .collect();
    let (idx, comp) = grid_peaks(&r, m, &vec![level; k])?;
    if !idx.is_empty() {
        return Ok((x, Round::Violations(idx, comp)));
    }
    let s = survey_linear(robot, zd, family, torque, &Request { values: &x, ..*req })?;
    Ok((x, Round::Survey(s)))
}

/// The groups' signals at the times `t`, side by side in the order given
/// (each group's full width: q (2 n_modes), u (2), v (3), v' (3)), by the
/// closed-form stable inverse of `family` (the torque by `torque`): values
/// (m, k) row-major and, with `derivatives`, their coefficient derivatives
/// (m, k, n_c). What the planner's dense grid needs from the inverse, without
/// the signals it does not bound.
pub fn group_signals(
    robot: &Robot,
    zd: &ZeroDynamics,
    family: &OutputFamily,
    torque: TorqueModel,
    t: &[f64],
    groups: &[Group],
    derivatives: bool,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let inverse = prepared_for(robot, zd, family, t, torque, derivatives)?;
    let s = if derivatives && !groups.contains(&Group::U) {
        inverse.evaluate_station(t)? // q, v, v' and their columns alone (no joint angles or torque)
    } else {
        inverse.evaluate(t, derivatives)?
    };
    let (m, p) = (t.len(), s.n_c);
    let k: usize = groups.iter().map(|g| g.width(s.n_q)).sum();
    let mut v = Vec::with_capacity(m * k);
    let mut d = Vec::with_capacity(if derivatives { m * k * p } else { 0 });
    for l in 0..m {
        for g in groups {
            let (x, dx, w) = g.of(&s);
            v.extend_from_slice(&x[l * w..(l + 1) * w]);
            if derivatives {
                d.extend_from_slice(&dx[l * w * p..(l + 1) * w * p]);
            }
        }
    }
    Ok((v, d))
}

/// The components named by parallel lists of groups ("q", "u", "v", "dv"),
/// indices within them and bounds.
pub fn components(groups: &[String], index: &[i64], eps: &[f64]) -> Result<Vec<Component>> {
    if index.len() != groups.len() || eps.len() != groups.len() {
        return Err(Error::shape(
            "components",
            format!("groups, index and eps of one length ({})", groups.len()),
            format!("{}, {} and {}", groups.len(), index.len(), eps.len()),
        ));
    }
    groups
        .iter()
        .zip(index.iter().zip(eps))
        .map(|(g, (&index, &eps))| {
            let index =
                usize::try_from(index).map_err(|_| Error::invalid("index", ">= 0", index))?;
            Ok(Component {
                group: Group::parse(g)?,
                index,
                eps,
            })
        })
        .collect()
}
