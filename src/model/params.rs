//! Physical parameters of the robot (paper, Table 1), validated once.
#![allow(non_snake_case)]

use crate::error::{Error, Result};

/// How link 2's root angle is measured (MODEL.md Sec. 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RootConvention {
    /// `a2 = th0 + th1 + th2`: joint 2's angle from link 1's undeformed axis (default).
    Chord,
    /// `a2 = th0 + th1 + w1'(l1) + th2`: the motor turns with link 1's tip slope.
    Tangent,
}

impl RootConvention {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "chord" => Ok(RootConvention::Chord),
            "tangent" => Ok(RootConvention::Tangent),
            other => Err(Error::invalid(
                "root_convention",
                "\"chord\" or \"tangent\"",
                format!("{other:?}"),
            )),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            RootConvention::Chord => "chord",
            RootConvention::Tangent => "tangent",
        }
    }
}

/// Highest number of assumed modes per link that is supported.
pub const MAX_MODES: usize = 6;

/// Range of the derived physical quantities (SI units) the model computes with;
/// see [`RobotParams::validate`]. Far beyond any real robot, far inside f64.
pub const SCALE_RANGE: (f64, f64) = (1e-100, 1e100);

/// The robot's parameters, SI units. Pairs are (link 1, link 2).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotParams {
    /// l_k [m]
    pub link_length: [f64; 2],
    /// rho_k [kg/m]
    pub link_density: [f64; 2],
    /// EI_k [N m^2]
    pub link_EI: [f64; 2],
    /// m_ek [kg]: joint-2 housing at link 1's tip, payload at link 2's tip.
    pub tip_mass: [f64; 2],
    /// I_bk [kg m^2]: massless hubs turning with each link's root.
    pub hub_inertia: [f64; 2],
    /// m0 [kg]
    pub station_mass: f64,
    /// I0 [kg m^2], about the station's centre of mass.
    pub station_inertia: f64,
    /// (d, h) [m]: joint 1 in the station's body frame, from its centre of mass.
    pub mount_offset: [f64; 2],
    /// Clamped-free modes per link, 1..=6.
    pub n_modes: usize,
    /// Modal damping ratio, >= 0.
    pub zeta: f64,
    pub root_convention: RootConvention,
}

impl Default for RobotParams {
    /// The paper's robot (Table 1) with MODEL.md's defaults.
    fn default() -> Self {
        RobotParams {
            link_length: [5.0, 5.0],
            link_density: [0.2, 0.2],
            link_EI: [120.0, 120.0],
            tip_mass: [0.1, 0.1],
            hub_inertia: [20.0, 20.0],
            station_mass: 330.0,
            station_inertia: 3125.0,
            mount_offset: [1.0, 1.0],
            n_modes: 2,
            zeta: 0.01,
            root_convention: RootConvention::Chord,
        }
    }
}

fn positive(what: &str, v: f64) -> Result<()> {
    if !(v.is_finite() && v > 0.0) {
        return Err(Error::invalid(what, "finite and > 0", v));
    }
    Ok(())
}

fn non_negative(what: &str, v: f64) -> Result<()> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(Error::invalid(what, "finite and >= 0", v));
    }
    Ok(())
}

impl RobotParams {
    /// Check every field's physical range.
    pub fn validate(&self) -> Result<()> {
        for k in 0..2 {
            positive(&format!("link_length[{k}]"), self.link_length[k])?;
            positive(&format!("link_density[{k}]"), self.link_density[k])?;
            positive(&format!("link_EI[{k}]"), self.link_EI[k])?;
            non_negative(&format!("tip_mass[{k}]"), self.tip_mass[k])?;
            non_negative(&format!("hub_inertia[{k}]"), self.hub_inertia[k])?;
            if !self.mount_offset[k].is_finite() {
                return Err(Error::invalid(
                    format!("mount_offset[{k}]"),
                    "finite",
                    self.mount_offset[k],
                ));
            }
        }
        positive("station_mass", self.station_mass)?;
        positive("station_inertia", self.station_inertia)?;
        if !(1..=MAX_MODES).contains(&self.n_modes) {
            return Err(Error::invalid(
                "n_modes",
                format!("an integer in 1..={MAX_MODES}"),
                self.n_modes,
            ));
        }
        non_negative("zeta", self.zeta)?;
        self.check_scales()
    }

