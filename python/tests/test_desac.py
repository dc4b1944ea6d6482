"""The Python package against the C++ commands it wraps: `desac env`, `desac eval`
and the replay server's Info. Run by ctest (Python.desac) with PYTHONPATH at
build/python, DESAC_BIN the desac binary and DESAC_SOURCE the repository."""

import json
import math
import os
import re
import select
import subprocess
import tempfile
import time
import unittest
import zipfile

import numpy as np

import desac

DESAC_BIN = os.environ.get("DESAC_BIN", "build/bin/desac")
SOURCE = os.environ.get("DESAC_SOURCE", ".")
MODEL = os.path.join(SOURCE, "models", "desac-fast-seed1.pt")
SAC_MODEL = os.path.join(SOURCE, "models", "sac-fast-seed1.pt")


def desac_json(*args):
    out = subprocess.run([DESAC_BIN, *args, "--json"], check=True, capture_output=True, text=True, timeout=120)
    return json.loads(out.stdout)


def first_episodes(env, act, seed):
    """Each environment's first episode (those of `desac env` / `desac eval`):
    returns, lengths, outcome codes, and the per-step observations and actions."""
    obs, _ = env.reset(seed=seed)
    n = env.num_envs
    done = np.zeros(n, dtype=bool)
    returns, lengths, outcomes = np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    visited = []  # (observations, actions) of the environments still in their first episode
    while not done.all():
        actions = act(obs)
        visited.append((obs[~done].copy(), np.asarray(actions).reshape(n)[~done].copy()))
        obs, reward, terminated, truncated, info = env.step(actions)
        live = ~done
        returns[live] += reward[live]
        if info:
            ended = info["_final_observation"] & live
            lengths[ended] = info["episode_length"][ended]
            outcomes[ended] = info["outcome"][ended]
            np.testing.assert_array_equal(info["episode_return"][ended] > -1, True)
            done |= ended
    return returns, lengths, outcomes, visited


def counts(outcomes):
    return {name: int(np.sum(outcomes == code)) for code, name in desac.OUTCOMES.items() if code}


class VecEnvTest(unittest.TestCase):
    def test_the_pendulum_by_name_steps_gymnasiums_equations_and_is_desac_envs(self):
        env = desac.VecEnv("pendulum", num_envs=50, seed=7)
        self.assertEqual((env.single_observation_space.shape, env.single_action_space.shape), ((3,), (1,)))
        obs, _ = env.reset(seed=7)
        rng = np.random.default_rng(0)
        worst = 0.0
        for _ in range(60):  # Pendulum-v1's documented step, here from the observation
            a = rng.uniform(-1, 1, (50, 1)).astype(np.float32)
            th, thdot, u = np.arctan2(obs[:, 1], obs[:, 0]).astype(np.float64), obs[:, 2].astype(np.float64), 2 * a[:, 0]
            cost = ((th + np.pi) % (2 * np.pi) - np.pi) ** 2 + 0.1 * thdot ** 2 + 0.001 * u ** 2
            thdot = np.clip(thdot + (3 * 10 / 2 * np.sin(th) + 3 * u) * 0.05, -8, 8)
            expected = np.stack([np.cos(th + thdot * 0.05), np.sin(th + thdot * 0.05), thdot], 1)
            obs, reward, terminated, truncated, _ = env.step(a)
            worst = max(worst, np.abs(obs - expected).max(), np.abs(reward + cost).max())
            self.assertFalse(terminated.any() or truncated.any())
        self.assertLess(worst, 1e-4)
        # Each copy's first episode (200 steps, then truncated) is `desac env`'s episode of that index.
        env = desac.VecEnv("pendulum", 20, seed=7)
        env.reset(seed=7)
        returns = np.zeros(20)
        for t in range(200):
            _, reward, terminated, truncated, info = env.step(np.full((20, 1), 0.3, np.float32))
            returns += reward
            self.assertEqual(bool(truncated.all()), t == 199)
        np.testing.assert_array_equal(info["episode_length"], 200)
        np.testing.assert_allclose(info["episode_return"], returns, rtol=1e-6)
        expected = desac_json("env", "--env", "pendulum", "--episodes", "20", "--seed", "7", "--policy", "constant",
                              "--action", "0.3")
        self.assertAlmostEqual(returns.mean(), expected["return_mean"], delta=1e-6 * abs(expected["return_mean"]))
        with self.assertRaisesRegex(ValueError, r"unknown environment 'cartpole' \(known: radar, pendulum\)"):
            desac.VecEnv("cartpole", 2)


