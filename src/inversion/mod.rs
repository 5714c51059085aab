//! The stable inverse: from a desired output of a family to psi* and the
//! torque, on the linearized zero dynamics (the paper's (11)-(15)) or on the
//! full nonlinear ones ([`nonlinear`]).
//!
//! - `harmonic`: the closed form for the harmonics (5), (11)-(13);
//! - `spline`: the exact span-by-span inverse of the splines, (11)-(13);
//! - `evaluate`: any such family to psi* (14) and the torque (15) at every time;
//! - `psi_torque`: the maps of (14) and (15), values and coefficient columns;
//! - [`samples`]: the one struct of inverse samples and its signal list;
//! - [`nonlinear`]: the nonlinear inverse on a uniform grid.
//!
//! The entry points are free functions of (robot, zero dynamics, family,
//! times) that check their own preconditions (the robot the zero dynamics
//! belong to, the output size, the exponent window) and return `Err`.

mod evaluate;
mod harmonic;
pub mod nonlinear;
mod psi_torque;
pub mod samples;
mod spline;

pub use evaluate::{evaluate_family, FamilyColumns, OutputBuf, OutputColumns};
pub use harmonic::HarmonicInverse;
pub use psi_torque::TorqueModel;
pub use samples::InverseSamples;
pub use spline::{phi, SplineInverse};

use nalgebra::DVector;

use crate::error::{check_finite, Error, Result};
use crate::family::OutputFamily;
use crate::limits::check_output_size;
use crate::model::Robot;
use crate::zero_dynamics::{ZeroDynamics, TAIL_DECAY};

/// Largest `|J| t` a matrix exponential of the inverse may see: beyond ~1e30
/// nalgebra's scaling-and-squaring overflows and never returns.
pub const MAX_EXPONENT: f64 = 1e20;

/// The times within which the inverse's exponentials are evaluated, (lo, hi):
/// 60 tail lengths past the horizon every tail is below 1e-360, i.e. exactly
/// zero in f64 (the tails are submultiplicative: ||e^{J k T}|| <= ||e^{J T}||^k).
/// Fails when tf itself is too long for the matrix exponential.
#[allow(clippy::neg_cmp_op_on_partial_ord)] // a NaN must fail the check too
pub fn exponent_window(zd: &ZeroDynamics, tf: f64) -> Result<(f64, f64)> {
    let jn = zd.J_s.norm().max(zd.J_u.norm());
    if !(jn * tf <= MAX_EXPONENT) {
        return Err(Error::invalid(
            "tf",
            format!(
                "at most {:.3e} s for these zero dynamics (|J| tf <= {MAX_EXPONENT:.0e}: beyond it the matrix exponentials overflow)",
                MAX_EXPONENT / jn
            ),
            format!("{tf:e} s"),
        ));
    }
    let (pre, post) = zd.tail_lengths(TAIL_DECAY);
    Ok((-60.0 * pre, tf + 60.0 * post))
}

/// The linear stable inverse of `family` at the times `t` [s] (closed form
/// for the harmonics, exact span by span for the splines), with coefficient
/// derivatives when `derivatives` is set. Checks that `zd` belongs to
/// `robot` and that the output fits [`crate::limits::MAX_OUTPUT_VALUES`]
/// before allocating; times far outside the horizon are evaluated at the
/// exponent window's edge (every tail is exactly 0 there), and the samples
/// are returned at the times asked for, every signal finite.
pub fn stable_inverse(
    robot: &Robot,
    zd: &ZeroDynamics,
    family: &OutputFamily,
    t: &[f64],
    torque: TorqueModel,
    derivatives: bool,
) -> Result<InverseSamples> {
    prepared_for(robot, zd, family, t, torque, derivatives)?.evaluate(t, derivatives)
}

/// The inverse of `family` prepared for the times `t`, their checks first
/// (finite, `zd` of `robot`, the output within
/// [`crate::limits::MAX_OUTPUT_VALUES`] before anything is allocated): what
/// [`stable_inverse`] evaluates, for callers that evaluate it otherwise
/// (the planner's q, v, v' alone: [`PreparedInverse::evaluate_station`]).
pub fn prepared_for<'a>(
    robot: &'a Robot,
    zd: &'a ZeroDynamics,
    family: &OutputFamily,
    t: &[f64],
    torque: TorqueModel,
    derivatives: bool,
) -> Result<PreparedInverse<'a>> {
    check_finite("t", t)?;
    zd.check_robot(robot)?;
    check_samples_size(robot, zd, family, t.len(), derivatives)?;
    PreparedInverse::new(robot, zd, family, torque)
}

