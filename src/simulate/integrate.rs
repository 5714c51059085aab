//! Time integrators for `y' = f(t, y)`: classical RK4 with a fixed step and
//! adaptive Dormand-Prince 5(4) with error control and dense output.
//! Nothing physical lives here.
//!
//! Dormand-Prince 5(4) (Hairer, Norsett & Wanner, *Solving ODEs I*, Table 5.2),
//! FSAL, with the 4th-order continuous extension of Hairer's `dopri5`:
//!
//! ```text
//!  0    |
//!  1/5  | 1/5
//!  3/10 | 3/40        9/40
//!  4/5  | 44/45      -56/15       32/9
//!  8/9  | 19372/6561 -25360/2187  64448/6561  -212/729
//!  1    | 9017/3168  -355/33      46732/5247   49/176   -5103/18656
//!  1    | 35/384      0           500/1113     125/192  -2187/6784   11/84
//! ------+---------------------------------------------------------------------
//!  y5   | 35/384      0           500/1113     125/192  -2187/6784   11/84    0
//!  y5-y4| 71/57600    0          -71/16695     71/1920  -17253/339200 22/525 -1/40
//! ```

use crate::error::{Error, Result};
use crate::limits::MAX_RK4_STEPS;

/// A right-hand side `dy = f(t, y)`.
pub trait OdeRhs {
    fn dim(&self) -> usize;
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<()>;
}

/// Options of the adaptive integrator.
#[derive(Debug, Clone, Copy)]
pub struct Rk45Options {
    pub rtol: f64,
    pub atol: f64,
    /// Largest step allowed (`f64::INFINITY` for none).
    pub max_step: f64,
    /// Hard limit on the number of attempted steps.
    pub max_steps: usize,
}

impl Default for Rk45Options {
    fn default() -> Self {
        Rk45Options {
            rtol: 1e-8,
            atol: 1e-10,
            max_step: f64::INFINITY,
            max_steps: 1_000_000,
        }
    }
}

impl Rk45Options {
    pub fn validate(&self) -> Result<()> {
        if !(self.rtol.is_finite() && self.rtol > 0.0 && self.rtol < 1.0) {
            return Err(Error::invalid("rtol", "in (0, 1)", self.rtol));
        }
        if !(self.atol.is_finite() && self.atol > 0.0) {
            return Err(Error::invalid("atol", "finite and > 0", self.atol));
        }
        if !(self.max_step > 0.0) {
            return Err(Error::invalid("max_step", "> 0", self.max_step));
        }
        Ok(())
    }
}

/// Counters of an integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    pub steps: usize,
    pub rejected: usize,
    pub evaluations: usize,
}

/// A sampled solution: `y[i * dim + j]` is component j at `t_out[i]`.
#[derive(Debug, Clone)]
pub struct Solution {
    pub y: Vec<f64>,
    pub stats: Stats,
}

fn check_times(t_out: &[f64]) -> Result<()> {
    if t_out.is_empty() {
        return Err(Error::shape("t", "(n,) with n >= 1", "(0,)"));
    }
    if let Some(i) = t_out.iter().position(|t| !t.is_finite()) {
        return Err(Error::NotFinite {
            what: format!("t[{i}]"),
            found: format!("{}", t_out[i]),
        });
    }
    if let Some(i) = t_out.windows(2).position(|w| w[1] <= w[0]) {
        return Err(Error::invalid(
            "t",
            "strictly increasing",
            format!(
                "t[{}] = {} after t[{}] = {}",
                i + 1,
                t_out[i + 1],
                i,
                t_out[i]
            ),
        ));
    }
    Ok(())
}

fn check_state(t: f64, y: &[f64]) -> Result<()> {
    if y.iter().any(|v| !v.is_finite()) {
        return Err(Error::Integration {
            t,
            detail: "the state became non-finite".into(),
        });
    }
    Ok(())
}

