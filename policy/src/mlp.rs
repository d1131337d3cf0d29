//! Multi-layer perceptrons with tanh hidden layers, batched forward and
//! backward passes, and orthogonal initialisation.
//!
//! Batches are column-major `features × batch` matrices, which is exactly the
//! row-major `batch × features` buffer a vectorised env writes: column `j`
//! is sample `j`. The products go straight to `matrixmultiply::sgemm` with
//! strides, so transposes cost nothing and a pass allocates nothing once its
//! [`MlpWorkspace`] has seen the batch size.

use nalgebra::DMatrix;
use rand::RngExt;
use rand_pcg::Pcg64Mcg;

use crate::simd;

/// Columns matrixmultiply's sgemm sums at a time along its inner dimension
/// (its `S_KC`): a product over more is the sum of products over blocks of
/// this many, added in order. Chunks of this many samples therefore
/// accumulate a weight gradient in the same order as one product over the
/// whole batch, and a layer with at most this many inputs can add its bias
/// after the product instead of before (one block: `b + Wx = Wx + b`).
pub const GEMM_DEPTH_BLOCK: usize = 256;

/// Whether a backward pass writes the parameter gradients or adds to them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GradMode {
    /// Write them (the first chunk of a minibatch; no zeroing needed).
    Overwrite,
    /// Add to them.
    Accumulate,
}

/// One fully connected layer: `y = W x + b`.
#[derive(Clone, Debug, PartialEq)]
pub struct Linear {
    /// `outputs × inputs`.
    pub weight: DMatrix<f32>,
    /// `outputs`.
    pub bias: Vec<f32>,
}

/// A tanh MLP: every layer but the last is followed by tanh.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    /// The layers, input first.
    pub layers: Vec<Linear>,
}

/// Gradients with the same shapes as an [`Mlp`]'s parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct MlpGrads {
    /// Per layer: `outputs × inputs`.
    pub weight: Vec<DMatrix<f32>>,
    /// Per layer: `outputs`.
    pub bias: Vec<Vec<f32>>,
}

/// Buffers of one batch size for forward and backward passes.
#[derive(Clone, Debug, Default)]
pub struct MlpWorkspace {
    batch: usize,
    /// `activations[0]` is the input; `activations[l + 1]` the output of
    /// layer `l` (after tanh for hidden layers).
    activations: Vec<Vec<f32>>,
    /// Gradient with respect to each layer's pre-activation.
    deltas: Vec<Vec<f32>>,
}

/// `c = alpha · op(a) · op(b) + beta · c` on column-major slices, where
/// `op(x)` is `x` or its transpose. `op(a)` is `m × k`, `op(b)` is `k × n`.
#[allow(clippy::too_many_arguments)]
fn gemm(
    m: usize,
    k: usize,
    n: usize,
    alpha: f32,
    a: &[f32],
    a_rows: usize,
    a_transposed: bool,
    b: &[f32],
    b_rows: usize,
    b_transposed: bool,
    beta: f32,
    c: &mut [f32],
) {
    debug_assert_eq!(a.len(), m * k);
    debug_assert_eq!(b.len(), k * n);
    debug_assert_eq!(c.len(), m * n);
    // Column-major: element (i, j) of a matrix with `rows` rows sits at
    // i + j·rows, so (row stride, column stride) = (1, rows).
    let (rsa, csa) = if a_transposed {
        (a_rows, 1)
    } else {
        (1, a_rows)
    };
    let (rsb, csb) = if b_transposed {
        (b_rows, 1)
    } else {
        (1, b_rows)
    };
    // SAFETY: the slices hold exactly m·k, k·n and m·n elements (checked in
    // debug builds, guaranteed by every caller's shapes) and the strides
    // describe column-major layouts of those shapes, so every index sgemm
    // forms is in bounds; `c` does not alias `a` or `b` (it is `&mut`).
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            alpha,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            1,
            m as isize,
        );
    }
}

