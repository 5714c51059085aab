//! The paper's closed-form stable inverse (11)-(15) for the harmonic family (5)
//! (MODEL.md Sec. 6), with pre- and post-actuation, the station motion from
//! momentum, the torque, and the derivatives of everything with respect to the
//! coefficients.
//!
//! In scaled time `s = t / tf`, `J_f = tf J`, `B_f = B / tf` and
//! `y_d''(s) = sum_i C_i sin(w_i s)`, `w_i = 2 pi i`, `C_i = diag(dy) w_i c_i`.
//! With `R_i = (I + J_f^2 / w_i^2)^-1`, the bounded solutions of (10) are
//!
//! ```text
//! q~1(s) = sum_i R_i [ (e^{J_sf s}     - cos(w_i s)) B_sf - J_sf B_sf sin(w_i s) / w_i ] diag(dy) c_i   (11), q~1(0) = 0
//! q~2(s) = sum_i R_i [ (e^{J_uf (s-1)} - cos(w_i s)) B_uf - J_uf B_uf sin(w_i s) / w_i ] diag(dy) c_i   (12), q~2(1) = 0
//! ```
//!
//! and (13): `qbar = X_u e^{J_u t} q~2(0)` before 0 (pre-actuation),
//! `X_s q~1 + X_u q~2` on [0, tf], `X_s e^{J_s (t - tf)} q~1(1)` after tf
//! (post-actuation). Everything is linear in c except the torque (15), so each
//! signal is stored as a base plus one column per coefficient; the columns are
//! the exact derivatives. The torque's derivatives are exact too: the
//! nonlinear theta rows of (1) are evaluated once on dual numbers carrying
//! every coefficient direction ([`crate::linalg::dual`]).
//!
//! With `J = V diag(lambda) V^-1` ([`crate::linalg::spectral::Diagonalization`]),
//! `X e^{J t} W = sum_k Re(e^{lambda_k t} (X V)_k (V^-1 W)_k)`: every phase of
//! (13) is a short sum of complex exponentials with coefficient rows formed
//! once per trajectory, so a sample costs a few exponentials and small
//! products, and nothing is allocated per sample.
#![allow(non_snake_case)]

use nalgebra::{Complex, DMatrix, DVector};

use crate::error::{Error, Result};
use crate::family::harmonic::{phases, Harmonic};
use crate::linalg::spectral::Diagonalization;
use crate::model::Robot;
use crate::zero_dynamics::{ZeroDynamics, TAIL_DECAY};

use super::{
    evaluate_family, FamilyColumns, InverseSamples, OutputBuf, OutputColumns, TorqueModel,
};

/// The closed-form stable inverse of one harmonic output (the harmonic
/// solver; the Python `StableInverse` is a result, [`InverseSamples`]).
pub struct HarmonicInverse<'a> {
    robot: &'a Robot,
    zd: &'a ZeroDynamics,
    traj: Harmonic,
    torque: TorqueModel,
    /// Per harmonic: `P_i = R_i B_f diag(dy)` and `P'_i = R_i J_f B_f diag(dy) / w_i`,
    /// stable and unstable; q~1(1) and q~2(0) (n_s x 2 and n_u x 2 blocks); the
    /// modal terms: everything before the coefficients enter, shared per tf.
    basis: std::sync::Arc<HarmonicBasis>,
    /// The phases of (13) as sums of exponentials, when J_s and J_u diagonalize.
    modal: Option<ModalInverse>,
}

/// Real and imaginary parts of complex numbers.
fn split(v: &mut dyn Iterator<Item = Complex<f64>>) -> (Vec<f64>, Vec<f64>) {
    v.map(|z| (z.re, z.im)).unzip()
}

/// `Re sum_k w_k e^{lambda_k (t - shift)} a_k b_k^T`: the `X e^{J (t - shift)} W`
/// of one phase of (13) through the eigenvectors, one term per eigenvalue in
/// the upper half-plane (weight 2 for a complex pair), without the
/// coefficients: `a_k = w_k (X V)[:, k]`, `b_k = (V^-1 W)[k, :]`, and the real
/// and imaginary parts of `a_k b_k^T` (2 nq x n_c, column-major).
#[derive(Debug, Clone)]
struct ExpTerms {
    shift: f64,
    lambda: Vec<Complex<f64>>,
    a: Vec<DVector<Complex<f64>>>,
    b: Vec<nalgebra::RowDVector<Complex<f64>>>,
    ab: Vec<(Vec<f64>, Vec<f64>)>,
}