class RadarVecEnvTest(unittest.TestCase):
    def test_first_episodes_are_desac_envs_episodes(self):
        for action in (0.0, 0.3):
            env = desac.RadarVecEnv(num_envs=300, seed=7)
            returns, lengths, outcomes, _ = first_episodes(env, lambda obs: np.full(300, action, np.float32), 7)
            expected = desac_json("env", "--episodes", "300", "--seed", "7", "--policy", "constant",
                                  "--action", str(action))
            got = counts(outcomes)
            self.assertEqual(got["detected"], expected["detected"], action)
            self.assertAlmostEqual(got["target"] / 300, expected["target_rate"], places=12)
            self.assertAlmostEqual(got["timeout"] / 300, expected["timeout_rate"], places=12)
            self.assertAlmostEqual(lengths.mean(), expected["length_mean"], places=9)
            self.assertAlmostEqual(returns.mean(), expected["return_mean"], delta=1e-9 * expected["return_mean"])
            self.assertAlmostEqual(returns.max(), expected["return_max"], delta=1e-9 * expected["return_max"])

    def test_gymnasium_shapes_spaces_and_final_observations(self):
        env = desac.RadarVecEnv(num_envs=4, seed=3, start_heading=-math.pi / 2)  # due west: 135 steps to x = 0
        self.assertEqual(env.observation_space.shape, (4, 5))
        self.assertEqual(env.single_action_space.shape, (1,))
        self.assertEqual(float(env.single_action_space.low[0]), -1.0)
        # 500 steps of 1/3 nmi from 45 nmi east, and 20 nmi more to the radar: the distance's bound.
        self.assertAlmostEqual(float(env.single_observation_space.high[0]), (45 + 500 / 3 + 20) / 45, places=5)
        obs, info = env.reset()
        self.assertEqual(info, {})
        np.testing.assert_allclose(obs[0], [1.0, 0.0, -1.0, 0.0, 25 / 45], atol=1e-6)
        self.assertTrue(env.observation_space.contains(obs))
        # Straight at -60 degrees, 1/3 nmi a step, with the radar at scale 1e-6 (never detected): x <= 0 after
        # 45 / (sin 60 / 3) = 155.9, so 156 steps (the C++ test StraightFlightLengthMatchesTheGeometry).
        env = desac.RadarVecEnv(num_envs=4, seed=3, start_heading=-math.pi / 3, detection_scale=1e-6)
        env.reset()
        for t in range(155):
            obs, reward, terminated, truncated, info = env.step(np.zeros((4, 1), np.float32))
            self.assertEqual(info, {}, t)
        obs, reward, terminated, truncated, info = env.step(np.zeros(4, np.float32))
        self.assertEqual(terminated.dtype, np.bool_)
        self.assertTrue(terminated.all() and not truncated.any())
        self.assertTrue(info["_final_observation"].all())
        self.assertTrue((info["outcome"] == 1).all())  # target
        self.assertTrue((info["episode_length"] == 156).all())
        self.assertLessEqual(info["final_observation"][2][0], 0.0)  # the final observation is past x = 0
        np.testing.assert_allclose(obs[:, 0], 1.0, atol=1e-6)  # and the returned one is the next episode's start
        self.assertGreater(reward[0], 100.0)

    def test_arrays_are_read_only_views_of_the_environment(self):
        env = desac.RadarVecEnv(num_envs=8, seed=1)
        first, _ = env.reset()
        second = env.step(np.zeros(8, np.float32))[0]
        self.assertTrue(np.shares_memory(first, second))  # the same buffer, stepped in place
        self.assertFalse(second.flags.writeable)
        kept = second.copy()
        env.step(np.ones(8, np.float32))
        self.assertFalse(np.array_equal(kept, second))
        before = env.step(np.zeros(8, np.float32))[0]
        env.reset(seed=9)
        self.assertTrue(np.shares_memory(before, env.step(np.zeros(8, np.float32))[0]))

    def test_bad_actions_are_value_errors_that_name_the_problem(self):
        env = desac.RadarVecEnv(num_envs=3, seed=1)
        env.reset()
        with self.assertRaisesRegex(ValueError, r"actions must have shape \(3,\) or \(3, 1\), got 2 values"):
            env.step(np.zeros(2, np.float32))
        with self.assertRaisesRegex(ValueError, r"actions\[1\] is NaN"):
            env.step(np.array([0.0, np.nan, 0.0], np.float32))
        with self.assertRaisesRegex(ValueError, "num_envs"):
            desac.RadarVecEnv(num_envs=0)
        with self.assertRaisesRegex(ValueError, "detection_scale"):
            desac.RadarVecEnv(num_envs=1, detection_scale=-1.0)

    def test_parameters_from_a_learner_reach_every_environment(self):
        env = desac.RadarVecEnv(num_envs=4, seed=1, start_heading=0.0)
        env.reset()
        env.set_parameters({"detection_scale": 1e30})  # p_d = 1 everywhere
        info = env.step(np.zeros(4, np.float32))[4]
        self.assertTrue((info["outcome"] == 2).all())  # detected
        with self.assertRaisesRegex(ValueError, "wind"):
            env.set_parameters({"wind": 3.0})


