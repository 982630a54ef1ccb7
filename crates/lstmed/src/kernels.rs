//! Hand-written numeric kernels shared by the custom ops and the plain-Rust inference path:
//! a fast `tanh`/`sigmoid`, the element-wise LSTM cell forward and backward, and matrix
//! products (nalgebra's gemm, which hands them to `matrixmultiply`, or plain loops for thin
//! ones).
//!
//! Everything is written as plain loops over equal-length slices so that the compiler
//! vectorises it; the thin products allocate one row or column of scratch, and
//! `matrixmultiply` its packing buffers at every product. The loop kernels are compiled for
//! AVX-512 and AVX2 as well as the baseline and picked at run time (the `multiversion` crate,
//! as in `edm`'s lockstep evaluator): plain `*`, `+` and `/` only, never fused, so every path
//! computes the same operations and only the vector width changes (on AVX2 and on AVX-512 the
//! reproduction's results were the baseline's, value for value: `docs/lstmed.md`).

/// Largest |x| for which the rational `tanh` is evaluated; beyond it the result is ±tanh(c).
const TANH_CLAMP: f32 = 7.905_311;

/// `tanh` by a [13/6] rational approximation (the one Eigen uses), accurate to a few ulp
/// and about an order of magnitude cheaper than `f32::tanh`, with no branches.
#[inline(always)]
// The coefficients are kept as published.
#[allow(clippy::excessive_precision)]
pub fn tanh(x: f32) -> f32 {
    let x = x.clamp(-TANH_CLAMP, TANH_CLAMP);
    let x2 = x * x;
    let mut p = -2.760_768_5e-16_f32;
    p = p * x2 + 2.000_187_9e-13;
    p = p * x2 - 8.604_671_5e-11;
    p = p * x2 + 5.122_297e-8;
    p = p * x2 + 1.485_722_4e-5;
    p = p * x2 + 6.372_619_3e-4;
    p = p * x2 + 4.893_524_6e-3;
    p *= x;
    let mut q = 1.198_258_4e-6_f32;
    q = q * x2 + 1.185_347_1e-4;
    q = q * x2 + 2.268_434_6e-3;
    q = q * x2 + 4.893_525e-3;
    p / q
}

/// Logistic sigmoid through [`tanh`]: σ(x) = ½ + ½·tanh(x/2).
#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    0.5 + 0.5 * tanh(0.5 * x)
}

/// Applies the gate non-linearities in place to one batch of pre-activations `[B, 4H]`
/// (gate blocks i, f, g, o of `h` columns each): sigmoid on i, f, o; tanh on g.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma"))]
pub fn activate_gates(pre: &mut [f32], h: usize) {
    for row in pre.chunks_exact_mut(4 * h) {
        let (ifg, o) = row.split_at_mut(3 * h);
        let (if_, g) = ifg.split_at_mut(2 * h);
        for v in if_.iter_mut() {
            *v = sigmoid(*v);
        }
        for v in g.iter_mut() {
            *v = tanh(*v);
        }
        for v in o.iter_mut() {
            *v = sigmoid(*v);
        }
    }
}

/// Cell update for one batch: `c = f⊙c_prev + i⊙g`, `tc = tanh(c)`, `h = o⊙tc`, from
/// activated `gates` `[B, 4H]`; `c_prev`, `c`, `tc`, `h` are `[B, H]`.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma"))]
pub fn cell_forward(
    gates: &[f32],
    c_prev: &[f32],
    c: &mut [f32],
    tc: &mut [f32],
    h_out: &mut [f32],
    h: usize,
) {
    let rows = gates
        .chunks_exact(4 * h)
        .zip(c_prev.chunks_exact(h))
        .zip(c.chunks_exact_mut(h))
        .zip(tc.chunks_exact_mut(h))
        .zip(h_out.chunks_exact_mut(h));
    for ((((g4, cp), c), tc), ho) in rows {
        let (i, rest) = g4.split_at(h);
        let (f, rest) = rest.split_at(h);
        let (g, o) = rest.split_at(h);
        for j in 0..h {
            let cj = f[j] * cp[j] + i[j] * g[j];
            let t = tanh(cj);
            c[j] = cj;
            tc[j] = t;
            ho[j] = o[j] * t;
        }
    }
}