/// Each term's `a_k (b_k . c)` at some coefficients c (real and imaginary
/// parts, 2 nq): what [`ExpTerms::add_values`] sums.
type TermsAt = Vec<(Vec<f64>, Vec<f64>)>;

impl ExpTerms {
    fn new_empty(shift: f64) -> Self {
        ExpTerms {
            shift,
            lambda: vec![],
            a: vec![],
            b: vec![],
            ab: vec![],
        }
    }

    /// `X e^{J t'} W` through the diagonalization `d` of J.
    fn new(d: &Diagonalization, X: &DMatrix<f64>, W: &DMatrix<f64>, shift: f64) -> Self {
        let XV = X.map(|x| Complex::new(x, 0.0)) * &d.V;
        let VW = &d.V_inv * W.map(|x| Complex::new(x, 0.0));
        let mut out = ExpTerms::new_empty(shift);
        for (k, &l) in d.lambda.iter().enumerate() {
            // Conjugate pairs are adjacent, upper half-plane first.
            if l.im < 0.0 {
                continue;
            }
            let w = Complex::new(if l.im > 0.0 { 2.0 } else { 1.0 }, 0.0);
            let a = XV.column(k) * w;
            let b = VW.row(k).into_owned();
            out.ab.push(split(&mut (&a * &b).iter().copied()));
            out.lambda.push(l);
            out.a.push(a);
            out.b.push(b);
        }
        out
    }

    /// Each term's `a_k (b_k . c)` at the coefficients c.
    fn at(&self, c: &DVector<f64>) -> TermsAt {
        let cc = c.map(|x| Complex::new(x, 0.0));
        self.a
            .iter()
            .zip(&self.b)
            .map(|(a, b)| {
                let bc = b.transpose().dot(&cc);
                split(&mut a.iter().map(|z| z * bc))
            })
            .collect()
    }

    /// `out += Re sum_k ...` at the coefficients `abc` was made at (2 nq,).
    #[inline]
    fn add_values(&self, abc: &TermsAt, t: f64, out: &mut [f64]) {
        for (l, (re, im)) in self.lambda.iter().zip(abc) {
            let e = (l * (t - self.shift)).exp();
            for ((o, a), b) in out.iter_mut().zip(re).zip(im) {
                *o += e.re * a - e.im * b;
            }
        }
    }

    /// `out += Re sum_k ...` as columns (2 nq x n_c).
    #[inline]
    fn add_columns(&self, t: f64, out: &mut DMatrix<f64>) {
        let out = out.as_mut_slice();
        for (l, (re, im)) in self.lambda.iter().zip(&self.ab) {
            let e = (l * (t - self.shift)).exp();
            for ((o, a), b) in out.iter_mut().zip(re).zip(im) {
                *o += e.re * a - e.im * b;
            }
        }
    }
}

/// What the harmonic inverse of one tf, output change `dy` and number of
/// harmonics is before its coefficients enter: `P_i`, `P'_i`, `q~1(1)_i`,
/// `q~2(0)_i` and the modal terms of (13). The planner builds the inverse of
/// many coefficient sets at each tf (every trial point, every survey): this
/// part is built once per tf and kept ([`basis`]).
#[derive(Debug)]
struct HarmonicBasis {
    ps: Vec<(DMatrix<f64>, DMatrix<f64>)>,
    pu: Vec<(DMatrix<f64>, DMatrix<f64>)>,
    q1_end: Vec<DMatrix<f64>>,
    q2_start: Vec<DMatrix<f64>>,
    /// The modal terms, when J_s and J_u diagonalize.
    modal: Option<std::sync::Arc<ModalTerms>>,
}

/// The coefficient-free terms of a [`ModalInverse`]: the exponential sums
/// inside (stable, unstable), before and after, and each harmonic's
/// cos and sin blocks.
#[derive(Debug)]
struct ModalTerms {
    inside: [ExpTerms; 2],
    pre: ExpTerms,
    post: ExpTerms,
    trig: Vec<(DMatrix<f64>, DMatrix<f64>)>,
}