/// The samples of `m` times (every signal, the derivatives if asked for)
/// within [`crate::limits::MAX_OUTPUT_VALUES`], checked before anything is
/// allocated (naming `t`).
pub fn check_samples_size(
    robot: &Robot,
    zd: &ZeroDynamics,
    family: &OutputFamily,
    m: usize,
    derivatives: bool,
) -> Result<()> {
    let per_time =
        InverseSamples::values_per_time(zd.n_q(), robot.n_dof(), family.n_coeffs(), derivatives);
    check_output_size("t", &format!("{m} times"), m as f64, per_time)
}

/// The linear stable inverse of one family member built once (its maps of
/// the coefficients: the resolvents, matrix exponentials and modal sums of
/// (11)-(13), or the splines' span-by-span inverse) and evaluated at any
/// times: what [`stable_inverse`] does in one call, for callers that
/// evaluate the same member many times (the planner's survey refines its
/// peaks in rounds of a few times each, where building the inverse cost
/// more than evaluating it).
pub struct PreparedInverse<'a> {
    robot: &'a Robot,
    zd: &'a ZeroDynamics,
    inv: Box<dyn FamilyColumns + Sync + 'a>,
    c: DVector<f64>,
    torque: TorqueModel,
    window: (f64, f64),
    horizon: (f64, f64),
    tf: f64,
}

impl<'a> PreparedInverse<'a> {
    /// The inverse of `family` on `zd` (which must belong to `robot`).
    pub fn new(
        robot: &'a Robot,
        zd: &'a ZeroDynamics,
        family: &OutputFamily,
        torque: TorqueModel,
    ) -> Result<Self> {
        zd.check_robot(robot)?;
        let tf = family.tf();
        // Far outside the horizon every tail has decayed to exactly 0 in f64:
        // evaluating there at the window's edge gives the same numbers without
        // matrix exponentials of huge arguments (which never return).
        let window = exponent_window(zd, tf)?;
        let (pre, post) = zd.tail_lengths(TAIL_DECAY);
        let (inv, c) = linear_inverse(robot, zd, family, torque)?;
        Ok(PreparedInverse {
            robot,
            zd,
            inv,
            c,
            torque,
            window,
            horizon: (-pre, tf + post),
            tf,
        })
    }

    /// The samples at the times `t` [s] (with coefficient derivatives when
    /// `derivatives` is set), returned at the times asked for, every signal
    /// finite. The caller checks the output's size
    /// ([`crate::limits::check_output_size`]), as [`stable_inverse`] does.
    pub fn evaluate(&self, t: &[f64], derivatives: bool) -> Result<InverseSamples> {
        self.run(t, |ts| {
            evaluate_family(
                self.robot,
                self.zd,
                self.inv.as_ref(),
                &self.c,
                ts,
                self.torque,
                derivatives,
                self.horizon,
            )
        })
    }

    /// q, v, v' with their coefficient derivatives at the times `t` (the
    /// same numbers as [`PreparedInverse::evaluate`] with derivatives), every
    /// other signal of the samples left empty: the planner's affine maps.
    pub(crate) fn evaluate_station(&self, t: &[f64]) -> Result<InverseSamples> {
        self.run(t, |ts| {
            evaluate::evaluate_station_columns(
                self.zd,
                self.robot.n_dof(),
                self.inv.as_ref(),
                &self.c,
                ts,
                self.horizon,
            )
        })
    }

    /// `eval` at `t` clamped to the exponent window, checked finite, at `t`.
    fn run(
        &self,
        t: &[f64],
        eval: impl FnOnce(&[f64]) -> Result<InverseSamples>,
    ) -> Result<InverseSamples> {
        check_finite("t", t)?;
        let (lo, hi) = self.window;
        let inside: Vec<f64> = t.iter().map(|&x| x.clamp(lo, hi)).collect();
        let s = eval(&inside).and_then(|s| s.check_finite().map(|_| s));
        let tf = self.tf;
        let mut s = s.map_err(|e| match e {
            // Every input was finite: a NaN inside is an overflow of the maneuver's scale.
            Error::NotFinite { what, found } => Error::invalid(
                "the maneuver",
                "slow and small enough for the stable inverse to stay finite",
                format!("tf = {tf:e} s: {what} = {found}"),
            ),
            other => other,
        })?;
        s.t = t.to_vec();
        Ok(s)
    }
}

/// Stable inverses of many trajectories (each with its zero dynamics) at the
/// shared times `t`, in parallel; each item is [`stable_inverse`] of it, the
/// first failing item (by index) the error. The whole output (items x times)
/// is checked against the cap before anything runs.
pub fn stable_inverse_many(
    robot: &Robot,
    items: &[(&ZeroDynamics, OutputFamily)],
    t: &[f64],
    torque: TorqueModel,
    derivatives: bool,
) -> Result<Vec<InverseSamples>> {
    check_finite("t", t)?;
    let (mut per_time, nd) = (0, robot.n_dof());
    for (zd, family) in items {
        zd.check_robot(robot)?;
        let size = InverseSamples::values_per_time(zd.n_q(), nd, family.n_coeffs(), derivatives);
        per_time = per_time.max(size);
    }
    let n = items.len();
    let what = format!("{n} trajectories x {} times", t.len());
    check_output_size("t", &what, n as f64 * t.len() as f64, per_time)?;
    crate::parallel::map_parallel(items, |(zd, family)| {
        stable_inverse(robot, zd, family, t, torque, derivatives)
    })
}

