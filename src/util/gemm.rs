//! A bounds-checked, row-major f32 matrix product over the `gemm` crate (the
//! kernels candle itself uses), for the fused recurrent kernels that work on plain
//! slices. Every product adds its 2 m n k flops to a process-wide count
//! ([`flops_so_far`]), which `odegrud bench-train` reports per epoch: the measure of
//! how much of a model's time is arithmetic and how much is per-op overhead.

use std::sync::atomic::{AtomicU64, Ordering};

/// 2 m n k summed over every [`matmul`] of the process (Relaxed: a statistic).
static FLOPS: AtomicU64 = AtomicU64::new(0);

/// Floating-point operations of all [`matmul`] calls so far (2 m n k each; candle's
/// own matrix products, as in the taped paths and linear layers, are not counted).
pub fn flops_so_far() -> u64 {
    FLOPS.load(Ordering::Relaxed)
}

/// A row-major matrix operand inside a slice: `rows x cols` logical elements,
/// element (i, j) at `data[i * stride + j]`, or at `data[j * stride + i]` when
/// `transposed` (the slice then holds the `cols x rows` matrix being transposed).
#[derive(Debug, Clone, Copy)]
pub struct MatRef<'a> {
    pub data: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub stride: usize,
    pub transposed: bool,
}

impl<'a> MatRef<'a> {
    /// A dense `rows x cols` matrix.
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self { data, rows, cols, stride: cols, transposed: false }
    }

    /// The transpose of the dense `cols x rows` matrix in `data`, seen as `rows x cols`.
    pub fn transpose_of(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self { data, rows, cols, stride: rows, transposed: true }
    }

    /// The same matrix, read from rows `stride` elements apart (a column block of a wider matrix).
    pub fn with_stride(self, stride: usize) -> Self {
        Self { stride, ..self }
    }

    /// (row stride, column stride) in elements.
    fn strides(&self) -> (isize, isize) {
        if self.transposed {
            (1, self.stride as isize)
        } else {
            (self.stride as isize, 1)
        }
    }

    fn check(&self, what: &str) {
        if self.rows == 0 || self.cols == 0 {
            return;
        }
        let (rs, cs) = self.strides();
        let last = (self.rows - 1) as isize * rs + (self.cols - 1) as isize * cs;
        assert!((last as usize) < self.data.len(), "matmul: {what} does not fit its slice");
    }
}

/// `out` (a `m x n` block with row stride `out_stride`) = `a · b`, or `out + a · b`
/// when `accumulate`. `threads > 1` splits the product over rayon's pool.
pub fn matmul(out: &mut [f32], out_stride: usize, accumulate: bool, a: MatRef, b: MatRef, threads: usize) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    assert_eq!(b.rows, k, "matmul: inner dimensions differ");
    a.check("left operand");
    b.check("right operand");
    if m == 0 || n == 0 {
        return;
    }
    FLOPS.fetch_add(2 * (m * n * k) as u64, Ordering::Relaxed);
    assert!((m - 1) * out_stride + n <= out.len(), "matmul: output does not fit its slice");
    if k == 0 {
        if !accumulate {
            (0..m).for_each(|i| out[i * out_stride..i * out_stride + n].fill(0.0));
        }
        return;
    }
    let (a_rs, a_cs) = a.strides();
    let (b_rs, b_cs) = b.strides();
    let parallelism = if threads > 1 { gemm::Parallelism::Rayon(threads) } else { gemm::Parallelism::None };
    // SAFETY: every element the kernel touches lies inside the slices (checked above),
    // and `out` is borrowed mutably, so it cannot alias `a` or `b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            out_stride as isize,
            accumulate,
            a.data.as_ptr(),
            a_cs,
            a_rs,
            b.data.as_ptr(),
            b_cs,
            b_rs,
            1.0f32,
            1.0f32,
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

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut out = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                out[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
            }
        }
        out
    }

    fn transpose(a: &[f32], rows: usize, cols: usize) -> Vec<f32> {
        let mut t = vec![0.0; a.len()];
        for i in 0..rows {
            for j in 0..cols {
                t[j * rows + i] = a[i * cols + j];
            }
        }
        t
    }

    #[test]
    fn products_match_the_definition_for_every_layout() {
        let (m, k, n) = (5, 3, 4);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.91).cos()).collect();
        let want = naive(&a, &b, m, k, n);
        let (at, bt) = (transpose(&a, m, k), transpose(&b, k, n));
        for (ar, br) in [
            (MatRef::new(&a, m, k), MatRef::new(&b, k, n)),
            (MatRef::transpose_of(&at, m, k), MatRef::new(&b, k, n)),
            (MatRef::new(&a, m, k), MatRef::transpose_of(&bt, k, n)),
            (MatRef::transpose_of(&at, m, k), MatRef::transpose_of(&bt, k, n)),
        ] {
            let mut out = vec![1.0; m * n];
            matmul(&mut out, n, false, ar, br, 1);
            for (o, w) in out.iter().zip(&want) {
                assert!((o - w).abs() < 1e-5, "{o} vs {w}");
            }
            matmul(&mut out, n, true, ar, br, 1);
            for (o, w) in out.iter().zip(&want) {
                assert!((o - 2.0 * w).abs() < 1e-5, "accumulated {o} vs {}", 2.0 * w);
            }
        }
    }

    #[test]
    fn every_product_adds_its_flops_to_the_count() {
        let (a, b) = (vec![1.0f32; 3 * 4], vec![1.0f32; 4 * 5]);
        let mut out = vec![0.0; 3 * 5];
        let before = flops_so_far();
        matmul(&mut out, 5, false, MatRef::new(&a, 3, 4), MatRef::new(&b, 4, 5), 1);
        // Other tests may multiply at the same time: at least this product's 2 m n k.
        assert!(flops_so_far() - before >= 2 * 3 * 4 * 5);
    }

    #[test]
    fn strided_blocks_read_and_write_only_their_columns() {
        // a is the left 2 columns of a 3 x 4 matrix; out the right 2 columns of a 3 x 5 one.
        let wide: Vec<f32> = (0..12).map(|i| i as f32).collect();
        let a = MatRef::new(&wide, 3, 2).with_stride(4);
        let b = [1.0, 0.0, 0.0, 1.0];
        let mut out = vec![-1.0; 15];
        matmul(&mut out[3..], 5, false, a, MatRef::new(&b, 2, 2), 1);
        assert_eq!(out, vec![-1.0, -1.0, -1.0, 0.0, 1.0, -1.0, -1.0, -1.0, 4.0, 5.0, -1.0, -1.0, -1.0, 8.0, 9.0]);
    }

    #[test]
    #[should_panic(expected = "does not fit")]
    fn an_operand_past_its_slice_is_refused() {
        let a = [0.0; 5];
        let mut out = [0.0; 4];
        matmul(&mut out, 2, false, MatRef::new(&a, 2, 3), MatRef::new(&[0.0; 6], 3, 2), 1);
    }
}