/// The most bases [`basis`] keeps (the planner's search visits a few tf at a
/// time; a sweep's workers one scenario each).
const BASES_KEPT: usize = 16;

/// The bases built so far, newest last, each under the exact bits of what
/// it was built from ([`basis_key`]): a hit is the same numbers, never a
/// near match.
static BASES: std::sync::Mutex<Vec<(Vec<u64>, std::sync::Arc<HarmonicBasis>)>> =
    std::sync::Mutex::new(Vec::new());

/// The bits a basis depends on: the zero dynamics' J, B, X (and their
/// diagonalizations), tf, dy and the number of harmonics.
fn basis_key(zd: &ZeroDynamics, tf: f64, d: [f64; 2], nh: usize) -> Vec<u64> {
    let mut key = vec![nh as u64, tf.to_bits(), d[0].to_bits(), d[1].to_bits()];
    for m in [&zd.J_s, &zd.B_s, &zd.J_u, &zd.B_u, &zd.X_s, &zd.X_u] {
        key.push(m.nrows() as u64);
        key.extend(m.iter().map(|x| x.to_bits()));
    }
    for diag in [&zd.diag_s, &zd.diag_u] {
        match diag {
            None => key.push(u64::MAX),
            Some(dg) => {
                let zs = dg.lambda.iter().chain(dg.V.iter()).chain(dg.V_inv.iter());
                key.extend(zs.flat_map(|z| [z.re.to_bits(), z.im.to_bits()]));
            }
        }
    }
    key
}

/// The basis of (zd, tf, dy, nh), from the kept ones or built (and kept).
fn basis(
    zd: &ZeroDynamics,
    tf: f64,
    d: [f64; 2],
    nh: usize,
) -> Result<std::sync::Arc<HarmonicBasis>> {
    let key = basis_key(zd, tf, d, nh);
    let kept = |bases: &mut Vec<(Vec<u64>, std::sync::Arc<HarmonicBasis>)>| {
        let i = bases.iter().position(|(k, _)| *k == key)?;
        let hit = bases.remove(i);
        let b = hit.1.clone();
        bases.push(hit);
        Some(b)
    };
    // A panic elsewhere while the list was held leaves it as it was: still usable.
    let lock = || BASES.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(b) = kept(&mut lock()) {
        return Ok(b);
    }
    // Built outside the lock (parallel batches build theirs side by side).
    let b = std::sync::Arc::new(HarmonicBasis::new(zd, tf, d, nh)?);
    let mut bases = lock();
    if let Some(other) = kept(&mut bases) {
        return Ok(other); // another thread built the same one meanwhile
    }
    if bases.len() >= BASES_KEPT {
        bases.remove(0);
    }
    bases.push((key, b.clone()));
    Ok(b)
}

impl HarmonicBasis {
    fn new(zd: &ZeroDynamics, tf: f64, d: [f64; 2], nh: usize) -> Result<Self> {
        let Dy = DMatrix::from_diagonal(&DVector::from_column_slice(&d));
        let coeffs =
            |J: &DMatrix<f64>, B: &DMatrix<f64>| -> Result<Vec<(DMatrix<f64>, DMatrix<f64>)>> {
                let (Jf, Bf) = (J * tf, B / tf);
                let n = J.nrows();
                (0..nh)
                    .map(|i| {
                        let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
                        let R = (DMatrix::identity(n, n) + &Jf * &Jf / (w * w))
                            .try_inverse()
                            .ok_or_else(|| Error::Singular {
                                what: format!("I + J_f^2 / w_{}^2 (resonance)", i + 1),
                            })?;
                        let P = &R * &Bf * &Dy;
                        let Pp = &R * &Jf * &Bf * &Dy / w;
                        Ok((P, Pp))
                    })
                    .collect()
            };
        let ps = coeffs(&zd.J_s, &zd.B_s)?;
        let pu = coeffs(&zd.J_u, &zd.B_u)?;
        let es = (&zd.J_s * tf).exp();
        let q1_end = (0..nh).map(|i| q_harmonic(&ps[i], i, 1.0, &es)).collect();
        let eu = (&zd.J_u * (-tf)).exp();
        let q2_start = (0..nh).map(|i| q_harmonic(&pu[i], i, 0.0, &eu)).collect();
        let mut b = HarmonicBasis {
            ps,
            pu,
            q1_end,
            q2_start,
            modal: None,
        };
        b.modal = b.modal_terms(zd, tf).map(std::sync::Arc::new);
        Ok(b)
    }

