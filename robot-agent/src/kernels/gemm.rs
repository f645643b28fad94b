//! Safe single-precision matrix products on row-major slices, over the `gemm` crate (the
//! kernels candle's CPU backend uses; the workspace enables their AVX-512 variants, chosen
//! at run time).
//!
//! This is the one module of the workspace that needs `unsafe`: `gemm::gemm` takes raw
//! pointers and strides. [`matmul`] checks every slice length against the shapes before
//! the call, so the kernel never reads or writes outside the slices it was given.

#![expect(
    unsafe_code,
    reason = "gemm::gemm takes raw pointers; lengths are checked before the call"
)]

/// How an operand is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Op {
    /// As stored (row-major).
    N,
    /// Transposed: the slice holds the transpose, row-major.
    T,
}

/// Row and column strides of an `rows x cols` operand stored row-major as itself (`N`) or
/// as its transpose (`T`).
fn strides(op: Op, rows: usize, cols: usize) -> (isize, isize) {
    match op {
        Op::N => (cols as isize, 1),
        Op::T => (1, rows as isize),
    }
}

/// `c = a * b` (or `c += a * b` with `accumulate`), where `a` is `m x k` and `b` is `k x n`
/// after applying `op_a` / `op_b`, and `c` is `m x n`, all row-major.
///
/// # Panics
/// If a slice is shorter than its shape requires.
#[expect(
    clippy::too_many_arguments,
    reason = "a BLAS-style product: three shapes, two operands with their modes, the destination"
)]
pub fn matmul(
    m: usize,
    n: usize,
    k: usize,
    a: &[f32],
    op_a: Op,
    b: &[f32],
    op_b: Op,
    c: &mut [f32],
    accumulate: bool,
) {
    assert!(
        a.len() >= m * k,
        "lhs holds {} values, needs {}",
        a.len(),
        m * k
    );
    assert!(
        b.len() >= k * n,
        "rhs holds {} values, needs {}",
        b.len(),
        k * n
    );
    assert!(
        c.len() >= m * n,
        "dst holds {} values, needs {}",
        c.len(),
        m * n
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return;
    }
    let (a_rs, a_cs) = strides(op_a, m, k);
    let (b_rs, b_cs) = strides(op_b, k, n);
    let threads = candle_core::utils::get_num_threads();
    let parallelism = if threads > 1 && m * n * k >= 1 << 18 {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: the asserts above guarantee that every element the strides address lies inside
    // its slice: a spans (m - 1) * a_rs + (k - 1) * a_cs < m * k, likewise b and c; the
    // destination is borrowed mutably and does not alias the operands (distinct borrows).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            parallelism,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(m: usize, n: usize, k: usize, a: &[f32], oa: Op, b: &[f32], ob: Op) -> Vec<f32> {
        let at = |i: usize, p: usize| match oa {
            Op::N => a[i * k + p],
            Op::T => a[p * m + i],
        };
        let bt = |p: usize, j: usize| match ob {
            Op::N => b[p * n + j],
            Op::T => b[j * k + p],
        };
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| at(i, p) * bt(p, j)).sum();
            }
        }
        c
    }

    #[test]
    fn every_transpose_combination_matches_the_naive_product() {
        let (m, n, k) = (7, 5, 11);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.11).cos()).collect();
        for oa in [Op::N, Op::T] {
            for ob in [Op::N, Op::T] {
                let want = naive(m, n, k, &a, oa, &b, ob);
                let mut c = vec![9.0; m * n];
                matmul(m, n, k, &a, oa, &b, ob, &mut c, false);
                for (x, y) in c.iter().zip(&want) {
                    assert!((x - y).abs() < 1e-5, "{oa:?}{ob:?}: {x} vs {y}");
                }
                // Accumulating adds the product once more.
                matmul(m, n, k, &a, oa, &b, ob, &mut c, true);
                for (x, y) in c.iter().zip(&want) {
                    assert!((x - 2.0 * y).abs() < 1e-5, "{oa:?}{ob:?} accumulate");
                }
            }
        }
    }

    #[test]
    fn short_slices_are_refused() {
        let r = std::panic::catch_unwind(|| {
            let mut c = vec![0.0; 4];
            matmul(2, 2, 3, &[0.0; 5], Op::N, &[0.0; 6], Op::N, &mut c, false);
        });
        assert!(r.is_err());
    }
}
