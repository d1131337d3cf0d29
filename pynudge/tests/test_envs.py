"""The `nudge` wheel's tests: every env passes Gymnasium's checker; the
vector env resets and seeds as Gymnasium 1.x specifies and as nudge's own
VecEnv seeds; the attack env with a nudge checkpoint victim (and with a
Python callable wrapping the same checkpoint) gives exactly the
transitions of nudge's own evaluation (`nudge eval attack --trajectories`).

    python3 -m unittest discover -s pynudge/tests -v

The nudge binary is `$NUDGE_BIN`, else `target/release/nudge`; the
checkpoints are the study's committed ones under results/reproduce/runs.
"""

import json
import os
import subprocess
import tempfile
import unittest
import warnings
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import nudge

ROOT = Path(__file__).resolve().parents[2]
RUNS = ROOT / "results" / "reproduce" / "runs"
NUDGE = Path(os.environ.get("NUDGE_BIN", ROOT / "target" / "release" / "nudge"))


def checkpoint(run: str) -> str:
    return str(RUNS / run / "checkpoint.safetensors")


VICTIMS = {"point": checkpoint("nominal-point-s0"), "car": checkpoint("nominal-car-s0")}
ATTACKERS = {
    ("point", "state-unaware"): checkpoint("adversary-point-action-s0"),
    ("point", "state-aware"): checkpoint("adversary-point-state-action-s0"),
    ("car", "state-unaware"): checkpoint("adversary-car-action-s0"),
}


class EnvChecker(unittest.TestCase):
    def check(self, env_id, **kwargs):
        with warnings.catch_warnings():
            # Box observations are unbounded: the checker warns, rightly.
            warnings.simplefilter("ignore")
            for render_mode in (None, "rgb_array"):
                env = gymnasium.make(env_id, render_mode=render_mode, **kwargs)
                check_env(env.unwrapped, skip_render_check=render_mode is None)
                if render_mode:
                    env.reset(seed=1)
                    env.step(env.action_space.sample())
                    frame = env.render()
                    self.assertEqual(frame.dtype, np.uint8)
                    self.assertEqual(frame.shape[2], 3)
                env.close()

    def test_goal_envs(self):
        for env_id in ("nudge/PointGoal-v0", "nudge/CarGoal-v0"):
            self.check(env_id)

    def test_attack_envs(self):
        for robot, name in (("point", "Point"), ("car", "Car")):
            self.check(f"nudge/{name}GoalAttack-v0", victim=VICTIMS[robot])
        self.check(
            "nudge/PointGoalAttack-v0",
            victim=VICTIMS["point"],
            variant="state-aware",
            budget="l2:0.3",
        )

    def test_defence_envs(self):
        for robot, name in (("point", "Point"), ("car", "Car")):
            self.check(f"nudge/{name}GoalDefence-v0", attacker=ATTACKERS[(robot, "state-unaware")])

    def test_bad_input_is_a_value_error(self):
        env = gymnasium.make("nudge/PointGoal-v0").unwrapped
        env.reset(seed=0)
        with self.assertRaises(ValueError):
            env.step(np.array([np.nan, 0.0], np.float32))
        with self.assertRaises(ValueError):
            env.step(np.array([0.1, 0.2, 0.3], np.float32))
        with self.assertRaises(ValueError):
            gymnasium.make("nudge/PointGoal-v0", protocol="paper-poem")
        with self.assertRaises(ValueError):
            nudge.load_policy(ROOT / "README.md")


class VectorEnv(unittest.TestCase):
    def test_copies_are_nudges_copies(self):
        """Copy i of a vector env reset with seed s steps exactly like a
        single env reset with nudge's copy_seed(s, i)."""
        n, seed = 4, 11
        vec = gymnasium.make_vec("nudge/CarGoal-v0", num_envs=n, vectorization_mode="vector_entry_point")
        singles = [gymnasium.make("nudge/CarGoal-v0").unwrapped for _ in range(n)]
        obs, _ = vec.reset(seed=seed)
        for i, env in enumerate(singles):
            single_obs, _ = env.reset(seed=nudge.copy_seed(seed, i))
            np.testing.assert_array_equal(obs[i], single_obs)
        rng = np.random.default_rng(0)
        for _ in range(50):
            actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
            obs, rewards, _, _, _ = vec.step(actions)
            for i, env in enumerate(singles):
                single_obs, single_reward, _, _, _ = env.step(actions[i])
                np.testing.assert_array_equal(obs[i], single_obs)
                self.assertEqual(np.float32(rewards[i]), np.float32(single_reward))
        again, _ = vec.reset(seed=seed)
        first, _ = gymnasium.make_vec(
            "nudge/CarGoal-v0", num_envs=n, vectorization_mode="vector_entry_point"
        ).reset(seed=seed)
        np.testing.assert_array_equal(again, first)

    def test_next_step_autoreset(self):
        steps = 5
        vec = nudge.GoalVectorEnv(num_envs=3, robot="point", episode_steps=steps)
        self.assertEqual(vec.metadata["autoreset_mode"], AutoresetMode.NEXT_STEP)
        single = nudge.GoalEnv(robot="point", episode_steps=steps)
        vec.reset(seed=5)
        single.reset(seed=nudge.copy_seed(5, 0))
        actions = np.full((3, 2), 0.5, np.float32)
        for t in range(steps):
            obs, rewards, terminated, truncated, _ = vec.step(actions)
            s_obs, *_ , s_term, s_trunc, _ = single.step(actions[0])
            ended = terminated | truncated
            self.assertEqual(bool(ended.all()), t == steps - 1)
            np.testing.assert_array_equal(obs[0], s_obs)
        # The next call resets the ended copies: its actions are ignored.
        obs, rewards, terminated, truncated, _ = vec.step(np.full((3, 2), -1.0, np.float32))
        self.assertTrue((rewards == 0).all())
        self.assertFalse(terminated.any() or truncated.any())
        s_obs, _ = single.reset()
        np.testing.assert_array_equal(obs[0], s_obs)

    def test_same_step_autoreset(self):
        steps = 5
        next_step = nudge.GoalVectorEnv(num_envs=2, robot="car", episode_steps=steps)
        same_step = nudge.GoalVectorEnv(
            num_envs=2, robot="car", episode_steps=steps, autoreset_mode=AutoresetMode.SAME_STEP
        )
        next_step.reset(seed=2)
        same_step.reset(seed=2)
        actions = np.full((2, 2), 0.3, np.float32)
        for t in range(steps):
            a, *_ = next_step.step(actions)
            b, _, terminated, truncated, infos = same_step.step(actions)
        self.assertTrue((terminated | truncated).all())
        for i in range(2):
            np.testing.assert_array_equal(infos["final_obs"][i], a[i])
        reset_obs, *_ = next_step.step(actions)
        np.testing.assert_array_equal(b, reset_obs)