/// tanh as a rational function (Eigen's `generic_fast_tanh_float`): within
/// a few ULP of `f32::tanh` and, unlike libm's, branch-free, so a loop over
/// a slice vectorises. libm's tanh took two thirds of a PPO update.
#[inline]
pub fn tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let p = x2 * A13 + A11;
    let p = x2 * p + A9;
    let p = x2 * p + A7;
    let p = x2 * p + A5;
    let p = x2 * p + A3;
    let p = x2 * p + A1;
    let p = x * p;
    let q = x2 * B6 + B4;
    let q = x2 * q + B2;
    let q = x2 * q + B0;
    p / q
}

/// A standard normal sample (Box–Muller).
pub fn standard_normal(rng: &mut Pcg64Mcg) -> f32 {
    loop {
        let u1: f64 = rng.random();
        let u2: f64 = rng.random();
        if u1 > f64::MIN_POSITIVE {
            let r = (-2.0 * u1.ln()).sqrt();
            return (r * (std::f64::consts::TAU * u2).cos()) as f32;
        }
    }
}

/// An orthogonal `rows × cols` matrix scaled by `gain` (the rows or the
/// columns, whichever are fewer, are orthonormal), as in PyTorch's
/// `orthogonal_`.
pub fn orthogonal(rows: usize, cols: usize, gain: f32, rng: &mut Pcg64Mcg) -> DMatrix<f32> {
    let tall = rows >= cols;
    let (r, c) = if tall { (rows, cols) } else { (cols, rows) };
    let a = DMatrix::<f64>::from_fn(r, c, |_, _| standard_normal(rng) as f64);
    let qr = a.qr();
    let mut q = qr.q();
    let rdiag = qr.r().diagonal();
    // Make the decomposition unique (and the distribution uniform).
    for j in 0..c {
        if rdiag[j] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    let q = if tall { q } else { q.transpose() };
    q.map(|v| (v as f32) * gain)
}

impl Mlp {
    /// A network with layer sizes `sizes` (input first, output last),
    /// orthogonally initialised with gain 1 and `last_gain` on the last
    /// layer; biases zero.
    pub fn new(sizes: &[usize], last_gain: f32, rng: &mut Pcg64Mcg) -> Self {
        assert!(sizes.len() >= 2, "an MLP needs an input and an output size");
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let gain = if i + 2 == sizes.len() { last_gain } else { 1.0 };
                Linear {
                    weight: orthogonal(w[1], w[0], gain, rng),
                    bias: vec![0.0; w[1]],
                }
            })
            .collect();
        Mlp { layers }
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.layers[0].weight.ncols()
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].weight.nrows()
    }

    /// Layer widths, input first.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![self.input_dim()];
        s.extend(self.layers.iter().map(|l| l.weight.nrows()));
        s
    }

    /// Number of scalar parameters.
    pub fn num_params(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.weight.len() + l.bias.len())
            .sum()
    }

    /// Zero gradients shaped like this network.
    pub fn zero_grads(&self) -> MlpGrads {
        MlpGrads {
            weight: self
                .layers
                .iter()
                .map(|l| DMatrix::zeros(l.weight.nrows(), l.weight.ncols()))
                .collect(),
            bias: self
                .layers
                .iter()
                .map(|l| vec![0.0; l.bias.len()])
                .collect(),
        }
    }

    /// Forward pass over `input` (`input_dim × batch`, column-major).
    /// Returns the output (`output_dim × batch`), which stays in the
    /// workspace for a following [`Mlp::backward`].
    pub fn forward<'w>(&self, input: &[f32], batch: usize, ws: &'w mut MlpWorkspace) -> &'w [f32] {
        ws.prepare(self, batch);
        ws.activations[0].copy_from_slice(&input[..self.input_dim() * batch]);
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            let (before, after) = ws.activations.split_at_mut(l + 1);
            let x = &before[l];
            let y = &mut after[0];
            let (out, inp) = (layer.weight.nrows(), layer.weight.ncols());
            // One depth block: the product, then bias (and tanh) in one
            // pass. Deeper: the bias first, so that it is added before the
            // blocks' sums, as it always was.
            let bias_after = inp <= GEMM_DEPTH_BLOCK;
            if !bias_after {
                for j in 0..batch {
                    y[j * out..(j + 1) * out].copy_from_slice(&layer.bias);
                }
            }
            gemm(
                out,
                inp,
                batch,
                1.0,
                layer.weight.as_slice(),
                out,
                false,
                x,
                inp,
                false,
                if bias_after { 0.0 } else { 1.0 },
                y,
            );
            match (bias_after, l != last) {
                (true, true) => simd::bias_tanh(y, &layer.bias),
                (true, false) => simd::add_bias(y, &layer.bias),
                (false, true) => simd::tanh_in_place(y),
                (false, false) => {}
            }
        }
        &ws.activations[self.layers.len()]
    }

    /// Backward pass for the batch of the last [`Mlp::forward`] with this
    /// workspace: `grad_output` is dLoss/dOutput (`output_dim × batch`).
    /// Parameter gradients are *added* to `grads`.
    pub fn backward(&self, grad_output: &[f32], ws: &mut MlpWorkspace, grads: &mut MlpGrads) {
        self.backward_with(grad_output, ws, grads, GradMode::Accumulate);
    }

    /// [`Mlp::backward`], writing the parameter gradients instead of
    /// adding to them when `mode` says so.
    pub fn backward_with(
        &self,
        grad_output: &[f32],
        ws: &mut MlpWorkspace,
        grads: &mut MlpGrads,
        mode: GradMode,
    ) {
        let batch = ws.batch;
        let overwrite = mode == GradMode::Overwrite;
        let last = self.layers.len() - 1;
        ws.deltas[last].copy_from_slice(&grad_output[..self.output_dim() * batch]);
        for l in (0..self.layers.len()).rev() {
            let layer = &self.layers[l];
            let (out, inp) = (layer.weight.nrows(), layer.weight.ncols());
            {
                let delta = &ws.deltas[l];
                let x = &ws.activations[l];
                // dW (+)= δ · xᵀ
                gemm(
                    out,
                    batch,
                    inp,
                    1.0,
                    delta,
                    out,
                    false,
                    x,
                    inp,
                    true,
                    if overwrite { 0.0 } else { 1.0 },
                    grads.weight[l].as_mut_slice(),
                );
                let db = &mut grads.bias[l];
                if overwrite {
                    // 0 + d₀ is d₀: starting from the first column adds
                    // the rest in the order zeroing first would.
                    match delta.get(..out) {
                        Some(first) if batch > 0 => {
                            db.copy_from_slice(first);
                            simd::add_column_sums(db, &delta[out..batch * out]);
                        }
                        _ => db.fill(0.0),
                    }
                } else {
                    simd::add_column_sums(db, &delta[..batch * out]);
                }
            }
            if l > 0 {
                let (lower, upper) = ws.deltas.split_at_mut(l);
                let delta = &upper[0];
                let below = &mut lower[l - 1];
                // δ_below = (Wᵀ δ) ⊙ tanh'(z_below) = (Wᵀ δ) ⊙ (1 − h²)
                gemm(
                    inp,
                    out,
                    batch,
                    1.0,
                    layer.weight.as_slice(),
                    out,
                    true,
                    delta,
                    out,
                    false,
                    0.0,
                    below,
                );
                simd::tanh_backward(below, &ws.activations[l]);
            }
        }
    }

    /// Visits every parameter tensor as a flat slice, in a fixed order
    /// (per layer: weight, then bias).
    pub fn for_each_param_mut(&mut self, mut f: impl FnMut(&mut [f32])) {
        for layer in &mut self.layers {
            f(layer.weight.as_mut_slice());
            f(&mut layer.bias);
        }
    }
}

