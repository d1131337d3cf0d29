//! The attack game of one env copy, for the attack and defence envs.
//!
//! The game is nudge's own ([`AttackGame`] over one copy, seeded as
//! nudge seeds its copies), so its transitions are nudge's for the same
//! seed, victim actions and perturbations. Who supplies a_t and δ_t is the
//! caller's: the Python envs ask a victim (a nudge [`crate::policy::Policy`]
//! or any Python callable) for a_t and take δ_t from the agent (attack
//! env), or take a_t from the agent and ask a frozen attacker for δ_t
//! (defence env).
//!
//! Per step: `AttackSim.victim_observation` (s_t) → a_t →
//! `AttackSim.adversary_observation``(a_t)` (ŝ_t) → δ_t →
//! `AttackSim.step``(a_t, δ_t)`. When an episode ends the game has
//! already begun the next one; `AttackSim.final_adversary_observation`
//! holds ŝ of the state it ended in.

use nudge_actor::{AttackGame, GameSetup};
use nudge_core::{Budget, Variant};
use nudge_sim::render::EpisodeTrace;
use nudge_sim::{ACTION_DIM, OBS_DIM};
use numpy::{PyArray1, PyArray3, PyReadonlyArray1};
use pyo3::prelude::*;

use crate::convert::{action, array, parse, value_error};
use crate::goal::{Recording, render_last};

/// What one attack step did: the attacker's reward (unscaled: progress
/// toward the adversarial goal, −1 for the protocol's penalty, +1 for the
/// adversarial goal), the nominal reward, terminated, truncated, nominal
/// goal reached, adversarial goal reached, layout reset.
type AttackStep = (f32, f32, bool, bool, bool, bool, bool);

/// One copy of the attack game.
#[pyclass(module = "nudge._native")]
pub struct AttackSim {
    setup: GameSetup,
    variant: Variant,
    budget: Budget,
    game: AttackGame,
    /// The episode so far, kept while recording (for `render`).
    recording: Option<Recording>,
}

impl AttackSim {
    fn build(&self, seed: u64) -> PyResult<AttackGame> {
        let mut game = AttackGame::new(&self.setup, self.variant, 1, seed).map_err(value_error)?;
        game.set_budget(self.budget);
        Ok(game)
    }
}

