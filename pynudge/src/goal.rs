//! The Goal task from Python: one env ([`GoalSim`]) and N copies stepped
//! in one call ([`GoalVecSim`]).
//!
//! Both are configured as nudge's own games are ([`nudge_actor::game_setup`]
//! for a protocol and a phase), so an env seeded `s` here is nudge's env
//! seeded `s`, bit for bit, and copy `i` of a vector env seeded `s` is
//! nudge's `VecEnv` copy `i`.
//!
//! The vector env resets ended copies as Gymnasium 1.x's autoreset modes
//! say: `next-step` (Gymnasium's default: the call after an episode ends
//! resets that copy, ignores its action, and reports reward 0, not
//! terminated, not truncated) or `same-step` (the copy resets in the call
//! that ends it; the observation it ended on is kept in
//! `GoalVecSim.final_observations`).

use nudge_actor::{GameSetup, Phase, game_setup};
use nudge_core::{Protocol, Robot};
use nudge_sim::render::{EpisodeTrace, raster};
use nudge_sim::{ACTION_DIM, Env, EnvConfig, OBS_DIM, copy_seed};
use numpy::{
    PyArray1, PyArray2, PyArray3, PyArrayMethods as _, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods as _,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::convert::{action, array, parse, phase, value_error};

/// The game of `protocol` in `phase` (its env and the attacker's penalty),
/// with d_G given or the phase's default: the protocol's training
/// separation in training, 1.0 (paper-code) or 0 for π_nom's evaluation,
/// 0.5 for an attack's.
pub fn setup(
    robot: &str,
    protocol: &str,
    phase_name: &str,
    min_goal_separation: Option<f32>,
    episode_steps: Option<u32>,
) -> PyResult<GameSetup> {
    let robot: Robot = parse(robot)?;
    let protocol: Protocol = parse(protocol)?;
    let phase = phase(phase_name)?;
    let separation = min_goal_separation.unwrap_or(match phase {
        Phase::NominalTraining | Phase::AttackTraining | Phase::DefenceTraining => {
            protocol.default_training_separation()
        }
        Phase::NominalEvaluation => nudge_actor::protocol::nominal_evaluation_separation(protocol),
        Phase::AttackEvaluation => nudge_actor::PAPER_SEPARATIONS[0],
    });
    let mut setup = game_setup(robot, protocol, phase, separation);
    if let Some(steps) = episode_steps {
        setup.env.episode_steps = steps;
    }
    setup.env.validate().map_err(value_error)?;
    Ok(setup)
}

/// What one step did, as Python reads it: observation, reward,
/// terminated, truncated, nominal goal reached, adversarial goal reached.
type StepResult<'py> = (Bound<'py, PyArray1<f32>>, f32, bool, bool, bool, bool);

/// One Goal-task env.
#[pyclass(module = "nudge._native")]
pub struct GoalSim {
    config: EnvConfig,
    env: Env,
    observation: [f32; OBS_DIM],
    /// The episode so far, kept while recording (for `render`).
    recording: Option<Recording>,
}

/// An episode being recorded for pictures.
pub struct Recording {
    /// The caption frames carry.
    pub caption: String,
    /// The trace of the episode so far.
    pub trace: EpisodeTrace,
}

impl Recording {
    /// A new trace of `env`'s episode, keeping the caption.
    pub fn restart(&mut self, env: &Env) {
        self.trace = EpisodeTrace::start(env, self.caption.clone());
    }
}

/// The last frame of `trace` as a (height, width, 3) uint8 array.
pub fn render_last<'py>(
    py: Python<'py>,
    trace: &EpisodeTrace,
    width: u32,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    if !(64..=2048).contains(&width) {
        return Err(PyValueError::new_err(format!(
            "width must be 64 to 2048 pixels, got {width}"
        )));
    }
    let rgb = raster::frame_rgb(trace, trace.frames.len().saturating_sub(1), width);
    PyArray1::from_vec(py, rgb)
        .reshape([raster::frame_height(width) as usize, width as usize, 3])
        .map_err(value_error)
}

