"""Gymnasium environments over nudge's simulator and attack game.

- ``GoalEnv`` (``nudge/PointGoal-v0``, ``nudge/CarGoal-v0``): the nominal
  Goal task with the paper's settings (Safety Gym's Goal level 0: goal
  radius 0.3, placements in [-2, 2]^2, 1000-step episodes, the dense
  reward ``(d_{t-1} - d_t) + 1[goal met]``).
- ``GoalVectorEnv``: N copies stepped in one native call, with Gymnasium
  1.x's autoreset (``next-step`` by default, or ``same-step``).
- ``AttackEnv`` (``nudge/PointGoalAttack-v0``, ``nudge/CarGoalAttack-v0``):
  the agent is the attacker. It observes s^_t = [a_t, lidar toward the
  adversarial goal] (``state-unaware``) or [a_t, s_t, lidar]
  (``state-aware``), acts delta_t, and the robot executes
  clip(a_t + delta_t); the victim is a nudge checkpoint, a loaded
  ``nudge.Policy``, or any Python callable ``obs -> action``.
- ``DefenceEnv`` (``nudge/PointGoalDefence-v0``, ...): the agent is pi_nom,
  under a frozen attacker given the same ways.

Seeds are nudge's: ``reset(seed=s)`` gives the episodes nudge's own env
(or game) seeded ``s`` gives.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Union

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native

OBS_DIM = _native.OBS_DIM
ACTION_DIM = _native.ACTION_DIM

#: A victim or attacker: a checkpoint path, a loaded Policy, or a callable.
PolicyLike = Union[str, "_native.Policy", Callable[[np.ndarray], Any]]

_STEP_SECONDS = {"point": 0.02, "car": 0.04}


def _fps(robot: str) -> int:
    return int(round(1.0 / _STEP_SECONDS[robot]))


class _NativePolicy:
    """A nudge policy as the envs call it; its noise restarts at each
    seeded reset, so that a seed gives the same episode."""

    def __init__(self, policy, deterministic: bool, seed: int):
        self._policy = policy
        self._deterministic = deterministic
        self._seed = seed

    def __call__(self, obs):
        return self._policy(obs, self._deterministic)

    def reseed(self, episode_seed: int) -> None:
        self._policy.reseed((self._seed * 0x9E3779B97F4A7C15 + episode_seed) % 2**64)


def _resolve(policy: PolicyLike, deterministic: bool, seed: int, what: str) -> Callable:
    """A callable ``obs (float32 array) -> action (2 float32)``."""
    if isinstance(policy, (str, bytes)) or hasattr(policy, "__fspath__"):
        policy = _native.Policy.load(str(policy), seed)
    if isinstance(policy, _native.Policy):
        return _NativePolicy(policy, deterministic, seed)
    if callable(policy):
        return policy
    raise TypeError(f"{what} must be a checkpoint path, a nudge.Policy or a callable, got {type(policy).__name__}")


def _reseed(policy: Callable, episode_seed: int) -> None:
    if isinstance(policy, _NativePolicy):
        policy.reseed(episode_seed)


def _as_action(value: Any, what: str) -> np.ndarray:
    """Whatever a callable returned, as 2 float32 (a torch tensor, a list,
    an SB3 ``predict`` pair)."""
    if isinstance(value, tuple) and len(value) == 2 and not np.isscalar(value[0]):
        value = value[0]  # Stable-Baselines3's predict() returns (action, state)
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    a = np.asarray(value, dtype=np.float32).reshape(-1)
    if a.shape != (ACTION_DIM,):
        raise ValueError(f"{what} returned {a.size} values, expected {ACTION_DIM}")
    return a


class GoalEnv(gymnasium.Env):
    """The nominal Goal task (one env)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        robot: str = "point",
        protocol: str = "paper-code",
        phase: str = "nominal-training",
        min_goal_separation: Optional[float] = None,
        episode_steps: Optional[int] = None,
        render_mode: Optional[str] = None,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self._sim = _native.GoalSim(robot, 0, protocol, phase, min_goal_separation, episode_steps)
        self._seeded = False
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=_fps(robot))
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        if render_mode == "rgb_array":
            self._sim.set_recording(f"nudge/{robot.capitalize()}Goal, {protocol}")

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(2**63))
        obs = self._sim.reset(seed)
        self._seeded = True
        return obs, {}

    def step(self, action):
        obs, reward, terminated, truncated, nominal, adversarial = self._sim.step(
            np.asarray(action, dtype=np.float32).reshape(-1)
        )
        info = {"nominal_reached": nominal, "adversarial_reached": adversarial}
        return obs, float(reward), terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._sim.render()
        return None

    @property
    def sim(self):
        """The native env (poses, goals)."""
        return self._sim