    /// The derived quantities the dynamics are built from (link masses and
    /// moments, modal stiffness, damping and frequencies, the station's
    /// inertia about the arm) must not exceed `SCALE_RANGE.1`, and the modal
    /// stiffness and frequencies (which the zero dynamics divide by and
    /// split by) must not fall below `SCALE_RANGE.0`: beyond that, products in
    /// the mass matrix and the zero dynamics overflow or underflow and would
    /// surface as NaN far from their cause. Masses and inertias may be as
    /// small as they like (a vanishing hub is a hub of zero inertia).
    fn check_scales(&self) -> Result<()> {
        let (lo, hi) = SCALE_RANGE;
        let within = |what: String, from: String, v: f64, lo: f64| -> Result<()> {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                let range = if lo > 0.0 {
                    format!("within {lo:.0e}..{hi:.0e}")
                } else {
                    format!("at most {hi:.0e}")
                };
                return Err(Error::invalid(
                    format!("{what} (from {from})"),
                    format!("{range} for the model to be computable"),
                    format!("{v:.3e}"),
                ));
            }
            Ok(())
        };
        let check = |what: String, from: String, v: f64| within(what, from, v, 0.0);
        let check_both = |what: String, from: String, v: f64| within(what, from, v, lo);
        // Largest clamped-free root in use, (2 n - 1) pi / 2 to 1e-3 (mode 1: 1.875).
        let z_max = ((2 * self.n_modes - 1) as f64 * std::f64::consts::FRAC_PI_2).max(1.875);
        let z_min = 1.875_f64;
        let mut reach = self.mount_offset[0].abs() + self.mount_offset[1].abs();
        for k in 0..2 {
            let (l, rho, ei, me) = (
                self.link_length[k],
                self.link_density[k],
                self.link_EI[k],
                self.tip_mass[k],
            );
            reach += l;
            let src = format!("link_length[{k}], link_density[{k}], tip_mass[{k}]");
            check(format!("mass of link {}", k + 1), src.clone(), rho * l + me)?;
            check(
                format!("second moment of link {}", k + 1),
                src,
                rho * l.powi(3) / 3.0 + me * l * l,
            )?;
            let src = format!("link_EI[{k}], link_length[{k}], link_density[{k}]");
            for (j, z) in [(1, z_min), (self.n_modes, z_max)] {
                let stiff = ei * (z / l).powi(4) * l;
                check_both(
                    format!("modal stiffness EI b^4 l of link {} mode {j}", k + 1),
                    src.clone(),
                    stiff,
                )?;
                let w = (stiff / (rho * l)).sqrt();
                check_both(
                    format!("beam frequency of link {} mode {j} [rad/s]", k + 1),
                    src.clone(),
                    w,
                )?;
                if self.zeta > 0.0 {
                    check(
                        format!("modal damping of link {} mode {j}", k + 1),
                        format!("{src}, zeta"),
                        2.0 * self.zeta * w * rho * l,
                    )?;
                }
            }
            check(
                format!("hub_inertia[{k}]"),
                "itself".into(),
                self.hub_inertia[k],
            )?;
        }
        check("station_mass".into(), "itself".into(), self.station_mass)?;
        check(
            "station_inertia".into(),
            "itself".into(),
            self.station_inertia,
        )?;
        check(
            "inertia of the whole robot about the station's centre".into(),
            "the masses, link_length and mount_offset".into(),
            self.total_mass() * reach * reach + self.station_inertia,
        )?;
        Ok(())
    }

    /// Number of generalized coordinates, 5 + 2 n_modes.
    pub fn n_dof(&self) -> usize {
        5 + 2 * self.n_modes
    }

    /// Total mass [kg].
    pub fn total_mass(&self) -> f64 {
        self.station_mass
            + (0..2)
                .map(|k| self.link_density[k] * self.link_length[k] + self.tip_mass[k])
                .sum::<f64>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_robot_is_valid_and_weighs_332_2_kg() {
        let p = RobotParams::default();
        p.validate().unwrap();
        assert!((p.total_mass() - 332.2).abs() < 1e-12);
        assert_eq!(p.n_dof(), 9);
    }

    #[test]
    fn bad_parameters_are_named() {
        let mut p = RobotParams::default();
        p.link_EI[1] = -1.0;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("link_EI[1]"), "{e}");
        let p = RobotParams {
            n_modes: 7,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("n_modes"));
        let p = RobotParams {
            zeta: f64::NAN,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("zeta"));
        assert!(RootConvention::parse("elbow").is_err());
    }
}
