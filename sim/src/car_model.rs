//! The Car's planar motion as a fitted one-step model of MuJoCo's.
//!
//! MuJoCo's Car is two wheels in soft, pyramidal-cone contacts and a ball
//! caster; a hand-made force model fitted to three reference sets matched
//! those sets and missed command shapes it had not seen. This model is
//! fitted to data instead (`docs/studies/car-dynamics/`: 170 command
//! sequences of ten shapes recorded in MuJoCo from 8 start headings, 60 %
//! fitted, the rest held out), and predicts the change of the body
//! origin's velocity over one env step:
//!
//! `Δs = W · φ(s_t, s_t − s_{t−1}, u_t, u_t − u_{t−1})`, with
//! `s = (v_forward, v_left, ω)` at a step's end in the driving frame and
//! `u = clamp(a / 0.02, −1, 1)` (car.xml's motors: gear 1, force range
//! ±0.02, so a command past 0.02 changes nothing).
//!
//! φ holds every product of a bicubic command basis `u0^p · u1^q` (p, q ≤ 3)
//! with a quadratic state basis: 1, the six scaled inputs
//! (`v_f/0.8, v_l/0.1, ω/1.5` and their one-step changes), their 21
//! products, and the commands' changes (480 features). W was fitted by
//! ridge least squares on the heading-mean trajectories, then three rounds
//! of "Data as Demonstrator" (open-loop rollouts of the model added to the
//! fit), which makes it stable over long rollouts. Predicted states are
//! held to the recorded range (10 % margin) as a guard: outside the data
//! nothing is claimed, and walls are rapier's.
//!
//! The coefficients (`car_model.json`, the study's `model.json` trimmed)
//! are compiled in, folded once at first use into one weight per feature
//! and output, so a step is one pass over 480 features with nothing
//! allocated.

use std::sync::OnceLock;

/// Commands, state values and their history per feature group.
const COMMAND_POWERS: usize = 4;
/// The state basis: 1, 6 linear, 21 quadratic, 2 command changes.
const STATE_BASIS: usize = 30;
/// Features of the model.
pub const FEATURES: usize = COMMAND_POWERS * COMMAND_POWERS * STATE_BASIS;
/// Scales that bring forward speed, side speed and turning rate to O(1).
const SCALE: [f64; 3] = [0.8, 0.1, 1.5];

/// The body origin's motion at a step's end in the driving frame:
/// forward and left speed (m/s) and turning rate (rad/s).
pub type CarVelocity = [f32; 3];

/// The fitted coefficients, folded for evaluation.
pub struct CarModel {
    /// Per feature and output: `W / std · scale` (the standardisation and
    /// the output scale folded in).
    weights: Vec<[f64; 3]>,
    /// Per output: what the feature means contribute, `−Σ mean · weight`.
    bias: [f64; 3],
    /// Bounds of a predicted state (the recorded range with a margin).
    low: [f64; 3],
    high: [f64; 3],
    /// |a| at which a wheel's torque saturates.
    force_saturation: f32,
}

#[derive(serde::Deserialize)]
struct ModelFile {
    feature_names: Vec<String>,
    feature_mean: Vec<f64>,
    feature_std: Vec<f64>,
    #[serde(rename = "W")]
    weights: Vec<[f64; 3]>,
    state_clip_lo: [f64; 3],
    state_clip_hi: [f64; 3],
    dt: f64,
    force_saturation: f32,
}

/// The names of the state basis in the order the fit wrote them.
fn state_basis_names() -> Vec<String> {
    let linear = ["vf", "vl", "w", "dvf", "dvl", "dw"];
    let mut names = vec!["1".to_string()];
    names.extend(linear.iter().map(|n| n.to_string()));
    for i in 0..linear.len() {
        for j in i..linear.len() {
            names.push(format!("{}*{}", linear[i], linear[j]));
        }
    }
    names.push("du0".into());
    names.push("du1".into());
    names
}

/// The feature names in evaluation order: command power of u0 outermost,
/// then of u1, then the state basis.
pub fn feature_names() -> Vec<String> {
    let state = state_basis_names();
    let mut names = Vec::with_capacity(FEATURES);
    for p0 in 0..COMMAND_POWERS {
        for p1 in 0..COMMAND_POWERS {
            for s in &state {
                names.push(format!("u0^{p0}*u1^{p1}*{s}"));
            }
        }
    }
    names
}

impl CarModel {
    /// Reads a model file as the study writes it, checking that its
    /// features are the ones evaluated here.
    pub fn from_json(text: &str, step_seconds: f32) -> Result<CarModel, String> {
        let file: ModelFile = serde_json::from_str(text).map_err(|e| e.to_string())?;
        if file.feature_names != feature_names() {
            return Err("the model's features are not the bicubic × quadratic set".into());
        }
        if file.feature_mean.len() != FEATURES
            || file.feature_std.len() != FEATURES
            || file.weights.len() != FEATURES
        {
            return Err(format!("the model must hold {FEATURES} features"));
        }
        if (file.dt - f64::from(step_seconds)).abs() > 1e-9 {
            return Err(format!(
                "the model steps {} s, the Car {step_seconds} s",
                file.dt
            ));
        }
        let mut bias = [0.0; 3];
        let weights = (0..FEATURES)
            .map(|i| {
                let std = file.feature_std[i];
                let mut w = [0.0; 3];
                for k in 0..3 {
                    w[k] = file.weights[i][k] / std * SCALE[k];
                    bias[k] -= file.feature_mean[i] * w[k];
                }
                w
            })
            .collect();
        Ok(CarModel {
            weights,
            bias,
            low: file.state_clip_lo,
            high: file.state_clip_hi,
            force_saturation: file.force_saturation,
        })
    }