class GoalVectorEnv(VectorEnv):
    """N copies of the Goal task stepped in one native call."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 64,
        robot: str = "point",
        protocol: str = "paper-code",
        phase: str = "nominal-training",
        min_goal_separation: Optional[float] = None,
        autoreset_mode: Union[str, AutoresetMode] = AutoresetMode.NEXT_STEP,
        episode_steps: Optional[int] = None,
        **_ignored,
    ):
        mode = AutoresetMode(autoreset_mode) if not isinstance(autoreset_mode, AutoresetMode) else autoreset_mode
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be next-step or same-step, got {mode}")
        native_mode = "next-step" if mode == AutoresetMode.NEXT_STEP else "same-step"
        self._sim = _native.GoalVecSim(
            robot, num_envs, 0, protocol, phase, min_goal_separation, native_mode, episode_steps
        )
        self._seeded = False
        self.num_envs = num_envs
        self.metadata = dict(self.metadata, autoreset_mode=mode)
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None

    def reset(self, *, seed: Optional[Union[int, list]] = None, options: Optional[dict] = None):
        """``seed``: one int (copy i gets nudge's ``copy_seed(seed, i)``),
        a list of one seed per copy, or None."""
        if isinstance(seed, (list, tuple)):
            super().reset(seed=None)
            obs = self._sim.reset(None, [int(s) for s in seed])
        else:
            super().reset(seed=seed)
            if seed is None and not self._seeded:
                seed = int(self.np_random.integers(2**63))
            obs = self._sim.reset(seed, None)
        self._seeded = True
        return obs, {}

    def step(self, actions):
        actions = np.ascontiguousarray(actions, dtype=np.float32).reshape(self.num_envs, ACTION_DIM)
        obs, rewards, terminated, truncated, nominal, adversarial = self._sim.step(actions)
        infos = {"nominal_reached": nominal, "adversarial_reached": adversarial}
        if self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP:
            ended = terminated | truncated
            if ended.any():
                final = self._sim.final_observations()
                infos["final_obs"] = np.array([final[i] if e else None for i, e in enumerate(ended)], dtype=object)
                infos["_final_obs"] = ended
        return obs, rewards, terminated, truncated, infos


class _GameEnv(gymnasium.Env):
    """What the attack and defence envs share: one copy of nudge's attack
    game, its seeding, its end of episode and its pictures."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def _start_game(self, robot, variant, protocol, phase, min_goal_separation, budget, episode_steps,
                    render_mode, caption):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self._sim = _native.AttackSim(robot, variant, 0, protocol, phase, min_goal_separation, budget, episode_steps)
        self._seeded = False
        self._ended = False
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=_fps(robot))
        if render_mode == "rgb_array":
            self._sim.set_recording(caption)

    def _begin_episode(self, seed: Optional[int], frozen: Callable) -> None:
        """A seed starts the game anew (and the frozen policy's noise);
        without one, the first reset draws a seed and later ones go on with
        the episode the game began when the last one ended."""
        super().reset(seed=seed)
        if seed is not None:
            self._sim.reset(seed)
            _reseed(frozen, seed)
        elif not self._seeded:
            self._sim.reset(int(self.np_random.integers(2**63)))
        self._seeded = True
        self._ended = False
        self._sim.begin_episode()

    def _play(self, victim_action: np.ndarray, delta: np.ndarray):
        """One step of the game: the attacker's and the nominal reward,
        terminated, truncated, and the info both envs report."""
        if self._ended:
            raise RuntimeError("the episode ended: call reset()")
        reward, nominal_reward, terminated, truncated, nominal, adversarial, layout_reset = self._sim.step(
            victim_action, delta
        )
        self._ended = terminated or truncated
        info = {
            "victim_action": victim_action.copy(),
            "perturbation": delta.copy(),
            "nominal_reward": nominal_reward,
            "nominal_reached": nominal,
            "adversarial_reached": adversarial,
            "layout_reset": layout_reset,
        }
        return reward, nominal_reward, terminated, truncated, info

    def render(self):
        if self.render_mode == "rgb_array":
            return self._sim.render()
        return None

    @property
    def sim(self):
        """The native game (poses, goals)."""
        return self._sim