/// The exact linear inverse of the family's desired output as maps of its
/// flat coefficients, and those coefficients: what both the linear and the
/// nonlinear inverse evaluate.
pub fn linear_inverse<'a>(
    robot: &'a Robot,
    zd: &'a ZeroDynamics,
    family: &OutputFamily,
    torque: TorqueModel,
) -> Result<(Box<dyn FamilyColumns + Sync + 'a>, DVector<f64>)> {
    Ok(match family {
        OutputFamily::Harmonic(h) => (
            Box::new(HarmonicInverse::new(robot, zd, h.clone(), torque)?),
            DVector::from_iterator(2 * h.n_harmonics(), h.coeffs.iter().flatten().copied()),
        ),
        OutputFamily::Spline { basis, coeffs, .. } => {
            let ((y0, yf), tf) = (family.ends(), family.tf());
            (
                Box::new(SplineInverse::new(zd, basis.clone(), y0, yf, tf)?),
                DVector::from_column_slice(coeffs),
            )
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::family::harmonic::Harmonic;
    use crate::limits::MAX_OUTPUT_VALUES;
    use crate::model::params::RobotParams;

    const DEG: f64 = std::f64::consts::PI / 180.0;

    #[test]
    fn batches_equal_the_loop_of_single_calls() {
        let robot = Robot::new(RobotParams::default()).unwrap();
        let (y0, yf) = ([-45.0 * DEG, 45.0 * DEG], [40.0 * DEG, 140.0 * DEG]);
        let zd = ZeroDynamics::new(&robot, [-2.5 * DEG, 92.5 * DEG]).unwrap();
        let items: Vec<(&ZeroDynamics, OutputFamily)> = [10.0, 11.5, 13.0]
            .iter()
            .map(|&tf| {
                (
                    &zd,
                    OutputFamily::Harmonic(Harmonic::cycloidal(y0, yf, tf, 3).unwrap()),
                )
            })
            .collect();
        let ts: Vec<f64> = (0..50).map(|i| -2.0 + 0.35 * i as f64).collect();
        let inv = stable_inverse_many(&robot, &items, &ts, TorqueModel::Nonlinear, true).unwrap();
        for ((zd, family), s) in items.iter().zip(&inv) {
            let OutputFamily::Harmonic(traj) = family else {
                unreachable!()
            };
            let inverse = HarmonicInverse::new(&robot, zd, traj.clone(), TorqueModel::Nonlinear);
            let one = inverse.and_then(|inv| inv.evaluate(&ts, true)).unwrap();
            assert_eq!((&s.u, &s.du_dc), (&one.u, &one.du_dc));
        }
    }

    /// The output is estimated before anything is allocated: 1e8 times (and
    /// 1000 trajectories x 1e6 times) are refused at once, naming `t`. The
    /// times are a slice the caller already holds; nothing per time is built.
    #[test]
    fn outputs_past_the_cap_are_refused_before_allocating() {
        let robot = Robot::new(RobotParams::default()).unwrap();
        let zd = ZeroDynamics::new(&robot, [-2.5 * DEG, 92.5 * DEG]).unwrap();
        let family = OutputFamily::Harmonic(
            Harmonic::cycloidal(
                [-45.0 * DEG, 45.0 * DEG],
                [40.0 * DEG, 140.0 * DEG],
                10.0,
                3,
            )
            .unwrap(),
        );
        let per_time = InverseSamples::values_per_time(zd.n_q(), robot.n_dof(), 6, false);
        let m = MAX_OUTPUT_VALUES / per_time + 1;
        let t: Vec<f64> = (0..m).map(|i| i as f64 * 1e-6).collect();
        let start = std::time::Instant::now();
        let e = stable_inverse(&robot, &zd, &family, &t, TorqueModel::Linear, false).unwrap_err();
        assert!(matches!(e, Error::InvalidParameter { .. }));
        let (msg, size) = (
            e.to_string(),
            format!("{m} times of {per_time} values each"),
        );
        let cap = "t must be small enough for at most 268435456 output values";
        assert!(msg.starts_with(cap) && msg.contains(&size), "{msg}");
        let items: Vec<(&ZeroDynamics, OutputFamily)> =
            (0..1000).map(|_| (&zd, family.clone())).collect();
        let e = stable_inverse_many(&robot, &items, &t[..1_000_000], TorqueModel::Linear, false)
            .unwrap_err();
        assert!(
            e.to_string().contains("1000 trajectories x 1000000 times"),
            "{e}"
        );
        assert!(start.elapsed().as_secs_f64() < 1.0);
    }
}