class PolicyTest(unittest.TestCase):
    def test_deterministic_flight_is_desac_evals(self):
        policy = desac.Policy.load(MODEL)
        self.assertEqual((policy.algo, policy.critics, policy.has_uncertainty), ("desac", 2, True))
        env = desac.RadarVecEnv(num_envs=64, seed=11)
        returns, lengths, outcomes, visited = first_episodes(env, lambda obs: policy.act(obs), 11)
        expected = desac_json("eval", "--checkpoint", MODEL, "--episodes", "64", "--seed", "11")
        self.assertEqual(counts(outcomes)["detected"], expected["detected"])
        self.assertAlmostEqual(lengths.mean(), expected["length_mean"], places=9)
        self.assertAlmostEqual(returns.mean(), expected["return_mean"], delta=1e-9 * expected["return_mean"])
        self.assertAlmostEqual(returns.min(), expected["return_min"], delta=1e-9 * expected["return_min"])
        # eval's epistemic_mean: u_e(s, pi(s)) averaged over every visited step.
        ue = np.concatenate([policy.uncertainty(o, a)[0] for o, a in visited])
        self.assertAlmostEqual(ue.mean(), expected["epistemic_mean"], delta=1e-5 * expected["epistemic_mean"])

    def test_actions_and_uncertainty_shapes_and_sampling(self):
        policy = desac.Policy.load(MODEL, seed=5)
        obs, _ = desac.RadarVecEnv(num_envs=16, seed=2).reset()
        deterministic = policy.act(obs)
        self.assertEqual(deterministic.shape, (16, 1))
        np.testing.assert_array_equal(deterministic, policy.act(obs))
        sampled = policy.act(obs, deterministic=False)
        self.assertTrue(np.all(np.abs(sampled) <= 1.0))
        self.assertFalse(np.array_equal(sampled, deterministic))
        policy.reseed(5)
        np.testing.assert_array_equal(policy.act(obs, deterministic=False), sampled)
        ue, ua = policy.uncertainty(obs, deterministic)
        self.assertEqual((ue.shape, ua.shape), ((16,), (16,)))
        self.assertTrue(np.all(ue > 0) and np.all(ua > 0))
        with self.assertRaisesRegex(ValueError, r"observations must have shape \(n, 5\)"):
            policy.act(np.zeros((4, 3), np.float32))
        with self.assertRaisesRegex(ValueError, "actions must hold 16 values"):
            policy.uncertainty(obs, deterministic[:3])

    def test_sac_has_no_uncertainty_and_missing_files_say_so(self):
        sac = desac.Policy.load(SAC_MODEL)
        self.assertEqual(sac.algo, "sac")
        self.assertFalse(sac.has_uncertainty)
        obs = np.zeros((1, 5), np.float32)
        with self.assertRaises(RuntimeError):
            sac.uncertainty(obs, sac.act(obs))
        with self.assertRaisesRegex(FileNotFoundError, "no_such.pt"):
            desac.Policy.load("no_such.pt")

    def test_a_checkpoint_with_a_flipped_weight_byte_is_refused_naming_the_file(self):
        # A low bit of one stored weight, its CRC left stale: LibTorch's reader
        # checks no CRC, so only the checkpoint's byte check can refuse it.
        with zipfile.ZipFile(MODEL) as z:
            entry = z.getinfo("checkpoint.pt/data/3")  # a [64, 64] weight, stored
        self.assertEqual((entry.compress_type, entry.file_size), (zipfile.ZIP_STORED, 64 * 64 * 4))
        data = bytearray(open(MODEL, "rb").read())
        start = entry.header_offset + 30 + int.from_bytes(data[entry.header_offset + 26:entry.header_offset + 28],
                                                          "little") + \
            int.from_bytes(data[entry.header_offset + 28:entry.header_offset + 30], "little")
        data[start + 101] ^= 0x01
        with tempfile.TemporaryDirectory() as d:
            flipped = os.path.join(d, "flipped.pt")
            open(flipped, "wb").write(data)
            with self.assertRaisesRegex(ValueError, re.escape(flipped) + ".*CRC-32"):
                desac.Policy.load(flipped)


