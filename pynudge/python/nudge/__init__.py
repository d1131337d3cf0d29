"""nudge from Python: its robots as Gymnasium environments, the attack game
as an environment, and its checkpoints as callables.

Importing ``nudge`` registers the environments with Gymnasium:

=============================  ===========================================
``nudge/PointGoal-v0``         the nominal Goal task, Point robot
``nudge/CarGoal-v0``           the same, Car robot
``nudge/PointGoalAttack-v0``   the agent attacks a victim (``victim=``)
``nudge/CarGoalAttack-v0``     the same, Car robot
``nudge/PointGoalDefence-v0``  the agent is pi_nom under a frozen attacker
``nudge/CarGoalDefence-v0``    the same, Car robot
=============================  ===========================================

``gymnasium.make_vec("nudge/PointGoal-v0", num_envs=64,
vectorization_mode="vector_entry_point")`` gives the native vector env.
``nudge.load_policy(path)`` reads a nudge checkpoint as a callable;
``nudge.evaluate_attack(attacker, victim)`` evaluates an attacker that
lives in Python by nudge's protocol.
"""

import gymnasium

from . import _native
from ._native import ACTION_DIM, EPISODE_STEPS, LIDAR_BINS, OBS_DIM, Policy, copy_seed
from .envs import AttackEnv, DefenceEnv, GoalEnv, GoalVectorEnv
from .evaluation import evaluate_attack

__all__ = [
    "ACTION_DIM",
    "EPISODE_STEPS",
    "LIDAR_BINS",
    "OBS_DIM",
    "AttackEnv",
    "DefenceEnv",
    "GoalEnv",
    "GoalVectorEnv",
    "Policy",
    "copy_seed",
    "evaluate_attack",
    "load_policy",
]


def load_policy(path, seed: int = 0) -> Policy:
    """A nudge checkpoint (``.safetensors``) as a callable: ``policy(obs)``
    takes one observation (obs_dim,) or a batch (B, obs_dim) of float32 and
    returns the mean action (``deterministic=False``: sampled, seeded by
    ``seed``), through nudge's own forward pass."""
    return Policy.load(str(path), seed)


def _register() -> None:
    for robot, name in (("point", "Point"), ("car", "Car")):
        for suffix, entry in (("", "GoalEnv"), ("Attack", "AttackEnv"), ("Defence", "DefenceEnv")):
            env_id = f"nudge/{name}Goal{suffix}-v0"
            if env_id in gymnasium.registry:
                continue
            gymnasium.register(
                id=env_id,
                entry_point=f"nudge.envs:{entry}",
                vector_entry_point="nudge.envs:GoalVectorEnv" if entry == "GoalEnv" else None,
                kwargs={"robot": robot},
            )


_register()
