//! A dense kernel over blocks of vectors stored side by side (row-major, the
//! block's column index innermost), for operators applied to many vectors at
//! once (the nonlinear inverse's tangents along many directions).

/// `Y += sign A X` for a row-major A (r x c) and row-major blocks X (c x m),
/// Y (r x m): each entry of A scales one contiguous row of X (an axpy over
/// the block's m columns).
#[inline]
pub fn gemm(a: &[f64], x: &[f64], y: &mut [f64], sign: f64, m: usize) {
    let c = x.len() / m;
    for (i, yi) in y.chunks_exact_mut(m).enumerate() {
        let row = &a[i * c..(i + 1) * c];
        for (aij, xj) in row.iter().zip(x.chunks_exact(m)) {
            let s = sign * aij;
            for (yv, xv) in yi.iter_mut().zip(xj) {
                *yv += s * xv;
            }
        }
    }
}