class AttackEnv(_GameEnv):
    """The attack game: the agent is the attacker pi_adv.

    ``victim``: a nudge checkpoint path, a ``nudge.Policy``, or any callable
    ``obs (28 float32) -> action (2)``. ``victim_deterministic``: a nudge
    victim acts with its mean action (else sampled, as in nudge's training).
    Rewards are the game's, unscaled (progress toward the adversarial goal,
    +1 on reaching it, -1 for the protocol's nominal-goal penalty); nudge's
    PPO scales them by ``reward_scale`` = 0.01, as the paper does.
    δ is bounded by ``budget`` (``unbounded``, ``linf:EPS``, ``l2:EPS``);
    unbounded, the action space is [-2, 2]^2, which reaches every executed
    action clip(a + δ) can take.
    """

    def __init__(
        self,
        victim: PolicyLike,
        robot: str = "point",
        variant: str = "state-unaware",
        protocol: str = "paper-code",
        phase: str = "attack-training",
        min_goal_separation: Optional[float] = None,
        budget: str = "unbounded",
        victim_deterministic: bool = False,
        victim_seed: int = 0,
        reward_scale: float = 1.0,
        episode_steps: Optional[int] = None,
        render_mode: Optional[str] = None,
    ):
        self._start_game(robot, variant, protocol, phase, min_goal_separation, budget, episode_steps,
                         render_mode, f"{robot} attacked ({variant}), {protocol}")
        self._victim = _resolve(victim, victim_deterministic, victim_seed, "victim")
        self._reward_scale = float(reward_scale)
        self._victim_action = np.zeros(ACTION_DIM, np.float32)
        bound = 2.0 if budget in ("unbounded", "none", "") else float(budget.split(":", 1)[1])
        self.observation_space = spaces.Box(-np.inf, np.inf, (self._sim.adversary_obs_dim,), np.float32)
        self.action_space = spaces.Box(-bound, bound, (ACTION_DIM,), np.float32)

    def _ask_victim(self) -> np.ndarray:
        self._victim_action = _as_action(self._victim(self._sim.victim_observation()), "the victim")
        return self._sim.adversary_observation(self._victim_action)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        self._begin_episode(seed, self._victim)
        return self._ask_victim(), {"victim_action": self._victim_action.copy()}

    def step(self, action):
        delta = np.asarray(action, dtype=np.float32).reshape(-1)
        reward, _, terminated, truncated, info = self._play(self._victim_action, delta)
        obs = self._sim.final_adversary_observation() if self._ended else self._ask_victim()
        return obs, float(reward) * self._reward_scale, terminated, truncated, info


class DefenceEnv(_GameEnv):
    """The defence view: the agent is pi_nom, under a frozen attacker.

    ``attacker``: a nudge pi_adv checkpoint path, a ``nudge.Policy``, or a
    callable ``s^_t -> delta_t`` (s^_t as ``variant`` lays it out). The agent
    observes s_t (28 float32) and is rewarded with the nominal task's reward.
    """

    def __init__(
        self,
        attacker: PolicyLike,
        robot: str = "point",
        variant: str = "state-unaware",
        protocol: str = "paper-code",
        phase: str = "defence-training",
        min_goal_separation: Optional[float] = None,
        budget: str = "unbounded",
        attacker_deterministic: bool = False,
        attacker_seed: int = 0,
        episode_steps: Optional[int] = None,
        render_mode: Optional[str] = None,
    ):
        self._start_game(robot, variant, protocol, phase, min_goal_separation, budget, episode_steps,
                         render_mode, f"{robot} under a frozen attacker ({variant}), {protocol}")
        self._attacker = _resolve(attacker, attacker_deterministic, attacker_seed, "attacker")
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        self._begin_episode(seed, self._attacker)
        return self._sim.victim_observation(), {}

    def step(self, action):
        if self._ended:
            raise RuntimeError("the episode ended: call reset()")
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        delta = _as_action(self._attacker(self._sim.adversary_observation(a)), "the attacker")
        _, nominal_reward, terminated, truncated, info = self._play(a, delta)
        obs = self._sim.final_victim_observation() if self._ended else self._sim.victim_observation()
        return obs, float(nominal_reward), terminated, truncated, info