    /// The model compiled into nudge.
    pub fn calibrated() -> &'static CarModel {
        static MODEL: OnceLock<CarModel> = OnceLock::new();
        MODEL.get_or_init(|| {
            CarModel::from_json(include_str!("car_model.json"), 0.04)
                .unwrap_or_else(|e| panic!("sim/src/car_model.json: {e}"))
        })
    }

    /// |a| at which a wheel's torque saturates (car.xml's force range).
    pub fn force_saturation(&self) -> f32 {
        self.force_saturation
    }

    /// The saturated wheel commands `u` for an action.
    pub fn commands(&self, action: [f32; 2]) -> [f32; 2] {
        action.map(|a| (a / self.force_saturation).clamp(-1.0, 1.0))
    }

    /// The velocity at the end of a step under commands `command` (from
    /// [`CarModel::commands`]), from `now` at its start, `before` at the
    /// start of the previous step and that step's `last_command`.
    ///
    /// MuJoCo's Car is its own mirror image: swapping the wheels' commands
    /// mirrors its motion (side speed and turning rate change sign). The
    /// fit is not exactly so, and under equal small commands its slight
    /// bias adds up to a drift MuJoCo's car does not have (0.6 m to the
    /// side over 300 steps at `[0.01, 0.01]`), so the change is the mean
    /// of the fit's prediction and its mirror image's, which is mirror
    /// symmetric by construction.
    pub fn next(
        &self,
        now: CarVelocity,
        before: CarVelocity,
        command: [f32; 2],
        last_command: [f32; 2],
    ) -> CarVelocity {
        const MIRROR: [f64; 3] = [1.0, -1.0, -1.0];
        let mut linear = [0.0f64; 6];
        let mut mirrored = [0.0f64; 6];
        for k in 0..3 {
            linear[k] = f64::from(now[k]) / SCALE[k];
            linear[3 + k] = f64::from(now[k] - before[k]) / SCALE[k];
            mirrored[k] = MIRROR[k] * linear[k];
            mirrored[3 + k] = MIRROR[k] * linear[3 + k];
        }
        let command_change = [
            f64::from(command[0] - last_command[0]),
            f64::from(command[1] - last_command[1]),
        ];
        let direct = self.change(&linear, command_change, command);
        let mirror = self.change(
            &mirrored,
            [command_change[1], command_change[0]],
            [command[1], command[0]],
        );
        let mut next = [0.0f32; 3];
        for k in 0..3 {
            let change = 0.5 * (direct[k] + MIRROR[k] * mirror[k]);
            next[k] = (f64::from(now[k]) + change).clamp(self.low[k], self.high[k]) as f32;
        }
        next
    }

    /// The fit's velocity change for scaled state inputs `linear` (speeds,
    /// then their changes), the commands' changes and the commands.
    fn change(&self, linear: &[f64; 6], command_change: [f64; 2], command: [f32; 2]) -> [f64; 3] {
        let mut state = [0.0f64; STATE_BASIS];
        state[0] = 1.0;
        state[1..7].copy_from_slice(linear);
        let mut n = 7;
        for i in 0..6 {
            for j in i..6 {
                state[n] = linear[i] * linear[j];
                n += 1;
            }
        }
        state[n] = command_change[0];
        state[n + 1] = command_change[1];

        let powers = |u: f32| {
            let u = f64::from(u);
            [1.0, u, u * u, u * u * u]
        };
        let (u0, u1) = (powers(command[0]), powers(command[1]));
        let mut change = self.bias;
        let mut blocks = self.weights.chunks_exact(STATE_BASIS);
        for p0 in u0 {
            for p1 in u1 {
                let block = blocks.next().unwrap_or(&[]);
                let mut sum = [0.0f64; 3];
                for (w, s) in block.iter().zip(state) {
                    sum[0] += w[0] * s;
                    sum[1] += w[1] * s;
                    sum[2] += w[2] * s;
                }
                let power = p0 * p1;
                for k in 0..3 {
                    change[k] += power * sum[k];
                }
            }
        }
        change
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_compiled_model_loads_and_rests_at_rest() {
        let model = CarModel::calibrated();
        assert_eq!(model.force_saturation(), 0.02);
        let rest = model.next([0.0; 3], [0.0; 3], [0.0; 2], [0.0; 2]);
        for v in rest {
            assert!(v.abs() < 0.01, "at rest with no command it moves: {rest:?}");
        }
    }

    #[test]
    fn full_forward_reaches_mujocos_top_speed() {
        // MuJoCo's Car reaches about 0.80 m/s forward at full torque; its
        // actions are [right, left] in car.xml's motor order.
        let model = CarModel::calibrated();
        let (mut now, mut before, mut last) = ([0.0f32; 3], [0.0f32; 3], [0.0f32; 2]);
        let command = model.commands([1.0, 1.0]);
        for _ in 0..300 {
            let next = model.next(now, before, command, last);
            (before, now, last) = (now, next, command);
        }
        assert!(
            (now[0].abs() - 0.8).abs() < 0.08,
            "steady forward speed {now:?}"
        );
        assert!(now[2].abs() < 0.2, "a straight command turns: {now:?}");
    }

    #[test]
    fn a_file_with_other_features_is_refused() {
        let text = include_str!("car_model.json").replace("u0^3*u1^3*du1", "u0^3*u1^3*dux");
        assert!(CarModel::from_json(&text, 0.04).is_err());
        assert!(CarModel::from_json(include_str!("car_model.json"), 0.02).is_err());
    }
}
