//! Restarted GMRES for a dense operator given as a closure (the tangent
//! systems `(I - g_x) dx = g_c d` of the nonlinear inverse).
#![allow(non_snake_case)]

use nalgebra::DVector;

/// GMRES for `A x = b` from x = 0 (modified Gram-Schmidt Arnoldi, Givens
/// rotations), at most `max_iter` steps or until `|b - A x| <= tol |b|`.
/// Returns x and the steps taken.
pub(crate) fn gmres(
    a: &dyn Fn(&DVector<f64>) -> DVector<f64>,
    b: &DVector<f64>,
    tol: f64,
    max_iter: usize,
) -> (DVector<f64>, usize) {
    let beta = b.norm();
    if !(beta > 0.0) || max_iter == 0 {
        return (DVector::zeros(b.len()), 0);
    }
    let mut V = vec![b / beta];
    let mut H: Vec<Vec<f64>> = Vec::new(); // column j: h_{0..=j+1, j}
    let (mut cs, mut sn): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut g = vec![beta];
    let mut steps = 0;
    for j in 0..max_iter {
        let mut w = a(&V[j]);
        let mut h = Vec::with_capacity(j + 2);
        for v in &V {
            let d = v.dot(&w);
            w.axpy(-d, v, 1.0);
            h.push(d);
        }
        let norm = w.norm();
        h.push(norm);
        // The earlier rotations, then this column's own.
        for i in 0..j {
            let (c, s) = (cs[i], sn[i]);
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
        cs.push(c);
        sn.push(s);
        g.push(-s * g[j]);
        g[j] *= c;
        H.push(h);
        steps = j + 1;
        if g[j + 1].abs() <= tol * beta || !(norm > 1e-300) {
            break;
        }
        V.push(w / norm);
    }
    // Back-substitute the triangular system H y = g.
    let m = steps;
    let mut y = vec![0.0; m];
    for i in (0..m).rev() {
        let mut acc = g[i];
        for k in i + 1..m {
            acc -= H[k][i] * y[k];
        }
        y[i] = acc / H[i][i];
    }
    let mut x = DVector::zeros(b.len());
    for (k, yk) in y.iter().enumerate() {
        x.axpy(*yk, &V[k], 1.0);
    }
    (x, steps)
}