/// Classical RK4 with fixed step: each interval between output times is cut
/// into `ceil(dt / step)` equal steps. Returns the states at `t_out`, starting
/// from `y0` at `t_out[0]`.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // a NaN must fail the check too
pub fn rk4<F: OdeRhs>(f: &mut F, t_out: &[f64], y0: &[f64], step: f64) -> Result<Solution> {
    check_times(t_out)?;
    if !(step.is_finite() && step > 0.0) {
        return Err(Error::invalid("step", "finite and > 0", step));
    }
    // ceil(dt / step) steps per interval: refuse a count that would never end.
    let steps: f64 = t_out
        .windows(2)
        .map(|w| ((w[1] - w[0]) / step).ceil().max(1.0))
        .sum();
    if !(steps <= MAX_RK4_STEPS) {
        return Err(Error::invalid(
            "step",
            format!("large enough for at most {MAX_RK4_STEPS:.0e} RK4 steps over t"),
            format!(
                "{step:e} s ({steps:.3e} steps over [{}, {}])",
                t_out[0],
                t_out[t_out.len() - 1]
            ),
        ));
    }
    let n = f.dim();
    let mut y = y0.to_vec();
    let mut out = Vec::with_capacity(n * t_out.len());
    out.extend_from_slice(&y);
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
    );
    let mut stats = Stats::default();
    for w in t_out.windows(2) {
        let m = ((w[1] - w[0]) / step).ceil().max(1.0) as usize;
        let h = (w[1] - w[0]) / m as f64;
        for s in 0..m {
            let t = w[0] + s as f64 * h;
            f.rhs(t, &y, &mut k1)?;
            axpy(&mut tmp, &y, 0.5 * h, &k1);
            f.rhs(t + 0.5 * h, &tmp, &mut k2)?;
            axpy(&mut tmp, &y, 0.5 * h, &k2);
            f.rhs(t + 0.5 * h, &tmp, &mut k3)?;
            axpy(&mut tmp, &y, h, &k3);
            f.rhs(t + h, &tmp, &mut k4)?;
            for i in 0..n {
                y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            stats.steps += 1;
            stats.evaluations += 4;
            check_state(t + h, &y)?;
        }
        out.extend_from_slice(&y);
    }
    Ok(Solution { y: out, stats })
}

#[inline]
fn axpy(out: &mut [f64], y: &[f64], h: f64, k: &[f64]) {
    for ((o, y), k) in out.iter_mut().zip(y).zip(k) {
        *o = y + h * k;
    }
}

/// The Dormand-Prince tableau of the header: the nodes, the stage
/// coefficients (row `s` builds the point where stage `s` is evaluated; row 6
/// is the 5th-order solution itself, FSAL), the error weights (y5 - y4) and
/// the dense-output weights of Hairer's `dopri5`.
const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
#[rustfmt::skip]
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
    [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
];
#[rustfmt::skip]
const E: [f64; 7] = [
    71.0 / 57600.0, 0.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0,
];
#[rustfmt::skip]
const D: [f64; 7] = [
    -12715105075.0 / 11282082432.0, 0.0, 87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0,
];

/// `sum_j w[j] k[j][i]`, summed in stage order.
#[inline]
fn weighted(w: &[f64], k: &[Vec<f64>], i: usize) -> f64 {
    w.iter().zip(k).fold(0.0, |acc, (w, kj)| acc + w * kj[i])
}