/// Backward of one step for a batch. In: `dh` `[B, H]`, the total gradient reaching this
/// step's hidden state; `dc` `[B, H]`, the gradient reaching its cell state from the next
/// step (overwritten with the gradient for the previous cell state); the saved `gates`,
/// `c_prev` and `tc`. Out: `da` `[B, 4H]`, the gradient of the gate pre-activations.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma"))]
pub fn cell_backward(
    dh: &[f32],
    dc: &mut [f32],
    gates: &[f32],
    c_prev: &[f32],
    tc: &[f32],
    da: &mut [f32],
    h: usize,
) {
    let rows = dh
        .chunks_exact(h)
        .zip(dc.chunks_exact_mut(h))
        .zip(gates.chunks_exact(4 * h))
        .zip(c_prev.chunks_exact(h))
        .zip(tc.chunks_exact(h))
        .zip(da.chunks_exact_mut(4 * h));
    for (((((dh, dc), g4), cp), tc), da4) in rows {
        let (i, rest) = g4.split_at(h);
        let (f, rest) = rest.split_at(h);
        let (g, o) = rest.split_at(h);
        let (dai, rest) = da4.split_at_mut(h);
        let (daf, rest) = rest.split_at_mut(h);
        let (dag, dao) = rest.split_at_mut(h);
        for j in 0..h {
            let t = tc[j];
            let dct = dc[j] + dh[j] * o[j] * (1.0 - t * t);
            dao[j] = dh[j] * t * o[j] * (1.0 - o[j]);
            dai[j] = dct * g[j] * i[j] * (1.0 - i[j]);
            daf[j] = dct * cp[j] * f[j] * (1.0 - f[j]);
            dag[j] = dct * i[j] * (1.0 - g[j] * g[j]);
            dc[j] = dct * f[j];
        }
    }
}

/// `dst[r, :] += bias` for every row of `dst` `[rows, bias.len()]`.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma"))]
pub fn add_rows(dst: &mut [f32], bias: &[f32]) {
    for row in dst.chunks_exact_mut(bias.len()) {
        for (d, b) in row.iter_mut().zip(bias) {
            *d += b;
        }
    }
}

/// `dst += src`, element-wise.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma"))]
pub fn add_assign(dst: &mut [f32], src: &[f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += s;
    }
}

/// Column sums of `a` `[rows, n]` added to `dst` `[n]`.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma"))]
pub fn add_col_sums(dst: &mut [f32], a: &[f32]) {
    for row in a.chunks_exact(dst.len()) {
        // The loop itself, not `add_assign`: one target dispatch per call, not one per row.
        for (d, s) in dst.iter_mut().zip(row) {
            *d += s;
        }
    }
}

/// A strided read-only matrix: element `(r, c)` at `data[r·rs + c·cs]`.
#[derive(Debug, Clone, Copy)]
pub struct Mat<'a> {
    /// Elements, starting at `(0, 0)`.
    pub data: &'a [f32],
    /// Row stride.
    pub rs: usize,
    /// Column stride.
    pub cs: usize,
}

impl<'a> Mat<'a> {
    /// A row-major matrix with `cols` columns starting at `data[0]`.
    pub fn rows(data: &'a [f32], cols: usize) -> Self {
        Self {
            data,
            rs: cols,
            cs: 1,
        }
    }

    /// The transpose of a row-major matrix with `cols` columns: a `[cols, rows]` view.
    pub fn rows_t(data: &'a [f32], cols: usize) -> Self {
        Self {
            data,
            rs: 1,
            cs: cols,
        }
    }
}

/// Products with every dimension above this go to nalgebra/`matrixmultiply`; smaller ones
/// (nalgebra's own small-matrix path assumes column-major views) run in [`gemm_small`].
const SMALL_DIM: usize = 5;