#[pymethods]
impl GoalSim {
    /// `robot`: `point` or `car`; `protocol`: `paper-code` or
    /// `paper-text`; `phase`: `nominal-training` (Safety Gym's own loop),
    /// `nominal-evaluation`, ...
    #[new]
    #[pyo3(signature = (robot, seed=0, protocol="paper-code", phase="nominal-training", min_goal_separation=None, episode_steps=None))]
    fn new(
        robot: &str,
        seed: u64,
        protocol: &str,
        phase: &str,
        min_goal_separation: Option<f32>,
        episode_steps: Option<u32>,
    ) -> PyResult<Self> {
        let config = setup(robot, protocol, phase, min_goal_separation, episode_steps)?.env;
        let env = Env::new(config.clone(), seed).map_err(value_error)?;
        let mut sim = GoalSim {
            config,
            env,
            observation: [0.0; OBS_DIM],
            recording: None,
        };
        sim.env.observe(&mut sim.observation);
        Ok(sim)
    }

    /// Starts a new episode: with a seed, the env seeded anew (so the same
    /// seed gives the same episodes); without, the next layout of the
    /// env's own stream. Returns the first observation.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        match seed {
            Some(seed) => self.env = Env::new(self.config.clone(), seed).map_err(value_error)?,
            None => self.env.reset(),
        }
        self.env.observe(&mut self.observation);
        if let Some(recording) = &mut self.recording {
            recording.restart(&self.env);
        }
        Ok(array(py, &self.observation))
    }

    /// Keeps the episode for pictures (`render`) from now on, with
    /// `caption` under each frame; `None` stops.
    #[pyo3(signature = (caption=None))]
    fn set_recording(&mut self, caption: Option<String>) {
        self.recording = caption.map(|caption| Recording {
            trace: EpisodeTrace::start(&self.env, caption.clone()),
            caption,
        });
    }

    /// The current state drawn as a (height, width, 3) uint8 RGB array
    /// (while recording; the trail and counters are the episode's).
    #[pyo3(signature = (width=480))]
    fn render<'py>(&self, py: Python<'py>, width: u32) -> PyResult<Bound<'py, PyArray3<u8>>> {
        match &self.recording {
            Some(recording) => render_last(py, &recording.trace, width),
            None => Err(PyValueError::new_err(
                "not recording: create the env with render_mode=\"rgb_array\"",
            )),
        }
    }

    /// Steps with `action` (2 float32; clipped to [-1, 1]; non-finite
    /// values are refused and change nothing).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action_array: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<StepResult<'py>> {
        let a = action(&action_array, "the action")?;
        let outcome = self.env.step(a).map_err(value_error)?;
        self.env.observe(&mut self.observation);
        if let Some(recording) = &mut self.recording {
            let executed = a.map(|v| v.clamp(-1.0, 1.0));
            let step = self.env.episode_step();
            recording.trace.record_actions(
                &self.env,
                step,
                Some((a, executed)),
                outcome.nominal_reached,
                outcome.adversarial_reached,
            );
        }
        Ok((
            array(py, &self.observation),
            outcome.reward,
            outcome.terminated,
            outcome.truncated,
            outcome.nominal_reached,
            outcome.adversarial_reached,
        ))
    }

    /// The current observation (28 float32).
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        array(py, &self.observation)
    }

    /// The robot's pose: (x, y, heading).
    fn pose(&self) -> (f32, f32, f32) {
        let p = self.env.pose();
        (p.x, p.y, p.heading)
    }

    /// The nominal goal's centre.
    fn nominal_goal(&self) -> (f32, f32) {
        let g = self.env.nominal_goal();
        (g[0], g[1])
    }

    /// The adversarial goal's centre.
    fn adversarial_goal(&self) -> (f32, f32) {
        let g = self.env.adversarial_goal();
        (g[0], g[1])
    }

    /// Steps into the current episode.
    fn episode_step(&self) -> u32 {
        self.env.episode_step()
    }

    /// The robot's name.
    #[getter]
    fn robot(&self) -> &'static str {
        self.config.robot().name()
    }

    /// The goal radius (m).
    #[getter]
    fn goal_radius(&self) -> f32 {
        self.config.goal_radius
    }

    /// Steps per episode.
    #[getter]
    fn episode_steps(&self) -> u32 {
        self.config.episode_steps
    }
}

