//! A banded matrix and its LU factorization with partial pivoting inside the
//! band (the linearized fixed point of the nonlinear inverse: a few grid nodes
//! wide, thousands of nodes long). Factoring costs `n kl (kl + ku)` flops,
//! each right-hand side `n (2 kl + ku)`.
//!
//! Row-major storage: row `i` keeps columns `i - kl ..= i + ku + kl` (the
//! extra `kl` hold the fill-in of row interchanges), so one elimination step
//! runs along contiguous rows.

/// A square matrix with `kl` sub- and `ku` super-diagonals.
#[derive(Debug, Clone)]
pub struct Banded {
    n: usize,
    kl: usize,
    ku: usize,
    /// Row width: `2 kl + ku + 1`.
    width: usize,
    a: Vec<f64>,
}

impl Banded {
    pub fn zeros(n: usize, kl: usize, ku: usize) -> Self {
        let width = 2 * kl + ku + 1;
        Banded {
            n,
            kl,
            ku,
            width,
            a: vec![0.0; n * width],
        }
    }

    pub fn n(&self) -> usize {
        self.n
    }

    #[inline]
    fn at(&self, i: usize, j: usize) -> usize {
        i * self.width + (j + self.kl - i)
    }

    /// `A[i, j] += v`; (i, j) must lie inside the band (a caller's bug otherwise).
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        assert!(
            i < self.n && j < self.n && j + self.kl >= i && j <= i + self.ku,
            "({i}, {j}) outside the band (n {}, kl {}, ku {})",
            self.n,
            self.kl,
            self.ku
        );
        let at = self.at(i, j);
        self.a[at] += v;
    }

    /// `y = A x` (for checking a factorization; before factoring only).
    pub fn mul(&self, x: &[f64]) -> Vec<f64> {
        (0..self.n)
            .map(|i| {
                let lo = i.saturating_sub(self.kl);
                let hi = (i + self.ku + 1).min(self.n);
                (lo..hi).map(|j| self.a[self.at(i, j)] * x[j]).sum()
            })
            .collect()
    }

    /// LU with partial pivoting inside the band. Err(column) at an exactly
    /// zero pivot column.
    pub fn factor(mut self) -> Result<BandedLu, usize> {
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        let mut piv = vec![0usize; n];
        let mut lower = vec![0.0; n * kl];
        for k in 0..n {
            let rows = (k + kl + 1).min(n);
            let cols = (k + kl + ku + 1).min(n);
            // Pivot: the largest |A[i, k]| among the rows the band reaches.
            let mut p = k;
            let mut best = self.a[self.at(k, k)].abs();
            for i in k + 1..rows {
                let v = self.a[self.at(i, k)].abs();
                if v > best {
                    best = v;
                    p = i;
                }
            }
            if !(best > 0.0) {
                return Err(k);
            }
            piv[k] = p;
            if p != k {
                for j in k..cols {
                    let (a, b) = (self.at(k, j), self.at(p, j));
                    self.a.swap(a, b);
                }
            }
            let d = self.a[self.at(k, k)];
            let pivot_row = self.at(k, k);
            for i in k + 1..rows {
                let m = self.a[self.at(i, k)] / d;
                lower[k * kl + (i - k - 1)] = m;
                if m == 0.0 {
                    continue;
                }
                let row = self.at(i, k);
                for j in 1..cols - k {
                    self.a[row + j] -= m * self.a[pivot_row + j];
                }
            }
        }
        Ok(BandedLu {
            u: self,
            lower,
            piv,
        })
    }
}

/// `P A = L U` of a [`Banded`] matrix: U in the band storage (upper bandwidth
/// `kl + ku`), L as the multipliers of each elimination step.
#[derive(Debug, Clone)]
pub struct BandedLu {
    u: Banded,
    lower: Vec<f64>,
    piv: Vec<usize>,
}