/// `dst = beta·dst + A·B` with `A` `[m, k]`, `B` `[k, n]` and `dst` row-major `[m, n]`
/// (`beta = 0` ignores what `dst` held). Products with all dimensions above 5 go through
/// nalgebra's gemm, which hands them to `matrixmultiply`'s cache-blocked, runtime-dispatched
/// (AVX2/FMA) kernels on the calling thread and writes straight into `dst`.
pub fn gemm(beta: f32, dst: &mut [f32], a: Mat<'_>, b: Mat<'_>, m: usize, k: usize, n: usize) {
    use nalgebra::{DMatrixView, DMatrixViewMut, Dyn};
    if m == 0 || n == 0 {
        return;
    }
    if m <= SMALL_DIM || n <= SMALL_DIM || k <= SMALL_DIM {
        gemm_small(beta, dst, a, b, m, k, n);
        return;
    }
    let span =
        |rows: usize, cols: usize, rs: usize, cs: usize| (rows - 1) * rs + (cols - 1) * cs + 1;
    let av = DMatrixView::from_slice_with_strides_generic(
        &a.data[..span(m, k, a.rs, a.cs)],
        Dyn(m),
        Dyn(k),
        Dyn(a.rs),
        Dyn(a.cs),
    );
    let bv = DMatrixView::from_slice_with_strides_generic(
        &b.data[..span(k, n, b.rs, b.cs)],
        Dyn(k),
        Dyn(n),
        Dyn(b.rs),
        Dyn(b.cs),
    );
    let mut dv = DMatrixViewMut::from_slice_with_strides_generic(
        &mut dst[..m * n],
        Dyn(m),
        Dyn(n),
        Dyn(n),
        Dyn(1),
    );
    dv.gemm(1.0, &av, &bv, beta);
}

/// Dot product with eight partial sums, so that it vectorises.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ac, bc) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ac
        .remainder()
        .iter()
        .zip(bc.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ac.zip(bc) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// Plain loops for [`gemm`] on small or thin matrices (for example a decoder input of 2 or 4
/// features, or batch-1 inference).
#[multiversion::multiversion(targets("x86_64+avx512f+avx512dq+avx512vl", "x86_64+avx2+fma"))]
pub fn gemm_small<'a, 'b>(
    beta: f32,
    dst: &mut [f32],
    a: Mat<'a>,
    b: Mat<'b>,
    m: usize,
    k: usize,
    n: usize,
) {
    let dst = &mut dst[..m * n];
    if a.cs == 1 && b.rs == 1 {
        // Rows of A and columns of B contiguous: one dot product per output.
        for (i, drow) in dst.chunks_exact_mut(n).enumerate() {
            let ar = &a.data[i * a.rs..i * a.rs + k];
            for (j, d) in drow.iter_mut().enumerate() {
                let c = dot(ar, &b.data[j * b.cs..j * b.cs + k]);
                *d = if beta == 0.0 { c } else { beta * *d + c };
            }
        }
        return;
    }
    if n < m && a.rs == 1 {
        // Few output columns and A's columns contiguous (a transposed view): accumulate each
        // output column as a long axpy over A's columns.
        let mut col = vec![0.0f32; m];
        for j in 0..n {
            col.fill(0.0);
            for p in 0..k {
                let bpj = b.data[p * b.rs + j * b.cs];
                for (c, &av) in col.iter_mut().zip(&a.data[p * a.cs..p * a.cs + m]) {
                    *c += av * bpj;
                }
            }
            for (i, &c) in col.iter().enumerate() {
                let d = &mut dst[i * n + j];
                *d = if beta == 0.0 { c } else { beta * *d + c };
            }
        }
        return;
    }
    if beta == 0.0 {
        dst.fill(0.0);
    } else if beta != 1.0 {
        dst.iter_mut().for_each(|v| *v *= beta);
    }
    let mut brow = vec![0.0f32; n];
    for p in 0..k {
        // Row p of B, gathered once (contiguous when B is row-major).
        for (j, v) in brow.iter_mut().enumerate() {
            *v = b.data[p * b.rs + j * b.cs];
        }
        for (i, drow) in dst.chunks_exact_mut(n).enumerate() {
            let aip = a.data[i * a.rs + p * a.cs];
            for (d, &bv) in drow.iter_mut().zip(&brow) {
                *d += aip * bv;
            }
        }
    }
}