    /// The coefficient-free terms of (13) in modal form, when both J_s and
    /// J_u diagonalize (an empty part needs none).
    fn modal_terms(&self, zd: &ZeroDynamics, tf: f64) -> Option<ModalTerms> {
        let (ns, nu) = (zd.J_s.nrows(), zd.J_u.nrows());
        let stack = |blocks: &[DMatrix<f64>], rows: usize| {
            let mut m = DMatrix::zeros(rows, 2 * blocks.len());
            for (i, b) in blocks.iter().enumerate() {
                m.columns_mut(2 * i, 2).copy_from(b);
            }
            m
        };
        let part = |d: &Option<Diagonalization>, X: &DMatrix<f64>, W: DMatrix<f64>, shift: f64| {
            if X.ncols() == 0 {
                return Some(ExpTerms::new_empty(shift));
            }
            Some(ExpTerms::new(d.as_ref()?, X, &W, shift))
        };
        let P_s: Vec<DMatrix<f64>> = self.ps.iter().map(|p| p.0.clone()).collect();
        let P_u: Vec<DMatrix<f64>> = self.pu.iter().map(|p| p.0.clone()).collect();
        let inside = [
            part(&zd.diag_s, &zd.X_s, stack(&P_s, ns), 0.0)?,
            part(&zd.diag_u, &zd.X_u, stack(&P_u, nu), tf)?,
        ];
        let pre = part(&zd.diag_u, &zd.X_u, stack(&self.q2_start, nu), 0.0)?;
        let post = part(&zd.diag_s, &zd.X_s, stack(&self.q1_end, ns), tf)?;
        let trig = self
            .ps
            .iter()
            .zip(&self.pu)
            .map(|((P, Pp), (Pu, Ppu))| {
                let cos = -(&zd.X_s * P + &zd.X_u * Pu);
                let sin = -(&zd.X_s * Pp + &zd.X_u * Ppu);
                debug_assert_eq!(cos.nrows(), zd.A.nrows());
                (cos, sin)
            })
            .collect();
        Some(ModalTerms {
            inside,
            pre,
            post,
            trig,
        })
    }
}

/// (11) / (12): harmonic i's share of q~1(s) or q~2(s) (its `(P_i, P'_i)`),
/// given `e^{J_f s}` or `e^{J_f (s - 1)}`.
fn q_harmonic(
    p: &(DMatrix<f64>, DMatrix<f64>),
    i: usize,
    s: f64,
    exp: &DMatrix<f64>,
) -> DMatrix<f64> {
    let w = 2.0 * std::f64::consts::PI * (i + 1) as f64;
    let (P, Pp) = p;
    exp * P - P * (w * s).cos() - Pp * (w * s).sin()
}

/// The harmonic inverse of (13) in modal form: the kept terms and what the
/// trajectory's coefficients make of them.
#[derive(Debug, Clone)]
struct ModalInverse {
    /// 0 < t < tf: `X_s e^{J_s t} [P_i]` and `X_u e^{J_u (t - tf)} [P^u_i]`;
    /// t <= 0: `X_u e^{J_u t} [q~2(0)_i]`; t >= tf: `X_s e^{J_s (t - tf)} [q~1(1)_i]`;
    /// per harmonic, the trigonometric part inside: `-(X_s P_i + X_u P^u_i)`
    /// (times cos) and `-(X_s P'_i + X_u P'^u_i)` (times sin), 2 nq x 2.
    terms: std::sync::Arc<ModalTerms>,
    /// The four sums' terms at the coefficients (inside stable, inside
    /// unstable, pre, post) and the trigonometric blocks times each
    /// harmonic's two coefficients.
    abc: [TermsAt; 4],
    trig_c: Vec<(Vec<f64>, Vec<f64>)>,
}