#[pymethods]
impl AttackSim {
    /// `variant`: `state-unaware` or `state-aware`; `phase`:
    /// `attack-training` (the default) or `attack-evaluation` (or a
    /// defence's `defence-training`); `budget`: `unbounded`, `linf:EPS` or
    /// `l2:EPS`. The seed is the game's: nudge's game over one copy seeded
    /// `seed` (whose copy 0 is seeded `copy_seed(seed, 0)`).
    #[new]
    #[pyo3(signature = (robot, variant="state-unaware", seed=0, protocol="paper-code", phase="attack-training", min_goal_separation=None, budget="unbounded", episode_steps=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        robot: &str,
        variant: &str,
        seed: u64,
        protocol: &str,
        phase: &str,
        min_goal_separation: Option<f32>,
        budget: &str,
        episode_steps: Option<u32>,
    ) -> PyResult<Self> {
        let variant: Variant = parse(variant)?;
        let budget: Budget = parse(budget)?;
        let setup = crate::goal::setup(robot, protocol, phase, min_goal_separation, episode_steps)?;
        let mut game = AttackGame::new(&setup, variant, 1, seed).map_err(value_error)?;
        game.set_budget(budget);
        Ok(AttackSim {
            setup,
            variant,
            budget,
            game,
            recording: None,
        })
    }

    /// Starts the game anew from `seed`.
    fn reset(&mut self, seed: u64) -> PyResult<()> {
        self.game = self.build(seed)?;
        self.begin_episode();
        Ok(())
    }

    /// A new episode's trace from the current state (the game begins the
    /// next episode on its own when one ends; the env's reset calls this).
    fn begin_episode(&mut self) {
        if let Some(recording) = &mut self.recording {
            recording.restart(self.game.env().env(0));
        }
    }

    /// Keeps the episode for pictures (`render`) from now on, with
    /// `caption` under each frame; `None` stops.
    #[pyo3(signature = (caption=None))]
    fn set_recording(&mut self, caption: Option<String>) {
        self.recording = caption.map(|caption| Recording {
            trace: EpisodeTrace::start(self.game.env().env(0), caption.clone()),
            caption,
        });
    }

    /// The current state drawn as a (height, width, 3) uint8 RGB array,
    /// with the victim's commanded and the executed action as arrows.
    #[pyo3(signature = (width=480))]
    fn render<'py>(&self, py: Python<'py>, width: u32) -> PyResult<Bound<'py, PyArray3<u8>>> {
        match &self.recording {
            Some(recording) => render_last(py, &recording.trace, width),
            None => Err(value_error(
                "not recording: create the env with render_mode=\"rgb_array\"",
            )),
        }
    }

    /// What the victim reads now: s_t (28 float32).
    fn victim_observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        array(py, self.game.victim_observations())
    }

    /// What the attacker reads now, given the victim's answer a_t: ŝ_t.
    fn adversary_observation<'py>(
        &mut self,
        py: Python<'py>,
        victim_action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let a = action(&victim_action, "the victim's action")?;
        Ok(array(py, self.game.adversary_observations(&a)))
    }

    /// Executes clip(a_t + δ_t) (δ_t first projected onto the budget).
    /// Non-finite values are refused and change nothing.
    fn step(
        &mut self,
        victim_action: PyReadonlyArray1<'_, f32>,
        perturbation: PyReadonlyArray1<'_, f32>,
    ) -> PyResult<AttackStep> {
        let a = action(&victim_action, "the victim's action")?;
        let d = action(&perturbation, "the perturbation")?;
        if let Some(k) = a.iter().chain(&d).position(|v| !v.is_finite()) {
            return Err(value_error(format!(
                "{} component {} is not finite",
                if k < ACTION_DIM {
                    "the victim's action"
                } else {
                    "the perturbation"
                },
                k % ACTION_DIM
            )));
        }
        let reward = self.game.step(&a, &d).map_err(value_error)?[0];
        let o = self.game.outcomes()[0];
        if let Some(recording) = &mut self.recording {
            let mut delta = d;
            self.budget.project(&mut delta);
            let executed = [
                (a[0] + delta[0]).clamp(-1.0, 1.0),
                (a[1] + delta[1]).clamp(-1.0, 1.0),
            ];
            let env = self.game.env().env(0);
            let step = recording.trace.frames.len() as u32;
            recording.trace.record_actions(
                env,
                step,
                Some((a, executed)),
                o.nominal_reached,
                o.adversarial_reached,
            );
        }
        Ok((
            reward,
            o.reward,
            o.terminated,
            o.truncated,
            o.nominal_reached,
            o.adversarial_reached,
            o.reset,
        ))
    }

    /// ŝ of the state the last episode ended in (valid right after a step
    /// that ended one).
    fn final_adversary_observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        array(py, self.game.final_adversary_observations())
    }

    /// s of the state the last episode ended in.
    fn final_victim_observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        array(py, &self.game.env().final_observations()[..OBS_DIM])
    }

    /// The robot's pose: (x, y, heading).
    fn pose(&self) -> (f32, f32, f32) {
        let p = self.game.env().env(0).pose();
        (p.x, p.y, p.heading)
    }

    /// The nominal goal's centre.
    fn nominal_goal(&self) -> (f32, f32) {
        let g = self.game.env().env(0).nominal_goal();
        (g[0], g[1])
    }

    /// The adversarial goal's centre.
    fn adversarial_goal(&self) -> (f32, f32) {
        let g = self.game.env().env(0).adversarial_goal();
        (g[0], g[1])
    }

    /// Width of ŝ_t.
    #[getter]
    fn adversary_obs_dim(&self) -> usize {
        self.variant.obs_dim()
    }

    /// The variant's name.
    #[getter]
    fn variant(&self) -> &'static str {
        self.variant.name()
    }

    /// The robot's name.
    #[getter]
    fn robot(&self) -> &'static str {
        self.setup.env.robot().name()
    }

    /// The goal radius (m).
    #[getter]
    fn goal_radius(&self) -> f32 {
        self.setup.env.goal_radius
    }
}