impl MlpGrads {
    /// Sets every gradient to zero.
    pub fn zero(&mut self) {
        for w in &mut self.weight {
            w.fill(0.0);
        }
        for b in &mut self.bias {
            b.fill(0.0);
        }
    }

    /// Visits every gradient tensor in the order of
    /// [`Mlp::for_each_param_mut`].
    pub fn for_each(&self, mut f: impl FnMut(&[f32])) {
        for (w, b) in self.weight.iter().zip(&self.bias) {
            f(w.as_slice());
            f(b);
        }
    }

    /// Visits every gradient tensor mutably, same order.
    pub fn for_each_mut(&mut self, mut f: impl FnMut(&mut [f32])) {
        for (w, b) in self.weight.iter_mut().zip(&mut self.bias) {
            f(w.as_mut_slice());
            f(b);
        }
    }
}

impl MlpWorkspace {
    /// Sizes the buffers for `net` and `batch`, reusing their capacity: a
    /// batch no wider than one seen before allocates nothing.
    fn prepare(&mut self, net: &Mlp, batch: usize) {
        let widths =
            std::iter::once(net.input_dim()).chain(net.layers.iter().map(|l| l.weight.nrows()));
        self.activations.resize_with(net.layers.len() + 1, Vec::new);
        for (a, w) in self.activations.iter_mut().zip(widths) {
            a.resize(w * batch, 0.0);
        }
        self.deltas.resize_with(net.layers.len(), Vec::new);
        for (d, l) in self.deltas.iter_mut().zip(&net.layers) {
            d.resize(l.weight.nrows() * batch, 0.0);
        }
        self.batch = batch;
    }