/// Adaptive Dormand-Prince 5(4) from `y0` at `t_out[0]`, sampled at `t_out` by
/// the 4th-order dense output. The step is accepted when the weighted RMS of
/// the embedded error estimate, with weights `atol + rtol max(|y_n|, |y_n+1|)`,
/// is at most 1.
pub fn dopri5<F: OdeRhs>(
    f: &mut F,
    t_out: &[f64],
    y0: &[f64],
    opt: &Rk45Options,
) -> Result<Solution> {
    check_times(t_out)?;
    opt.validate()?;
    let n = f.dim();
    let t_end = *t_out.last().unwrap();
    let mut out = Vec::with_capacity(n * t_out.len());
    out.extend_from_slice(y0);
    let mut stats = Stats::default();
    if t_out.len() == 1 {
        return Ok(Solution { y: out, stats });
    }
    let mut t = t_out[0];
    let mut y = y0.to_vec();
    let mut k: [Vec<f64>; 7] = std::array::from_fn(|_| vec![0.0; n]);
    let mut y1 = vec![0.0; n];
    let mut ys = vec![0.0; n];
    f.rhs(t, &y, &mut k[0])?;
    stats.evaluations += 1;
    let mut h = initial_step(f, t, &y, &k[0], opt, t_end - t, &mut stats)?;
    let mut next_out = 1;
    let mut fac_old: f64 = 1e-4;
    let (beta, expo) = (0.04, 0.2 - 0.04 * 0.75);
    let mut rc: [Vec<f64>; 5] = std::array::from_fn(|_| vec![0.0; n]);
    loop {
        if stats.steps + stats.rejected >= opt.max_steps {
            return Err(Error::Integration {
                t,
                detail: format!("more than {} steps needed (max_steps)", opt.max_steps),
            });
        }
        let remaining = t_end - t;
        let mut last = false;
        if h >= remaining {
            h = remaining;
            last = true;
        }
        if h <= 1e-14 * t.abs().max(1.0) * 10.0 {
            return Err(Error::Integration {
                t,
                detail: format!("step size collapsed to {h:.3e} (stiff or singular dynamics?)"),
            });
        }
        // Stages 1..=6: stage s at t + C[s] h and y + h sum_j A[s][j] k[j]; the
        // point of stage 6 is the new solution y1.
        let t_new = if last { t_end } else { t + h };
        for s in 1..7 {
            let (done, todo) = k.split_at_mut(s);
            let point = if s == 6 { &mut y1 } else { &mut ys };
            for i in 0..n {
                point[i] = y[i] + h * weighted(&A[s][..s], done, i);
            }
            let ts = if C[s] == 1.0 { t_new } else { t + C[s] * h };
            f.rhs(ts, point, &mut todo[0])?;
        }
        stats.evaluations += 6;
        let mut err = 0.0;
        for i in 0..n {
            let e = h * weighted(&E, &k, i);
            let sc = opt.atol + opt.rtol * y[i].abs().max(y1[i].abs());
            err += (e / sc) * (e / sc);
        }
        let err = (err / n as f64).sqrt();
        if !err.is_finite() {
            stats.rejected += 1;
            h *= 0.2;
            continue;
        }
        // Step-size controller with Lund stabilization (Hairer's dopri5).
        let fac11 = err.powf(expo);
        let mut fac = fac11 / fac_old.powf(beta) / 0.9;
        fac = fac.clamp(1.0 / 10.0, 1.0 / 0.2);
        let h_new = (h / fac).min(opt.max_step);
        if err <= 1.0 {
            fac_old = err.max(1e-4);
            stats.steps += 1;
            // Dense output coefficients for this step, when a sample falls in it.
            let wanted = next_out < t_out.len() && (t_out[next_out] <= t_new || last);
            for i in 0..if wanted { n } else { 0 } {
                let dy = y1[i] - y[i];
                let bspl = h * k[0][i] - dy;
                rc[0][i] = y[i];
                rc[1][i] = dy;
                rc[2][i] = bspl;
                rc[3][i] = dy - h * k[6][i] - bspl;
                rc[4][i] = h * weighted(&D, &k, i);
            }
            while next_out < t_out.len() && (t_out[next_out] <= t_new || last) {
                let th = ((t_out[next_out] - t) / h).clamp(0.0, 1.0);
                let th1 = 1.0 - th;
                for i in 0..n {
                    out.push(
                        rc[0][i]
                            + th * (rc[1][i] + th1 * (rc[2][i] + th * (rc[3][i] + th1 * rc[4][i]))),
                    );
                }
                next_out += 1;
            }
            // FSAL.
            std::mem::swap(&mut y, &mut y1);
            let (first, rest) = k.split_at_mut(6);
            std::mem::swap(&mut first[0], &mut rest[0]);
            t = t_new;
            check_state(t, &y)?;
            if last {
                break;
            }
            h = h_new;
        } else {
            stats.rejected += 1;
            h /= (fac11 / 0.9).min(1.0 / 0.2);
        }
    }
    // The last sample is the end state itself, not an interpolation.
    let m = out.len();
    out[m - n..].copy_from_slice(&y);
    Ok(Solution { y: out, stats })
}