impl ModalInverse {
    /// Adds the pieces of `q~bar` active at `t` into `out`: the pre- or
    /// post-actuation tail, or inside `(0, tf)` both exponential parts and,
    /// per harmonic i, its cos and sin terms at `w = 2 pi (i + 1)`.
    fn add_pieces<O: Pieces + ?Sized>(&self, t: f64, tf: f64, out: &mut O) {
        let (m, s) = (&*self.terms, t / tf);
        if s <= 0.0 {
            out.add_tail(&m.pre, &self.abc[2], t);
        } else if s >= 1.0 {
            out.add_tail(&m.post, &self.abc[3], t);
        } else {
            out.add_tail(&m.inside[0], &self.abc[0], t);
            out.add_tail(&m.inside[1], &self.abc[1], t);
            for (i, (_, sn, cs)) in phases(s, m.trig.len()).enumerate() {
                out.add_harmonic(self, i, cs, sn);
            }
        }
    }
}

/// Where [`ModalInverse::add_pieces`] adds: the values for the trajectory's
/// own coefficients, or the coefficient columns.
trait Pieces {
    /// One exponential sum (`abc`: its terms at the coefficients).
    fn add_tail(&mut self, e: &ExpTerms, abc: &TermsAt, t: f64);
    /// Harmonic i's term, `cos` and `sin` its phase's.
    fn add_harmonic(&mut self, m: &ModalInverse, i: usize, cos: f64, sin: f64);
}

impl Pieces for [f64] {
    fn add_tail(&mut self, e: &ExpTerms, abc: &TermsAt, t: f64) {
        e.add_values(abc, t, self);
    }

    fn add_harmonic(&mut self, m: &ModalInverse, i: usize, cos: f64, sin: f64) {
        let (cc, sc) = &m.trig_c[i];
        for ((o, a), b) in self.iter_mut().zip(cc).zip(sc) {
            *o += a * cos + b * sin;
        }
    }
}

impl Pieces for DMatrix<f64> {
    fn add_tail(&mut self, e: &ExpTerms, _abc: &TermsAt, t: f64) {
        e.add_columns(t, self);
    }

    fn add_harmonic(&mut self, m: &ModalInverse, i: usize, cos: f64, sin: f64) {
        let (cm, sm) = &m.terms.trig[i];
        for r in 0..self.nrows() {
            for k in 0..2 {
                self[(r, 2 * i + k)] += cm[(r, k)] * cos + sm[(r, k)] * sin;
            }
        }
    }
}

impl<'a> HarmonicInverse<'a> {
    pub fn new(
        robot: &'a Robot,
        zd: &'a ZeroDynamics,
        traj: Harmonic,
        torque: TorqueModel,
    ) -> Result<Self> {
        if zd.n_q() != 2 * robot.n_modes() {
            return Err(Error::shape(
                "zero dynamics",
                format!("{} elastic coordinates", 2 * robot.n_modes()),
                format!("{}", zd.n_q()),
            ));
        }
        let basis = basis(zd, traj.tf, traj.delta(), traj.n_harmonics())?;
        let mut inv = HarmonicInverse {
            robot,
            zd,
            traj,
            torque,
            basis,
            modal: None,
        };
        inv.modal = inv.modal_form();
        Ok(inv)
    }

    /// The sums of exponentials of (13) at the trajectory's coefficients.
    fn modal_form(&self) -> Option<ModalInverse> {
        let terms = self.basis.modal.clone()?;
        let c = self.flat_coeffs();
        let trig_c = terms
            .trig
            .iter()
            .enumerate()
            .map(|(i, (cos, sin))| {
                let ci = DVector::from_column_slice(&[c[2 * i], c[2 * i + 1]]);
                (
                    (cos * &ci).as_slice().to_vec(),
                    (sin * &ci).as_slice().to_vec(),
                )
            })
            .collect();
        let abc = [&terms.inside[0], &terms.inside[1], &terms.pre, &terms.post].map(|e| e.at(&c));
        Some(ModalInverse { terms, abc, trig_c })
    }

    pub fn trajectory(&self) -> &Harmonic {
        &self.traj
    }

