//! Anderson mixing of a fixed-point iteration `x = g(x)`: the next iterate
//! from a least-squares combination of the last few residuals.
#![allow(non_snake_case)]

use nalgebra::{DMatrix, DVector};

/// Anderson mixing (type II) for the fixed point x = g(x).
pub(crate) struct Anderson {
    memory: usize,
    dx: Vec<DVector<f64>>,
    df: Vec<DVector<f64>>,
    last: Option<(DVector<f64>, DVector<f64>)>,
}

impl Anderson {
    pub(crate) fn new(memory: usize) -> Self {
        Anderson {
            memory,
            dx: vec![],
            df: vec![],
            last: None,
        }
    }

    /// Next iterate from x and g(x).
    pub(crate) fn step(&mut self, x: DVector<f64>, gx: DVector<f64>) -> DVector<f64> {
        let f = &gx - &x;
        if self.memory == 0 {
            return gx;
        }
        if let Some((x0, f0)) = self.last.take() {
            self.dx.push(&x - x0);
            self.df.push(&f - f0);
            if self.dx.len() > self.memory {
                self.dx.remove(0);
                self.df.remove(0);
            }
        }
        self.last = Some((x.clone(), f.clone()));
        let finite = |v: &DVector<f64>| v.iter().all(|a| a.is_finite());
        if !finite(&f) || !self.df.iter().all(finite) || !self.dx.iter().all(finite) {
            // A diverging iterate: forget the history (an SVD of inf never ends).
            self.dx.clear();
            self.df.clear();
            self.last = None;
            return gx;
        }
        if self.df.is_empty() {
            return gx;
        }
        // gamma = argmin |f - F gamma| by modified Gram-Schmidt on the few
        // columns of F (O(len m^2), dropping columns that add nothing new).
        let m = self.df.len();
        let mut Q: Vec<DVector<f64>> = Vec::with_capacity(m);
        let mut R = DMatrix::zeros(m, m);
        let mut kept = Vec::with_capacity(m);
        let big = self.df.iter().map(|c| c.norm()).fold(0.0, f64::max);
        for (i, col) in self.df.iter().enumerate() {
            let mut v = col.clone();
            for (r, q) in Q.iter().enumerate() {
                let d = q.dot(&v);
                R[(r, i)] = d;
                v.axpy(-d, q, 1.0);
            }
            let norm = v.norm();
            if !(norm > 1e-12 * big) {
                continue;
            }
            R[(Q.len(), i)] = norm;
            Q.push(v / norm);
            kept.push(i);
        }
        if kept.is_empty() {
            return gx;
        }
        // R restricted to the kept columns is upper triangular: back-substitute.
        let rhs: Vec<f64> = Q.iter().map(|q| q.dot(&f)).collect();
        let mut gamma = vec![0.0; m];
        for r in (0..kept.len()).rev() {
            let mut acc = rhs[r];
            for c in r + 1..kept.len() {
                acc -= R[(r, kept[c])] * gamma[kept[c]];
            }
            gamma[kept[r]] = acc / R[(r, kept[r])];
        }
        let mut next = gx;
        for (i, g) in gamma.iter().enumerate() {
            next -= (&self.dx[i] + &self.df[i]) * *g;
        }
        next
    }
}
