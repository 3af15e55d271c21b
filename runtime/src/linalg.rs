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

/// In-place LU factorisation with partial pivoting of the `n x n` row-major `a`
/// (`P A = L U`, unit-diagonal L below, U on and above the diagonal); `pivots[k]` is the
/// row swapped into row k at step k. A zero pivot gives infinities or NaN, which the
/// caller's error control rejects.
pub(crate) fn lu_in_place(a: &mut [f64], n: usize, pivots: &mut [usize]) {
    for k in 0..n {
        let p = (k..n)
            .max_by(|&i, &j| a[i * n + k].abs().total_cmp(&a[j * n + k].abs()))
            .unwrap_or(k);
        pivots[k] = p;
        if p != k {
            for c in 0..n {
                a.swap(k * n + c, p * n + c);
            }
        }
        let inv = 1.0 / a[k * n + k];
        let (head, tail) = a.split_at_mut((k + 1) * n);
        let row_k = &head[k * n..];
        let pivot_row = &row_k[k + 1..n];
        for row in tail.chunks_exact_mut(n) {
            let f = row[k] * inv;
            row[k] = f;
            if f != 0.0 {
                for (x, p) in row[k + 1..].iter_mut().zip(pivot_row) {
                    *x -= f * p;
                }
            }
        }
    }
}

/// Overwrites `b` (n) with `A^-1 b` for the factors of [`lu_in_place`].
pub(crate) fn lu_solve(lu: &[f64], pivots: &[usize], b: &mut [f64]) {
    let n = b.len();
    for (k, &p) in pivots.iter().enumerate() {
        b.swap(k, p);
    }
    for i in 0..n {
        let row = &lu[i * n..i * n + i];
        b[i] -= dot(row, &b[..i]);
    }
    for i in (0..n).rev() {
        let row = &lu[i * n..(i + 1) * n];
        let s = dot(&row[i + 1..], &b[i + 1..]);
        b[i] = (b[i] - s) / row[i];
    }
}