    /// `(t_start, t_end)` of the horizon: `-t_pre` and `tf + t_post`.
    pub fn horizon(&self) -> (f64, f64) {
        let (pre, post) = self.zd.tail_lengths(TAIL_DECAY);
        (-pre, self.traj.tf + post)
    }

    /// (11): harmonic i's share of q~1(s), n_s x 2, given `e^{J_sf s}`.
    fn q1_harmonic(&self, i: usize, s: f64, exp_s: &DMatrix<f64>) -> DMatrix<f64> {
        q_harmonic(&self.basis.ps[i], i, s, exp_s)
    }

    /// (12): harmonic i's share of q~2(s), n_u x 2, given `e^{J_uf (s - 1)}`.
    fn q2_harmonic(&self, i: usize, s: f64, exp_u: &DMatrix<f64>) -> DMatrix<f64> {
        q_harmonic(&self.basis.pu[i], i, s, exp_u)
    }

    /// `(q~1, q~2)` at time t for the trajectory's coefficients (for tests).
    pub fn decoupled(&self, t: f64) -> (DVector<f64>, DVector<f64>) {
        let c = self.flat_coeffs();
        let (a, b) = self.decoupled_columns(t);
        (&a * &c, &b * &c)
    }

    fn flat_coeffs(&self) -> DVector<f64> {
        DVector::from_iterator(
            2 * self.traj.n_harmonics(),
            self.traj.coeffs.iter().flatten().copied(),
        )
    }

    /// `q~1` and `q~2` as (n_s x n_c) and (n_u x n_c) maps from the flat coefficients.
    fn decoupled_columns(&self, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let zd = self.zd;
        let tf = self.traj.tf;
        let nh = self.traj.n_harmonics();
        let (ns, nu) = (zd.J_s.nrows(), zd.J_u.nrows());
        let mut a = DMatrix::zeros(ns, 2 * nh);
        let mut b = DMatrix::zeros(nu, 2 * nh);
        let s = t / tf;
        if s <= 0.0 {
            let e = (&zd.J_u * t).exp();
            for i in 0..nh {
                b.columns_mut(2 * i, 2)
                    .copy_from(&(&e * &self.basis.q2_start[i]));
            }
        } else if s >= 1.0 {
            let e = (&zd.J_s * (t - tf)).exp();
            for i in 0..nh {
                a.columns_mut(2 * i, 2)
                    .copy_from(&(&e * &self.basis.q1_end[i]));
            }
        } else {
            let es = (&zd.J_s * t).exp();
            let eu = (&zd.J_u * (t - tf)).exp();
            for i in 0..nh {
                a.columns_mut(2 * i, 2)
                    .copy_from(&self.q1_harmonic(i, s, &es));
                b.columns_mut(2 * i, 2)
                    .copy_from(&self.q2_harmonic(i, s, &eu));
            }
        }
        (a, b)
    }

    /// `qbar(t)` as a (2 nq x n_c) map from the flat coefficients.
    fn qbar_columns(&self, t: f64) -> DMatrix<f64> {
        let (a, b) = self.decoupled_columns(t);
        &self.zd.X_s * a + &self.zd.X_u * b
    }

    /// Evaluate everything at the times `t` [s], with coefficient derivatives
    /// when `derivatives` is set.
    pub fn evaluate(&self, t: &[f64], derivatives: bool) -> Result<InverseSamples> {
        let c = self.flat_coeffs();
        evaluate_family(
            self.robot,
            self.zd,
            self,
            &c,
            t,
            self.torque,
            derivatives,
            self.horizon(),
        )
    }
}