    /// The batch size the buffers hold.
    pub fn batch(&self) -> usize {
        self.batch
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn fast_tanh_matches_libm() {
        let mut worst = 0.0f32;
        let mut x = -12.0f32;
        while x < 12.0 {
            worst = worst.max((tanh(x) - x.tanh()).abs());
            x += 1e-4;
        }
        assert!(worst < 1e-6, "max |fast − libm| = {worst}");
        assert_eq!(tanh(0.0), 0.0);
        assert!(tanh(100.0) <= 1.0 && tanh(-100.0) >= -1.0);
    }

    #[test]
    fn orthogonal_rows_or_columns_are_orthonormal() {
        let mut rng = Pcg64Mcg::seed_from_u64(0);
        for (r, c) in [(64, 28), (2, 64), (64, 64)] {
            let w = orthogonal(r, c, 1.0, &mut rng);
            let gram = if r >= c {
                w.transpose() * &w
            } else {
                &w * w.transpose()
            };
            let n = r.min(c);
            for i in 0..n {
                for j in 0..n {
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((gram[(i, j)] - want).abs() < 1e-4, "{r}x{c} gram[{i},{j}]");
                }
            }
        }
    }

    /// Finite differences of a scalar loss sum(output · probe) against
    /// backward, in f64-accumulated central differences.
    #[test]
    fn backward_matches_finite_differences() {
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut net = Mlp::new(&[5, 7, 6, 3], 0.7, &mut rng);
        // Non-zero biases so their gradients are exercised.
        for layer in &mut net.layers {
            for b in &mut layer.bias {
                *b = standard_normal(&mut rng) * 0.3;
            }
        }
        let batch = 4;
        let input: Vec<f32> = (0..5 * batch).map(|_| standard_normal(&mut rng)).collect();
        let probe: Vec<f32> = (0..3 * batch).map(|_| standard_normal(&mut rng)).collect();
        let loss = |net: &Mlp| -> f64 {
            let mut ws = MlpWorkspace::default();
            let out = net.forward(&input, batch, &mut ws);
            out.iter()
                .zip(&probe)
                .map(|(o, p)| (*o as f64) * (*p as f64))
                .sum()
        };
        let mut ws = MlpWorkspace::default();
        net.forward(&input, batch, &mut ws);
        let mut grads = net.zero_grads();
        net.backward(&probe, &mut ws, &mut grads);

        let mut analytic = Vec::new();
        grads.for_each(|g| analytic.extend_from_slice(g));
        let mut worst = 0.0f64;
        let eps = 1e-2f32;
        let n = net.num_params();
        for k in 0..n {
            let mut plus = net.clone();
            let mut minus = net.clone();
            let mut seen = 0;
            plus.for_each_param_mut(|p| {
                if k >= seen && k < seen + p.len() {
                    p[k - seen] += eps;
                }
                seen += p.len();
            });
            seen = 0;
            minus.for_each_param_mut(|p| {
                if k >= seen && k < seen + p.len() {
                    p[k - seen] -= eps;
                }
                seen += p.len();
            });
            let numeric = (loss(&plus) - loss(&minus)) / (2.0 * eps as f64);
            let err = (numeric - analytic[k] as f64).abs() / (1.0 + numeric.abs());
            worst = worst.max(err);
        }
        assert!(worst < 2e-3, "worst relative gradient error {worst}");
    }
}
