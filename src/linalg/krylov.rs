//! GMRES for a dense operator given as a closure (the tangent systems
//! `(I - g_x) dx = g_c d` of the nonlinear inverse) and many right-hand
//! sides: [`gmres_many`] runs one independent Arnoldi process per right-hand
//! side in lockstep, so that each step applies the operator to all the
//! still-active columns at once (one pass over the operator's data for all
//! of them).
#![allow(non_snake_case)]

use nalgebra::DVector;

/// One right-hand side's Arnoldi process.
struct Arnoldi {
    beta: f64,
    V: Vec<DVector<f64>>,
    /// Column j: h_{0..=j+1, j}, rotated.
    H: Vec<Vec<f64>>,
    cs: Vec<f64>,
    sn: Vec<f64>,
    g: Vec<f64>,
    steps: usize,
    max_iter: usize,
    done: bool,
}

impl Arnoldi {
    fn new(b: &DVector<f64>, max_iter: usize) -> Self {
        let beta = b.norm();
        let done = !(beta > 0.0) || max_iter == 0;
        Arnoldi {
            beta,
            V: if done { Vec::new() } else { vec![b / beta] },
            H: Vec::new(),
            cs: Vec::new(),
            sn: Vec::new(),
            g: vec![beta],
            steps: 0,
            max_iter,
            done,
        }
    }

    /// Step j with `w = A V[j]`.
    fn step(&mut self, mut w: DVector<f64>, tol: f64) {
        let j = self.steps;
        let mut h = Vec::with_capacity(j + 2);
        for v in &self.V {
            let d = v.dot(&w);
            w.axpy(-d, v, 1.0);
            h.push(d);
        }
        let norm = w.norm();
        h.push(norm);
        // The earlier rotations, then this column's own.
        for i in 0..j {
            let (c, s) = (self.cs[i], self.sn[i]);
            let (x, y) = (h[i], h[i + 1]);
            h[i] = c * x + s * y;
            h[i + 1] = -s * x + c * y;
        }
        let r = h[j].hypot(h[j + 1]);
        let (c, s) = if r > 0.0 {
            (h[j] / r, h[j + 1] / r)
        } else {
            (1.0, 0.0)
        };
        h[j] = r;
        h[j + 1] = 0.0;
        self.cs.push(c);
        self.sn.push(s);
        self.g.push(-s * self.g[j]);
        self.g[j] *= c;
        self.H.push(h);
        self.steps = j + 1;
        if self.g[j + 1].abs() <= tol * self.beta || !(norm > 1e-300) || self.steps >= self.max_iter
        {
            self.done = true;
        } else {
            self.V.push(w / norm);
        }
    }

    /// Back-substitute the triangular system H y = g: x = V y.
    fn solution(&self, len: usize) -> (DVector<f64>, usize) {
        let m = self.steps;
        let mut y = vec![0.0; m];
        for i in (0..m).rev() {
            let mut acc = self.g[i];
            for k in i + 1..m {
                acc -= self.H[k][i] * y[k];
            }
            y[i] = acc / self.H[i][i];
        }
        let mut x = DVector::zeros(len);
        for (k, yk) in y.iter().enumerate() {
            x.axpy(*yk, &self.V[k], 1.0);
        }
        (x, m)
    }
}

/// GMRES for every `A x_j = b_j` from x_j = 0 (modified Gram-Schmidt
/// Arnoldi, Givens rotations), each for at most `max_iter[j]` steps or until
/// `|b_j - A x_j| <= tol |b_j|`: `a` applies A to a block of vectors (the
/// active columns). Each column's iterates are those of GMRES on it alone.
/// Returns each x_j and the steps it took.
pub(crate) fn gmres_many(
    a: &dyn Fn(&[&DVector<f64>]) -> Vec<DVector<f64>>,
    b: &[DVector<f64>],
    tol: f64,
    max_iter: &[usize],
) -> Vec<(DVector<f64>, usize)> {
    let mut runs: Vec<Arnoldi> = b
        .iter()
        .zip(max_iter)
        .map(|(b, &m)| Arnoldi::new(b, m))
        .collect();
    loop {
        let active: Vec<usize> = (0..runs.len()).filter(|&j| !runs[j].done).collect();
        if active.is_empty() {
            break;
        }
        let ws = {
            let vs: Vec<&DVector<f64>> = active
                .iter()
                .map(|&j| runs[j].V.last().expect("an active run has a basis vector"))
                .collect();
            a(&vs)
        };
        for (&j, w) in active.iter().zip(ws) {
            runs[j].step(w, tol);
        }
    }
    runs.iter()
        .zip(b)
        .map(|(r, b)| r.solution(b.len()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// Each column solves its own system (against a direct solve), in the
    /// steps GMRES on it alone takes, whatever the other columns do: n steps
    /// at most for an n x n system, fewer within the step budget.
    #[test]
    fn lockstep_columns_solve_their_own_systems() {
        let n = 12;
        let A = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                3.0 + i as f64
            } else {
                ((i * 7 + j * 3) % 5) as f64 * 0.3 - 0.6
            }
        });
        let bs: Vec<DVector<f64>> = (0..3)
            .map(|c| DVector::from_fn(n, |i, _| ((i + 2 * c) as f64).sin()))
            .chain(std::iter::once(DVector::zeros(n)))
            .collect();
        let a = |vs: &[&DVector<f64>]| vs.iter().map(|v| &A * *v).collect();
        let lu = A.clone().lu();
        let out = gmres_many(&a, &bs, 1e-13, &[50, 50, 50, 50]);
        for (b, (x, steps)) in bs.iter().zip(&out) {
            let want = lu.solve(b).unwrap();
            assert!(
                (x - &want).amax() <= 1e-11 * want.amax().max(1e-300),
                "{x} vs {want}"
            );
            assert!(*steps <= n);
        }
        assert_eq!(out[3].1, 0);
        // Alone, and with a smaller budget for one column.
        let alone = gmres_many(&a, &bs[1..2], 1e-13, &[50]);
        assert_eq!(alone[0].1, out[1].1);
        assert!((&alone[0].0 - &out[1].0).amax() == 0.0);
        let short = gmres_many(&a, &bs[..2], 1e-13, &[3, 50]);
        assert_eq!(short[0].1, 3);
        assert!((&short[1].0 - &out[1].0).amax() == 0.0);
    }
}