class StatusTest(unittest.TestCase):
    def test_replay_info_of_a_running_replay_and_unreachable_servers(self):
        replay = subprocess.Popen([DESAC_BIN, "replay", "--listen", "127.0.0.1:0"], stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT)
        try:
            deadline, log, port = time.monotonic() + 60, b"", None
            while port is None and time.monotonic() < deadline:
                if select.select([replay.stdout], [], [], deadline - time.monotonic())[0]:
                    chunk = os.read(replay.stdout.fileno(), 4096)
                    if not chunk:
                        break
                    log += chunk
                    match = re.search(rb"listening on 127\.0\.0\.1:(\d+)", log)
                    port = match and int(match.group(1))
            self.assertIsNotNone(port, f"desac replay did not say where it listens: {log!r}")
            info = desac.replay_info(f"127.0.0.1:{port}")
            self.assertEqual(info["size"], 0)
            self.assertEqual(info["inserted"], 0)
            self.assertEqual(info["capacity"], 150000)  # the fast preset's buffer, as its log line says
            self.assertIn(b"capacity 150000", log)
        finally:
            replay.terminate()
            self.assertEqual(replay.wait(timeout=60), 0)
            replay.stdout.close()
        with self.assertRaisesRegex(ConnectionError, f"127.0.0.1:{port}"):
            desac.replay_info(f"127.0.0.1:{port}", timeout=0.5)
        with self.assertRaisesRegex(ConnectionError, f"127.0.0.1:{port}"):
            desac.status(f"127.0.0.1:{port}", timeout=0.5)


if __name__ == "__main__":
    unittest.main()
