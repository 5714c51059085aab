//! The one struct of inverse samples, and the one list of its signals: their
//! names (as Python sees them), their row shapes, and which are coefficient
//! derivatives. Allocation, the finiteness check, size estimates and the
//! conversion to Python all walk [`SIGNALS`].

use crate::error::{check_finite, Result};

/// The stable inverse sampled at times `t`. Arrays are row-major with one row
/// per time; the coefficient derivatives `d*_dc` have shape
/// `(m, width, n_c)` with coefficient index `2 i + k` for `c[i][k]`.
#[derive(Debug, Clone, Default)]
pub struct InverseSamples {
    pub t: Vec<f64>,
    pub n_q: usize,
    pub n_dof: usize,
    pub n_c: usize,
    pub y_d: Vec<f64>,
    pub dy_d: Vec<f64>,
    pub ddy_d: Vec<f64>,
    pub q: Vec<f64>,
    pub dq: Vec<f64>,
    pub ddq: Vec<f64>,
    pub v: Vec<f64>,
    pub dv: Vec<f64>,
    pub ddv: Vec<f64>,
    pub theta: Vec<f64>,
    pub psi: Vec<f64>,
    pub dpsi: Vec<f64>,
    pub ddpsi: Vec<f64>,
    pub u: Vec<f64>,
    // The `*_dc` names are the keys Python reads; `d` before a signal means a
    // time derivative everywhere else (`dv` = v'), the `_dc` suffix a
    // derivative in the family coefficients.
    /// `d q / d c`: the elastic coordinates' derivative in the coefficients.
    pub dq_dc: Vec<f64>,
    /// `d v / d c`: the station pose v = (x0, y0, th0) differentiated in the coefficients
    /// (not a time derivative; that is `dv`).
    pub dv_dc: Vec<f64>,
    /// `d v' / d c`: the derivative of the time derivative `dv` in the coefficients.
    pub ddv_dc: Vec<f64>,
    /// `d u / d c`: the torque's derivative in the coefficients.
    pub du_dc: Vec<f64>,
    /// `(t_start, t_end)`: where the tails have decayed to `TAIL_DECAY`.
    pub horizon: (f64, f64),
}

/// The rows of one sample of a signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rows {
    Fixed(usize),
    /// n_q, the elastic coordinates.
    Q,
    /// n_dof, the whole configuration psi.
    Dof,
}

/// One signal of [`InverseSamples`].
pub struct Signal {
    pub name: &'static str,
    pub rows: Rows,
    /// A derivative in the coefficients: each sample is `rows x n_c`.
    pub per_coefficient: bool,
    pub get: fn(&InverseSamples) -> &Vec<f64>,
    get_mut: fn(&mut InverseSamples) -> &mut Vec<f64>,
}

macro_rules! signal {
    ($name:ident, $rows:expr, $dc:expr) => {
        Signal {
            name: stringify!($name),
            rows: $rows,
            per_coefficient: $dc,
            get: |s| &s.$name,
            get_mut: |s| &mut s.$name,
        }
    };
}

/// The [`SIGNALS`] array from rows of `rows, per_coefficient: names`.
macro_rules! signal_table {
    ($($rows:expr, $dc:literal: $($name:ident),+;)*) => {
        [$($(signal!($name, $rows, $dc)),+),*]
    };
}

/// Every signal, in the order Python lists them: each row one shape, for a
/// signal and its time derivatives, or the coefficient derivatives.
pub const SIGNALS: [Signal; 18] = signal_table![
    Rows::Fixed(2), false: y_d, dy_d, ddy_d;
    Rows::Q, false: q, dq, ddq;
    Rows::Fixed(3), false: v, dv, ddv;
    Rows::Fixed(2), false: theta;
    Rows::Dof, false: psi, dpsi, ddpsi;
    Rows::Fixed(2), false: u;
    Rows::Q, true: dq_dc;
    Rows::Fixed(3), true: dv_dc, ddv_dc;
    Rows::Fixed(2), true: du_dc;
];

/// The signals present with or without coefficient derivatives.
pub fn signals(derivatives: bool) -> impl Iterator<Item = &'static Signal> {
    SIGNALS
        .iter()
        .filter(move |s| derivatives || !s.per_coefficient)
}

impl Signal {
    /// The signal's values, moved out of `s` (left empty).
    pub fn take(&self, s: &mut InverseSamples) -> Vec<f64> {
        std::mem::take((self.get_mut)(s))
    }

    /// The shape of one sample: `[rows]` or `[rows, n_c]`.
    pub fn sample_shape(&self, n_q: usize, n_dof: usize, n_c: usize) -> Vec<usize> {
        let rows = match self.rows {
            Rows::Fixed(r) => r,
            Rows::Q => n_q,
            Rows::Dof => n_dof,
        };
        if self.per_coefficient {
            vec![rows, n_c]
        } else {
            vec![rows]
        }
    }
}

impl InverseSamples {
    /// Empty signals of the given sizes with room for `m` samples each.
    pub fn with_capacity(
        n_q: usize,
        n_dof: usize,
        n_c: usize,
        m: usize,
        derivatives: bool,
    ) -> Self {
        let mut s = InverseSamples {
            n_q,
            n_dof,
            n_c,
            ..Default::default()
        };
        for sig in signals(derivatives) {
            let w: usize = sig.sample_shape(n_q, n_dof, n_c).iter().product();
            *(sig.get_mut)(&mut s) = Vec::with_capacity(m * w);
        }
        s
    }

    /// f64 values of one sample of every signal (the times included).
    pub fn values_per_time(n_q: usize, n_dof: usize, n_c: usize, derivatives: bool) -> usize {
        1 + signals(derivatives)
            .map(|sig| sig.sample_shape(n_q, n_dof, n_c).iter().product::<usize>())
            .sum::<usize>()
    }

    /// Every signal finite, or the first that is not.
    pub fn check_finite(&self) -> Result<()> {
        for sig in &SIGNALS {
            check_finite(sig.name, (sig.get)(self))?;
        }
        Ok(())
    }
}