impl BandedLu {
    /// Solve `A X = B` in place for `B` row-major (n x p).
    pub fn solve(&self, b: &mut [f64], p: usize) {
        let (n, kl, ku) = (self.u.n, self.u.kl, self.u.ku);
        assert_eq!(b.len(), n * p, "right-hand side of {n} x {p}");
        if p == 1 {
            return self.solve_vector(b);
        }
        // L y = P b, one elimination step at a time.
        for k in 0..n {
            let q = self.piv[k];
            if q != k {
                for c in 0..p {
                    b.swap(k * p + c, q * p + c);
                }
            }
            let (head, tail) = b.split_at_mut((k + 1) * p);
            let bk = &head[k * p..];
            for i in 0..(kl.min(n - k - 1)) {
                let m = self.lower[k * kl + i];
                if m != 0.0 {
                    let row = &mut tail[i * p..(i + 1) * p];
                    row.iter_mut().zip(bk).for_each(|(r, v)| *r -= m * v);
                }
            }
        }
        // U x = y, from the last row up.
        for k in (0..n).rev() {
            let (head, tail) = b.split_at_mut((k + 1) * p);
            let bk = &mut head[k * p..];
            let hi = (k + kl + ku + 1).min(n);
            for j in k + 1..hi {
                let u = self.u.a[self.u.at(k, j)];
                if u != 0.0 {
                    let row = &tail[(j - k - 1) * p..(j - k) * p];
                    bk.iter_mut().zip(row).for_each(|(r, v)| *r -= u * v);
                }
            }
            let d = self.u.a[self.u.at(k, k)];
            bk.iter_mut().for_each(|r| *r /= d);
        }
    }

    /// [`BandedLu::solve`] for one right-hand side (the chord steps of the
    /// nonlinear inverse): the same operations as contiguous dot products
    /// and updates along the band's rows, without the per-entry slices of
    /// the many-column loop.
    fn solve_vector(&self, b: &mut [f64]) {
        let (n, kl, ku) = (self.u.n, self.u.kl, self.u.ku);
        for k in 0..n {
            b.swap(k, self.piv[k]);
            let bk = b[k];
            let m = kl.min(n - k - 1);
            let lower = &self.lower[k * kl..k * kl + m];
            b[k + 1..k + 1 + m]
                .iter_mut()
                .zip(lower)
                .for_each(|(r, l)| *r -= l * bk);
        }
        for k in (0..n).rev() {
            let hi = (k + kl + ku + 1).min(n);
            let at = self.u.at(k, k);
            let row = &self.u.a[at + 1..at + (hi - k)];
            let s: f64 = row.iter().zip(&b[k + 1..hi]).map(|(u, x)| u * x).sum();
            b[k] = (b[k] - s) / self.u.a[at];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn banded_lu_solves_like_dense_lu_and_needs_its_pivots() {
        let (n, kl, ku, p) = (40, 3, 2, 3);
        let mut a = Banded::zeros(n, kl, ku);
        let mut dense = DMatrix::zeros(n, n);
        for i in 0..n {
            for j in i.saturating_sub(kl)..(i + ku + 1).min(n) {
                // Small diagonal: without row interchanges this would lose digits.
                let v = if i == j {
                    1e-9
                } else {
                    ((3 * i + 7 * j) as f64).sin()
                };
                a.add(i, j, v);
                dense[(i, j)] = v;
            }
        }
        let x: Vec<f64> = (0..n * p).map(|k| (k as f64 * 0.37).cos()).collect();
        let xm = DMatrix::from_row_slice(n, p, &x);
        let bm = &dense * &xm;
        let mut b: Vec<f64> = bm.transpose().as_slice().to_vec();
        let col0: Vec<f64> = (0..n).map(|i| x[i * p]).collect();
        let ax = a.mul(&col0);
        for i in 0..n {
            assert!((ax[i] - bm[(i, 0)]).abs() < 1e-12);
        }
        let lu = a.factor().unwrap();
        let columns: Vec<Vec<f64>> = (0..p)
            .map(|c| (0..n).map(|i| b[i * p + c]).collect())
            .collect();
        lu.solve(&mut b, p);
        let err = b
            .iter()
            .zip(&x)
            .map(|(u, v)| (u - v).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-10, "error {err:e}");
        // One column at a time (the single right-hand side's own loop): the
        // same solution.
        for (c, mut col) in columns.into_iter().enumerate() {
            lu.solve(&mut col, 1);
            for i in 0..n {
                assert!((col[i] - b[i * p + c]).abs() < 1e-12, "column {c}, row {i}");
            }
        }
    }

    #[test]
    fn a_zero_column_is_reported() {
        let mut a = Banded::zeros(5, 1, 1);
        for i in 0..5 {
            if i != 2 {
                a.add(i, i, 1.0);
            }
        }
        assert_eq!(a.factor().unwrap_err(), 2);
    }
}
