//! Dense linear algebra on row-major slices: the in-place Cholesky factorisation and
//! solves of the right-hand side's locked coordinates and of the structured W-matrix,
//! and their dot product.

/// In-place Cholesky factorisation `A = L L^T` of the symmetric positive definite
/// `n x n` row-major `a` (lower triangle read and overwritten; the upper part is not
/// touched), column by column so that every dot product runs over contiguous row
/// prefixes. `inv_pivot` (n) receives `1 / L_jj`. A non-positive pivot (a broken
/// state) gives NaN, which the caller's error control rejects.
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize, inv_pivot: &mut [f64]) {
    for j in 0..n {
        let rest = &mut a[j * n..];
        let (row_j, below) = rest.split_at_mut(n);
        let d = (row_j[j] - dot(&row_j[..j], &row_j[..j])).sqrt();
        row_j[j] = d;
        let inv_d = 1.0 / d;
        inv_pivot[j] = inv_d;
        for row_i in below.chunks_exact_mut(n) {
            row_i[j] = (row_i[j] - dot(&row_i[..j], &row_j[..j])) * inv_d;
        }
    }
}

/// Overwrites `w` (n) with `(L L^T)^-1 w` for a factor of [`cholesky_in_place`].
pub(crate) fn cholesky_solve(factor: &[f64], inv_pivot: &[f64], w: &mut [f64]) {
    let n = w.len();
    for (i, row) in factor.chunks_exact(n).enumerate() {
        w[i] = (w[i] - dot(&row[..i], &w[..i])) * inv_pivot[i];
    }
    // L^T x = w by columns of L^T (rows of L): subtract each solved x_i at once.
    for (i, row) in factor.chunks_exact(n).enumerate().rev() {
        let xi = w[i] * inv_pivot[i];
        w[i] = xi;
        for (wk, l) in w[..i].iter_mut().zip(&row[..i]) {
            *wk -= l * xi;
        }
    }
}

/// Dot product with four partial sums, so the additions do not form one long
/// dependency chain (the triangular solves are latency bound otherwise).
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ac, bc) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ar, br) = (ac.remainder(), bc.remainder());
    for (x, y) in ac.zip(bc) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ar.iter().zip(br) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}