/// Hairer's starting-step heuristic (`hinit` of dopri5).
fn initial_step<F: OdeRhs>(
    f: &mut F,
    t: f64,
    y: &[f64],
    f0: &[f64],
    opt: &Rk45Options,
    span: f64,
    stats: &mut Stats,
) -> Result<f64> {
    let n = y.len();
    let sc: Vec<f64> = y.iter().map(|v| opt.atol + opt.rtol * v.abs()).collect();
    let rms = |v: &[f64]| {
        (v.iter()
            .zip(&sc)
            .map(|(a, s)| (a / s) * (a / s))
            .sum::<f64>()
            / n as f64)
            .sqrt()
    };
    let (d0, d1) = (rms(y), rms(f0));
    let mut h0 = if d0 < 1e-10 || d1 < 1e-10 {
        1e-6
    } else {
        0.01 * d0 / d1
    };
    h0 = h0.min(opt.max_step).min(span);
    let y1: Vec<f64> = y.iter().zip(f0).map(|(y, f)| y + h0 * f).collect();
    let mut f1 = vec![0.0; n];
    f.rhs(t + h0, &y1, &mut f1)?;
    stats.evaluations += 1;
    let diff: Vec<f64> = f1.iter().zip(f0).map(|(a, b)| a - b).collect();
    let d2 = rms(&diff) / h0;
    let h1 = if d1.max(d2) <= 1e-15 {
        (h0 * 1e-3).max(1e-6)
    } else {
        (0.01 / d1.max(d2)).powf(0.2)
    };
    Ok((100.0 * h0).min(h1).min(opt.max_step).min(span))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Harmonic oscillator y'' = -w^2 y with the known solution cos(w t).
    struct Oscillator {
        w: f64,
    }

    impl OdeRhs for Oscillator {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<()> {
            dy[0] = y[1];
            dy[1] = -self.w * self.w * y[0];
            Ok(())
        }
    }

    /// y' = -2 t y^2: y = 1 / (1 + t^2), non-autonomous and nonlinear.
    struct Riccati;

    impl OdeRhs for Riccati {
        fn dim(&self) -> usize {
            1
        }
        fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<()> {
            dy[0] = -2.0 * t * y[0] * y[0];
            Ok(())
        }
    }

    #[test]
    fn rk4_converges_at_fourth_order() {
        let t = [0.0, 5.0];
        let err = |h: f64| {
            let s = rk4(&mut Riccati, &t, &[1.0], h).unwrap();
            (s.y[1] - 1.0 / 26.0).abs()
        };
        let (e1, e2, e3) = (err(0.1), err(0.05), err(0.025));
        let (r1, r2) = (e1 / e2, e2 / e3);
        assert!(
            (14.0..18.5).contains(&r1) && (14.0..18.5).contains(&r2),
            "ratios {r1} {r2}"
        );
    }

    #[test]
    fn dopri5_meets_its_tolerance_with_dense_output() {
        let w = 2.0;
        let t: Vec<f64> = (0..=200).map(|i| i as f64 * 0.05).collect();
        for &rtol in &[1e-6, 1e-9] {
            let opt = Rk45Options {
                rtol,
                atol: rtol * 1e-2,
                ..Default::default()
            };
            let s = dopri5(&mut Oscillator { w }, &t, &[1.0, 0.0], &opt).unwrap();
            let maxerr = t
                .iter()
                .enumerate()
                .map(|(i, &ti)| (s.y[2 * i] - (w * ti).cos()).abs())
                .fold(0.0, f64::max);
            // Global error over ~3 periods stays within a small multiple of rtol.
            assert!(maxerr < 20.0 * rtol, "rtol {rtol}: max error {maxerr}");
            assert!(maxerr > 1e-3 * rtol, "suspiciously exact: {maxerr}");
        }
        // Tightening the tolerance costs more steps.
        let loose = dopri5(
            &mut Riccati,
            &[0.0, 5.0],
            &[1.0],
            &Rk45Options {
                rtol: 1e-5,
                ..Default::default()
            },
        )
        .unwrap();
        let tight = dopri5(
            &mut Riccati,
            &[0.0, 5.0],
            &[1.0],
            &Rk45Options {
                rtol: 1e-10,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(tight.stats.steps > 3 * loose.stats.steps);
        assert!((tight.y[1] - 1.0 / 26.0).abs() < 1e-10);
    }

    #[test]
    fn dopri5_respects_max_step_and_reports_bad_times() {
        let opt = Rk45Options {
            max_step: 0.01,
            ..Default::default()
        };
        let s = dopri5(&mut Riccati, &[0.0, 1.0], &[1.0], &opt).unwrap();
        assert!(s.stats.steps >= 100);
        assert!(dopri5(&mut Riccati, &[0.0, 1.0, 0.5], &[1.0], &opt).is_err());
        assert!(dopri5(&mut Riccati, &[0.0, f64::NAN], &[1.0], &opt).is_err());
    }

    /// y' = y^2 blows up at t = 1: a clear integration error, not a hang.
    struct BlowUp;
    impl OdeRhs for BlowUp {
        fn dim(&self) -> usize {
            1
        }
        fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> Result<()> {
            dy[0] = y[0] * y[0];
            Ok(())
        }
    }

    #[test]
    fn dopri5_reports_blow_up_with_its_time() {
        let e = dopri5(&mut BlowUp, &[0.0, 2.0], &[1.0], &Rk45Options::default()).unwrap_err();
        match e {
            Error::Integration { t, .. } => assert!((0.9..=1.0 + 1e-6).contains(&t), "t = {t}"),
            other => panic!("unexpected {other}"),
        }
    }
}