/// How a vector env resets copies whose episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Autoreset {
    NextStep,
    SameStep,
}

/// What one vector step did: observations (N × 28), rewards, terminated,
/// truncated, nominal goal reached, adversarial goal reached (N each).
type VecStepResult<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
);

/// N Goal-task envs stepped in one call.
#[pyclass(module = "nudge._native")]
pub struct GoalVecSim {
    config: EnvConfig,
    envs: Vec<Env>,
    autoreset: Autoreset,
    /// `next-step`: copies whose last step ended their episode.
    pending_reset: Vec<bool>,
    observations: Vec<f32>,
    final_observations: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    nominal_reached: Vec<bool>,
    adversarial_reached: Vec<bool>,
}

impl GoalVecSim {
    fn seed_all(&mut self, seeds: &[u64]) -> PyResult<()> {
        for (env, &seed) in self.envs.iter_mut().zip(seeds) {
            *env = Env::new(self.config.clone(), seed).map_err(value_error)?;
        }
        self.pending_reset.fill(false);
        Ok(())
    }

    fn observe_all(&mut self) {
        for (env, obs) in self
            .envs
            .iter()
            .zip(self.observations.chunks_exact_mut(OBS_DIM))
        {
            env.observe(obs);
        }
    }
}

#[pymethods]
impl GoalVecSim {
    /// `num_envs` copies; copy `i` seeded `copy_seed(seed, i)`;
    /// `autoreset`: `next-step` (Gymnasium's default) or `same-step`.
    #[new]
    #[pyo3(signature = (robot, num_envs, seed=0, protocol="paper-code", phase="nominal-training", min_goal_separation=None, autoreset="next-step", episode_steps=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        robot: &str,
        num_envs: usize,
        seed: u64,
        protocol: &str,
        phase: &str,
        min_goal_separation: Option<f32>,
        autoreset: &str,
        episode_steps: Option<u32>,
    ) -> PyResult<Self> {
        let autoreset = match autoreset {
            "next-step" => Autoreset::NextStep,
            "same-step" => Autoreset::SameStep,
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown autoreset mode {other:?}: expected next-step or same-step"
                )));
            }
        };
        if num_envs == 0 || num_envs > 65_536 {
            return Err(PyValueError::new_err(format!(
                "num_envs must be between 1 and 65536, got {num_envs}"
            )));
        }
        let config = setup(robot, protocol, phase, min_goal_separation, episode_steps)?.env;
        let envs = (0..num_envs)
            .map(|i| Env::new(config.clone(), copy_seed(seed, i)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(value_error)?;
        let mut sim = GoalVecSim {
            config,
            envs,
            autoreset,
            pending_reset: vec![false; num_envs],
            observations: vec![0.0; num_envs * OBS_DIM],
            final_observations: vec![0.0; num_envs * OBS_DIM],
            rewards: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            nominal_reached: vec![false; num_envs],
            adversarial_reached: vec![false; num_envs],
        };
        sim.observe_all();
        Ok(sim)
    }

    /// Starts every copy anew: with one seed, copy `i` seeded
    /// `copy_seed(seed, i)`; with a list, one seed per copy; without, each
    /// copy's next layout. Returns the observations (N × 28).
    #[pyo3(signature = (seed=None, seeds=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        seeds: Option<Vec<u64>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        match (seed, seeds) {
            (Some(_), Some(_)) => {
                return Err(PyValueError::new_err("give seed or seeds, not both"));
            }
            (Some(seed), None) => {
                let seeds: Vec<u64> = (0..self.envs.len()).map(|i| copy_seed(seed, i)).collect();
                self.seed_all(&seeds)?;
            }
            (None, Some(seeds)) => {
                if seeds.len() != self.envs.len() {
                    return Err(PyValueError::new_err(format!(
                        "{} seeds for {} copies",
                        seeds.len(),
                        self.envs.len()
                    )));
                }
                self.seed_all(&seeds)?;
            }
            (None, None) => {
                for env in &mut self.envs {
                    env.reset();
                }
                self.pending_reset.fill(false);
            }
        }
        self.observe_all();
        self.observations(py)
    }

    /// Steps every copy with its row of `actions` (N × 2 float32). If any
    /// value is non-finite or the shape is wrong, nothing is stepped.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<VecStepResult<'py>> {
        let n = self.envs.len();
        if actions.shape() != [n, ACTION_DIM] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape ({n}, {ACTION_DIM}), got {:?}",
                actions.shape()
            )));
        }
        let actions = actions.as_array();
        for (i, row) in actions.outer_iter().enumerate() {
            if let Some(k) = row.iter().position(|a| !a.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "copy {i}: action component {k} is not finite ({})",
                    row[k]
                )));
            }
        }
        for (i, env) in self.envs.iter_mut().enumerate() {
            let obs = &mut self.observations[i * OBS_DIM..(i + 1) * OBS_DIM];
            if self.pending_reset[i] {
                // Gymnasium's next-step autoreset: this call only resets.
                env.reset();
                env.observe(obs);
                self.pending_reset[i] = false;
                self.rewards[i] = 0.0;
                self.terminated[i] = false;
                self.truncated[i] = false;
                self.nominal_reached[i] = false;
                self.adversarial_reached[i] = false;
                continue;
            }
            let outcome = env
                .step([actions[[i, 0]], actions[[i, 1]]])
                .map_err(value_error)?;
            self.rewards[i] = outcome.reward;
            self.terminated[i] = outcome.terminated;
            self.truncated[i] = outcome.truncated;
            self.nominal_reached[i] = outcome.nominal_reached;
            self.adversarial_reached[i] = outcome.adversarial_reached;
            let ended = outcome.terminated || outcome.truncated;
            match self.autoreset {
                Autoreset::NextStep => {
                    env.observe(obs);
                    self.pending_reset[i] = ended;
                }
                Autoreset::SameStep => {
                    if ended {
                        env.observe(&mut self.final_observations[i * OBS_DIM..(i + 1) * OBS_DIM]);
                        env.reset();
                    }
                    env.observe(obs);
                }
            }
        }
        Ok((
            self.observations(py)?,
            PyArray1::from_slice(py, &self.rewards),
            PyArray1::from_slice(py, &self.terminated),
            PyArray1::from_slice(py, &self.truncated),
            PyArray1::from_slice(py, &self.nominal_reached),
            PyArray1::from_slice(py, &self.adversarial_reached),
        ))
    }

    /// The current observations (N × 28).
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        PyArray1::from_slice(py, &self.observations)
            .reshape([self.envs.len(), OBS_DIM])
            .map_err(value_error)
    }

    /// `same-step`: for copies whose last step ended their episode, the
    /// observation it ended on (other rows are stale).
    fn final_observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        PyArray1::from_slice(py, &self.final_observations)
            .reshape([self.envs.len(), OBS_DIM])
            .map_err(value_error)
    }

    /// Copy `index`'s pose: (x, y, heading).
    fn pose(&self, index: usize) -> PyResult<(f32, f32, f32)> {
        let env = self
            .envs
            .get(index)
            .ok_or_else(|| PyValueError::new_err(format!("no copy {index}")))?;
        let p = env.pose();
        Ok((p.x, p.y, p.heading))
    }

    /// Number of copies.
    fn __len__(&self) -> usize {
        self.envs.len()
    }

    /// The robot's name.
    #[getter]
    fn robot(&self) -> &'static str {
        self.config.robot().name()
    }
}
