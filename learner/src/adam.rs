//! Adam, in Chainer's form (the paper's optimiser):
//! `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
//! `p ← p − α·sqrt(1−β₂ᵗ)/(1−β₁ᵗ) · m / (sqrt(v) + ε)`.

use nudge_policy::simd::{self, AdamStep};
use nudge_policy::{ActorCritic, MlpGrads, OptimizerState};

/// Gradients of every trainable tensor of an [`ActorCritic`].
#[derive(Clone, Debug)]
pub struct Grads {
    /// Policy mean network.
    pub policy: MlpGrads,
    /// Log standard deviation.
    pub log_std: Vec<f32>,
    /// Value network.
    pub value: MlpGrads,
}

impl Grads {
    /// Zero gradients shaped like `model`.
    pub fn zeros(model: &ActorCritic) -> Self {
        Grads {
            policy: model.policy.zero_grads(),
            log_std: vec![0.0; model.log_std.len()],
            value: model.value.zero_grads(),
        }
    }

    /// Sets every gradient to zero.
    pub fn zero(&mut self) {
        self.policy.zero();
        self.log_std.fill(0.0);
        self.value.zero();
    }

    /// Tensor `i` in optimiser order ([`ActorCritic::param_names`]).
    pub fn tensor(&self, i: usize) -> &[f32] {
        let p = 2 * self.policy.weight.len();
        if i < p {
            if i.is_multiple_of(2) {
                self.policy.weight[i / 2].as_slice()
            } else {
                &self.policy.bias[i / 2]
            }
        } else if i == p {
            &self.log_std
        } else {
            let j = i - p - 1;
            if j.is_multiple_of(2) {
                self.value.weight[j / 2].as_slice()
            } else {
                &self.value.bias[j / 2]
            }
        }
    }

    /// Global L2 norm.
    pub fn norm(&self) -> f32 {
        let mut sum = 0.0f64;
        let mut add = |g: &[f32]| sum += g.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>();
        self.policy.for_each(&mut add);
        add(&self.log_std);
        self.value.for_each(&mut add);
        sum.sqrt() as f32
    }

    /// Multiplies every gradient by `factor`.
    pub fn scale(&mut self, factor: f32) {
        let mut mul = |g: &mut [f32]| g.iter_mut().for_each(|x| *x *= factor);
        self.policy.for_each_mut(&mut mul);
        mul(&mut self.log_std);
        self.value.for_each_mut(&mut mul);
    }
}

/// Adam's hyper-parameters and state.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// Step size α.
    pub learning_rate: f32,
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// ε.
    pub eps: f32,
    /// Moments and step count.
    pub state: OptimizerState,
}

impl Adam {
    /// Fresh state for `model`.
    pub fn new(model: &ActorCritic, learning_rate: f32, beta1: f32, beta2: f32, eps: f32) -> Self {
        let sizes = model.param_sizes();
        Adam {
            learning_rate,
            beta1,
            beta2,
            eps,
            state: OptimizerState {
                step: 0,
                first_moment: sizes.iter().map(|&n| vec![0.0; n]).collect(),
                second_moment: sizes.iter().map(|&n| vec![0.0; n]).collect(),
            },
        }
    }

    /// One update of `model` with `grads`.
    pub fn step(&mut self, model: &mut ActorCritic, grads: &Grads) {
        self.state.step += 1;
        let t = self.state.step as f64;
        let correction = ((1.0 - (self.beta2 as f64).powf(t)).sqrt()
            / (1.0 - (self.beta1 as f64).powf(t))) as f32;
        let lr = self.learning_rate * correction;
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let state = &mut self.state;
        let hyper = AdamStep {
            beta1: b1,
            beta2: b2,
            lr,
            eps,
        };
        let mut i = 0;
        model.for_each_param_mut(|p| {
            simd::adam(
                p,
                grads.tensor(i),
                &mut state.first_moment[i],
                &mut state.second_moment[i],
                hyper,
            );
            i += 1;
        });
    }
}