impl FamilyColumns for HarmonicInverse<'_> {
    fn n_c(&self) -> usize {
        2 * self.traj.n_harmonics()
    }

    fn tf(&self) -> f64 {
        self.traj.tf
    }

    fn y0(&self) -> [f64; 2] {
        self.traj.y0
    }

    fn output_columns(&self, ti: f64) -> OutputColumns {
        let nh = self.traj.n_harmonics();
        let nc = 2 * nh;
        let tf = self.traj.tf;
        let d = self.traj.delta();
        let s = ti / tf;
        let inside = s > 0.0 && s < 1.0;
        // Output: base + columns (2 x n_c) for y - y0, y', y''.
        let (mut Y, mut dY, mut ddY) = (
            DMatrix::zeros(2, nc),
            DMatrix::zeros(2, nc),
            DMatrix::zeros(2, nc),
        );
        let mut y_base = DVector::from_column_slice(&if s >= 1.0 { d } else { [0.0, 0.0] });
        let mut dy_base = DVector::zeros(2);
        if inside {
            y_base = DVector::from_column_slice(&[d[0] * s, d[1] * s]);
            dy_base = DVector::from_column_slice(&[d[0] / tf, d[1] / tf]);
            for (i, (w, sn, cs)) in phases(s, nh).enumerate() {
                for k in 0..2 {
                    Y[(k, 2 * i + k)] = -d[k] * sn / w;
                    dY[(k, 2 * i + k)] = -d[k] / tf * cs;
                    ddY[(k, 2 * i + k)] = d[k] / (tf * tf) * w * sn;
                }
            }
        }
        (y_base, dy_base, Y, dY, ddY)
    }

    fn qbar_columns(&self, t: f64) -> DMatrix<f64> {
        HarmonicInverse::qbar_columns(self, t)
    }

    fn output_values(&self, ti: f64, c: &DVector<f64>) -> [[f64; 2]; 3] {
        // (5) directly: y - y0 = dy (s - sum_i c_i sin(w_i s) / w_i), and derivatives.
        let tf = self.traj.tf;
        let d = self.traj.delta();
        let s = ti / tf;
        if s <= 0.0 {
            return [[0.0; 2]; 3];
        }
        if s >= 1.0 {
            return [d, [0.0; 2], [0.0; 2]];
        }
        let (mut y, mut dy, mut ddy) = ([s; 2], [1.0; 2], [0.0; 2]);
        for (i, (w, sn, cs)) in phases(s, self.traj.n_harmonics()).enumerate() {
            for k in 0..2 {
                let cik = c[2 * i + k];
                y[k] -= cik * sn / w;
                dy[k] -= cik * cs;
                ddy[k] += cik * w * sn;
            }
        }
        for k in 0..2 {
            y[k] *= d[k];
            dy[k] *= d[k] / tf;
            ddy[k] *= d[k] / (tf * tf);
        }
        [y, dy, ddy]
    }

    fn output_columns_into(&self, ti: f64, out: &mut OutputBuf) {
        let tf = self.traj.tf;
        let d = self.traj.delta();
        let s = ti / tf;
        out.Y.fill(0.0);
        out.dY.fill(0.0);
        out.ddY.fill(0.0);
        out.dy_base = [0.0; 2];
        out.y_base = if s >= 1.0 { d } else { [0.0; 2] };
        if s > 0.0 && s < 1.0 {
            out.y_base = [d[0] * s, d[1] * s];
            out.dy_base = [d[0] / tf, d[1] / tf];
            for (i, (w, sn, cs)) in phases(s, self.traj.n_harmonics()).enumerate() {
                for k in 0..2 {
                    out.Y[(k, 2 * i + k)] = -d[k] * sn / w;
                    out.dY[(k, 2 * i + k)] = -d[k] / tf * cs;
                    out.ddY[(k, 2 * i + k)] = d[k] / (tf * tf) * w * sn;
                }
            }
        }
    }

    fn qbar_values_into(&self, t: f64, c: &DVector<f64>, out: &mut [f64]) {
        let Some(m) = &self.modal else {
            out.copy_from_slice((self.qbar_columns(t) * c).as_slice());
            return;
        };
        if !c
            .iter()
            .zip(self.traj.coeffs.iter().flatten())
            .all(|(a, b)| a == b)
        {
            // Coefficients other than the trajectory's own: through the columns.
            let mut cols = DMatrix::zeros(out.len(), c.len());
            self.qbar_columns_into(t, &mut cols);
            out.copy_from_slice((cols * c).as_slice());
            return;
        }
        out.fill(0.0);
        m.add_pieces(t, self.traj.tf, out);
    }

    fn qbar_columns_into(&self, t: f64, out: &mut DMatrix<f64>) {
        let Some(m) = &self.modal else {
            out.copy_from(&self.qbar_columns(t));
            return;
        };
        out.fill(0.0);
        m.add_pieces(t, self.traj.tf, out);
    }
}