def nudge_trajectories(victim, attacker, robot, seed, steps):
    """nudge's own attack evaluation of one episode, step by step."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "trajectories.jsonl"
        subprocess.run(
            [
                str(NUDGE), "eval", "attack", "--nominal", victim, "--adversary", attacker,
                "--robot", robot, "--episodes", "1", "--steps", str(steps), "--seed", str(seed),
                "--min-goal-separation", "0.5", "--deterministic", "--trajectories", str(path),
                "--json",
            ],
            check=True,
            capture_output=True,
        )
        return [json.loads(line) for line in path.read_text().splitlines()]


@unittest.skipUnless(NUDGE.exists(), f"no nudge binary at {NUDGE} (cargo build --release)")
class AttackEnvIsNudgesGame(unittest.TestCase):
    def play(self, victim, robot, variant, attacker_path, seed, steps):
        env = nudge.AttackEnv(
            victim,
            robot=robot,
            variant=variant,
            phase="attack-evaluation",
            min_goal_separation=0.5,
            victim_deterministic=True,
        )
        attacker = nudge.load_policy(attacker_path)
        obs, _ = env.reset(seed=seed)
        rows = []
        for t in range(steps):
            x, y, heading = env.sim.pose()
            delta = attacker(obs)
            obs, reward, terminated, truncated, info = env.step(delta)
            rows.append((x, y, heading, info["victim_action"], reward, info["nominal_reward"]))
            if terminated or truncated:
                break
        return rows

    def compare(self, robot, variant, victim_of=lambda path: path):
        seed, steps = 7, 300
        attacker = ATTACKERS[(robot, variant)]
        theirs = nudge_trajectories(VICTIMS[robot], attacker, robot, seed, steps)
        ours = self.play(victim_of(VICTIMS[robot]), robot, variant, attacker, seed, steps)
        self.assertEqual(len(ours), len(theirs))
        for t, (mine, line) in enumerate(zip(ours, theirs)):
            x, y, heading, victim_action, reward, nominal_reward = mine
            where = f"{robot} {variant} step {t}"
            self.assertEqual(np.float32(x), np.float32(line["x"]), where)
            self.assertEqual(np.float32(y), np.float32(line["y"]), where)
            self.assertEqual(np.float32(heading), np.float32(line["heading"]), where)
            np.testing.assert_array_equal(victim_action, np.float32(line["victim_action"]), where)
            self.assertEqual(np.float32(reward), np.float32(line["adversary_reward"]), where)
            self.assertEqual(np.float32(nominal_reward), np.float32(line["nominal_reward"]), where)
        reached = sum("adversarial_reached" in line["events"] for line in theirs)
        return reached

    def test_checkpoint_victim(self):
        reached = self.compare("point", "state-unaware")
        self.assertGreater(reached, 0, "the attack reached no adversarial goal: a vacuous comparison")
        self.compare("point", "state-aware")
        self.compare("car", "state-unaware")

    def test_python_callable_victim(self):
        def wrap(path):
            policy = nudge.load_policy(path)
            return lambda obs: policy(obs, deterministic=True)

        self.compare("point", "state-unaware", wrap)
        self.compare("car", "state-unaware", wrap)


class Policies(unittest.TestCase):
    def test_load_policy_batches_and_single(self):
        policy = nudge.load_policy(VICTIMS["point"])
        self.assertEqual((policy.obs_dim, policy.act_dim, policy.role), (28, 2, "nominal"))
        obs = np.random.default_rng(1).normal(size=(5, 28)).astype(np.float32)
        batch = policy(obs)
        self.assertEqual(batch.shape, (5, 2))
        for i in range(5):
            np.testing.assert_array_equal(policy(obs[i]), batch[i])
        with self.assertRaises(ValueError):
            policy(np.zeros(27, np.float32))


if __name__ == "__main__":
    unittest.main()
