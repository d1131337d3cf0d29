//! The elementwise loops of a forward, a backward and an Adam step,
//! compiled for the CPU the binary runs on and picked at run time.
//!
//! The release build targets baseline x86-64 (SSE2), so that one binary
//! and one image run on any x86-64 host; matrixmultiply picks its own sgemm
//! kernel at run time, but loops nudge writes itself would stay SSE2. Each
//! kernel here is compiled three times, for the baseline, for AVX2 + FMA
//! and for AVX-512, and [`level`] picks the widest the CPU has (checked
//! once). The three give the same bits: Rust never contracts `a * b + c`
//! into a fused multiply-add on its own, and no kernel asks for one, so a
//! wider register only does more of the same IEEE operations at once.
//!
//! [`force`] pins a level (tests run every path the host has, and compare).

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU8, Ordering};

use crate::mlp::tanh;

/// An instruction-set level the kernels are compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// x86-64's baseline (SSE2), or any other architecture.
    Baseline,
    /// AVX2 with FMA.
    Avx2,
    /// AVX-512 (F).
    Avx512,
}

impl Level {
    /// Every level, narrowest first.
    pub const ALL: [Level; 3] = [Level::Baseline, Level::Avx2, Level::Avx512];

    /// Whether this CPU can run the level's kernels.
    pub fn supported(self) -> bool {
        match self {
            Level::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => Level::Avx2.supported() && is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Its name, for benchmarks and logs.
    pub fn name(self) -> &'static str {
        match self {
            Level::Baseline => "baseline",
            Level::Avx2 => "avx2+fma",
            Level::Avx512 => "avx512",
        }
    }
}

/// 0: not forced; otherwise 1 + the forced level's index.
static FORCED: AtomicU8 = AtomicU8::new(0);

/// The widest level this CPU supports (checked once).
fn detected() -> Level {
    static DETECTED: OnceLock<Level> = OnceLock::new();
    *DETECTED.get_or_init(|| {
        Level::ALL
            .into_iter()
            .rev()
            .find(|l| l.supported())
            .unwrap_or(Level::Baseline)
    })
}

/// The level the kernels run at: the forced one, else the widest the CPU
/// supports.
pub fn level() -> Level {
    match FORCED.load(Ordering::Relaxed) {
        0 => detected(),
        n => Level::ALL[(n - 1) as usize],
    }
}

/// Pins the kernels to `level` (`None`: back to the widest supported).
/// Refuses a level this CPU lacks and returns false.
pub fn force(level: Option<Level>) -> bool {
    match level {
        None => {
            FORCED.store(0, Ordering::Relaxed);
            true
        }
        Some(l) if l.supported() => {
            let index = Level::ALL.iter().position(|&x| x == l).unwrap_or(0);
            FORCED.store(index as u8 + 1, Ordering::Relaxed);
            true
        }
        Some(_) => false,
    }
}

/// Defines `pub fn $name` that runs `$body` compiled for the current
/// [`level`].
macro_rules! dispatched {
    ($(#[$meta:meta])* pub fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        pub fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn kernel($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                fn avx2($($arg: $ty),*) {
                    kernel($($arg),*)
                }
                #[target_feature(enable = "avx512f,avx2,fma")]
                fn avx512($($arg: $ty),*) {
                    kernel($($arg),*)
                }
                match level() {
                    // SAFETY: `level` reports a level only when the CPU
                    // supports its features (`Level::supported`).
                    Level::Avx512 => return unsafe { avx512($($arg),*) },
                    // SAFETY: as above.
                    Level::Avx2 => return unsafe { avx2($($arg),*) },
                    Level::Baseline => {}
                }
            }
            kernel($($arg),*)
        }
    };
}

dispatched! {
    /// `y[:, j] = tanh(y[:, j] + bias)` for every column of the
    /// column-major `y` (`bias.len()` rows): a hidden layer's bias and
    /// activation in one pass over the gemm's output.
    pub fn bias_tanh(y: &mut [f32], bias: &[f32]) {
        for column in y.chunks_exact_mut(bias.len()) {
            for (v, b) in column.iter_mut().zip(bias) {
                *v = tanh(*v + b);
            }
        }
    }
}

dispatched! {
    /// `y[:, j] += bias` for every column: the output layer's bias.
    pub fn add_bias(y: &mut [f32], bias: &[f32]) {
        for column in y.chunks_exact_mut(bias.len()) {
            for (v, b) in column.iter_mut().zip(bias) {
                *v += b;
            }
        }
    }
}

dispatched! {
    /// Every `tanh` in place.
    pub fn tanh_in_place(y: &mut [f32]) {
        for v in y.iter_mut() {
            *v = tanh(*v);
        }
    }
}

dispatched! {
    /// `delta *= 1 − h²`: back through a tanh whose outputs were `h`.
    pub fn tanh_backward(delta: &mut [f32], h: &[f32]) {
        for (d, h) in delta.iter_mut().zip(h) {
            *d *= 1.0 - h * h;
        }
    }
}

dispatched! {
    /// `sums += Σ_j m[:, j]` over the columns of the column-major `m`
    /// (`sums.len()` rows), column by column: a bias gradient.
    pub fn add_column_sums(sums: &mut [f32], m: &[f32]) {
        for column in m.chunks_exact(sums.len()) {
            for (s, v) in sums.iter_mut().zip(column) {
                *s += v;
            }
        }
    }
}

dispatched! {
    /// One Adam step (Chainer's form) over one tensor: `m ← β₁m + (1−β₁)g`,
    /// `v ← β₂v + (1−β₂)g²`, `p ← p − lr · m / (√v + ε)`, with `lr` the
    /// bias-corrected step size.
    pub fn adam(
        params: &mut [f32],
        grads: &[f32],
        first: &mut [f32],
        second: &mut [f32],
        hyper: AdamStep,
    ) {
        let AdamStep { beta1, beta2, lr, eps } = hyper;
        for (((p, g), m), v) in params.iter_mut().zip(grads).zip(first).zip(second) {
            *m = beta1 * *m + (1.0 - beta1) * g;
            *v = beta2 * *v + (1.0 - beta2) * g * g;
            *p -= lr * *m / (v.sqrt() + eps);
        }
    }
}

/// The scalars of one Adam step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamStep {
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// The bias-corrected step size.
    pub lr: f32,
    /// ε.
    pub eps: f32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_baseline_is_always_supported_and_levels_are_ordered() {
        assert!(Level::Baseline.supported());
        assert!(level().supported());
        if Level::Avx512.supported() {
            assert!(Level::Avx2.supported());
        }
    }
}
