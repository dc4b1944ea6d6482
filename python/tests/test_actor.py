"""desac.Actor against a real `desac replay` and `desac learner`: an environment
the service has never seen (this file's own NumPy Pendulum-v1) trains
through it, an actor of another shape is refused, and an environment that
raises ends the actor with its message and loses nothing acknowledged."""

import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import time
import unittest

import numpy as np

import desac

DESAC_BIN = os.environ.get("DESAC_BIN", "build/bin/desac")


class NumpyPendulum:
    """Gymnasium's Pendulum-v1 (its documented equations), num_envs at a time,
    with same-step autoreset; actions are torques in [-2, 2]."""

    def __init__(self, num_envs, seed=0, fail_at_step=None):
        self.num_envs = num_envs
        self.single_observation_space = desac.Box(-8.0, 8.0, (3,))
        self.single_action_space = desac.Box(-2.0, 2.0, (1,))
        self._fail_at_step, self._steps = fail_at_step, 0
        self.reset(seed)

    def _obs(self):
        return np.stack([np.cos(self.th), np.sin(self.th), self.thdot], axis=1).astype(np.float32)

    def _start(self, rows):
        self.th[rows] = self._rng.uniform(-np.pi, np.pi, rows.sum())
        self.thdot[rows] = self._rng.uniform(-1, 1, rows.sum())
        self.t[rows] = 0

    def reset(self, seed=None, options=None):
        self._rng = np.random.default_rng(seed)
        self.th, self.thdot, self.t = np.zeros(self.num_envs), np.zeros(self.num_envs), np.zeros(self.num_envs, int)
        self._start(np.ones(self.num_envs, bool))
        return self._obs(), {}

    def step(self, actions):
        self._steps += 1
        if self._steps == self._fail_at_step:
            raise ValueError("the simulator lost its state")
        u = np.clip(np.asarray(actions, np.float64).reshape(self.num_envs), -2, 2)
        normalized = (self.th + np.pi) % (2 * np.pi) - np.pi
        cost = normalized ** 2 + 0.1 * self.thdot ** 2 + 0.001 * u ** 2
        self.thdot = np.clip(self.thdot + (3 * 10 / 2 * np.sin(self.th) + 3 * u) * 0.05, -8, 8)
        self.th = self.th + self.thdot * 0.05
        self.t += 1
        truncated = self.t >= 200
        info = {}
        if truncated.any():
            final = np.empty(self.num_envs, dtype=object)
            obs = self._obs()
            for i in np.flatnonzero(truncated):
                final[i] = obs[i]
            info = {"final_observation": final, "_final_observation": truncated}
            self._start(truncated)
        return self._obs(), (-cost).astype(np.float32), np.zeros(self.num_envs, bool), truncated, info


class Service:
    """`desac replay` and `desac learner` for the pendulum (or env_flags') on free loopback ports."""

    def __init__(self, directory, learner_flags, env_flags=("--env", "pendulum")):
        self.dir = directory
        self.replay = self._start("replay", ["replay", *env_flags, "--listen", "127.0.0.1:0"])
        self.replay_address = self._address("replay", self.replay)
        self.learner = self._start("learner", ["learner", *env_flags, "--listen", "127.0.0.1:0",
                                               "--replay", self.replay_address, "--out", directory + "/run",
                                               *learner_flags])
        self.learner_address = self._address("learner", self.learner)

    def _start(self, name, args):
        return subprocess.Popen([DESAC_BIN, *args], stdout=open(f"{self.dir}/{name}.log", "w"),
                                stderr=subprocess.STDOUT)

    def _address(self, name, process, timeout=60):
        """The address `process` prints once it listens; an error as soon as it exits without."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            exited = process.poll() is not None
            with open(f"{self.dir}/{name}.log") as log:
                m = re.search(r"listening on (127\.0\.0\.1:\d+)", log.read())
            if m:
                return m.group(1)
            if exited:
                break
            time.sleep(0.05)
        self.stop()
        with open(f"{self.dir}/{name}.log") as log:
            raise AssertionError(f"{name} did not start: " + log.read())

    def stop(self):
        for p in (getattr(self, "learner", None), self.replay):
            if p is None:
                continue
            if p.poll() is None:
                p.terminate()
            p.wait(timeout=30)


class ActorTest(unittest.TestCase):
    def setUp(self):
        self._tmp = tempfile.TemporaryDirectory()
        self.dir = self._tmp.name

    def tearDown(self):
        self._tmp.cleanup()

    def test_a_numpy_pendulum_trains_through_the_service_as_the_built_in_one(self):
        # SAC at 6,000 updates of the pendulum preset; the learner's final
        # evaluation flies the built-in C++ pendulum, so the policy learnt from
        # the NumPy one must hold there: above -300 (the repo's pendulum runs:
        # -139 to -225 at 5,000 updates), where random torques get -1,200.
        service = Service(self.dir, ["--algo", "sac", "--updates", "6000", "--eval-every", "0"])
        try:
            actor = desac.Actor(NumpyPendulum(16, seed=3), replay=service.replay_address,
                                learner=service.learner_address, seed=3)
            actor.run()
            self.assertEqual(service.learner.wait(timeout=120), 0)
            report = json.load(open(self.dir + "/run/eval.json"))
            counters = actor.counters
        finally:
            service.stop()
        self.assertEqual(report["env"], "pendulum")
        self.assertGreater(report["return_mean"], -300, report)
        self.assertGreaterEqual(counters["env_steps"], 6000)
        self.assertGreaterEqual(counters["policy_version"], 1)

    def test_an_environment_from_a_spec_file_trains_and_its_actors_fly_the_evaluations(self):
        # No C++ twin: replay and learner know it from its spec file alone, the
        # learner asks the actor for every evaluation (20 episodes at 2,000,
        # 4,000 and 6,000 updates; 100 at the end) and picks best.pt from them;
        # the final return above -300, as the built-in pendulum's (measured -158).
        spec = {"name": "numpy-pendulum", "observation_size": 3, "action_size": 1, "max_abs_observation": 8,
                "time_limit": 200, "min_reward": -16.3, "max_reward": 0}
        json.dump(spec, open(self.dir + "/spec.json", "w"))
        json.dump({"learner": {"actor_lr": 1e-3, "critic_lr": 1e-3, "alpha_lr": 1e-3}},
                  open(self.dir + "/rates.json", "w"))  # the pendulum preset's rates, over sb3's
        service = Service(self.dir, ["--algo", "sac", "--updates", "6000", "--eval-every", "2000",
                                     "--config", self.dir + "/rates.json"],
                          env_flags=("--env-spec", self.dir + "/spec.json"))
        try:
            actor = desac.Actor(NumpyPendulum(16, seed=3), replay=service.replay_address,
                                learner=service.learner_address, seed=3)
            actor.run()
            self.assertEqual(service.learner.wait(timeout=180), 0)
            counters = actor.counters
            inserted = desac.replay_info(service.replay_address)["inserted"]
        finally:
            service.stop()
        run = self.dir + "/run"
        config = json.load(open(run + "/config.json"))
        self.assertEqual((config["preset"], config["env"], config["env_spec"]), ("sb3", "numpy-pendulum", spec))
        evals = [r for r in map(json.loads, open(run + "/metrics.jsonl")) if r.get("kind") == "eval"]
        self.assertEqual([(r["update"], r["episodes"]) for r in evals], [(2000, 20), (4000, 20), (6000, 20)])
        self.assertEqual(sum(r["best"] for r in evals), len({r["update"] for r in evals if r["best"]}))
        self.assertTrue(os.path.exists(run + "/best.pt"))
        report = json.load(open(run + "/eval.json"))
        self.assertEqual((report["env"], report["episodes"]), ("numpy-pendulum", 100))
        self.assertGreater(report["return_mean"], -300, report)
        self.assertIn("periodic_eval", report["best"])
        log = open(self.dir + "/learner.log").read()
        self.assertEqual(log.count("evaluation episodes"), 4, log)
        self.assertEqual(log.count("evaluation answered by actor 0"), 4, log)
        # Evaluation steps (4 x at least 200 steps of 16 environments) never reach the replay.
        self.assertLessEqual(inserted, counters["env_steps"])
        self.assertGreaterEqual(inserted, 6000)

    def test_a_learner_whose_actors_do_not_answer_an_evaluation_goes_on_without_it(self):
        class RefusesEvaluations(NumpyPendulum):
            def reset(self, seed=None, options=None):
                if seed is not None and seed >= 2_000_000:  # the learner's periodic evaluation seeds
                    raise ValueError("no evaluations here")
                return super().reset(seed, options)

        spec = {"name": "numpy-pendulum", "observation_size": 3, "action_size": 1, "max_abs_observation": 8,
                "time_limit": 200}
        json.dump(spec, open(self.dir + "/spec.json", "w"))
        json.dump({"eval_wait_seconds": 1}, open(self.dir + "/wait.json", "w"))
        service = Service(self.dir, ["--algo", "sac", "--updates", "100000", "--eval-every", "300",
                                     "--config", self.dir + "/wait.json"],
                          env_flags=("--env-spec", self.dir + "/spec.json"))
        try:
            actor = desac.Actor(RefusesEvaluations(8, seed=3), replay=service.replay_address,
                                learner=service.learner_address)
            with self.assertRaisesRegex(RuntimeError, "the environment's reset raised ValueError: no evaluations"):
                actor.run()
            deadline, log = time.monotonic() + 60, ""
            while "training goes on without it" not in log and time.monotonic() < deadline:
                time.sleep(0.1)
                log = open(self.dir + "/learner.log").read()
            self.assertIsNone(service.learner.poll())  # still up, waiting for batches
        finally:
            service.stop()
        self.assertIn("update 300: no actor answered the evaluation of update 300 within 1 s; training goes on "
                      "without it", log)
        self.assertFalse([r for r in map(json.loads, open(self.dir + "/run/metrics.jsonl")) if r.get("kind") == "eval"])

    @staticmethod
    def _docs_example(name):
        """The text of the docs/ENVIRONMENTS.md example `name`."""
        with open(os.path.join(os.environ.get("DESAC_SOURCE", "."), "docs/ENVIRONMENTS.md")) as f:
            return re.search(rf"<!-- example: {name} -->\n```python\n(.*?)```", f.read(), re.S).group(1)

    def _run_docs_example(self, name, **env_vars):
        """The docs/ENVIRONMENTS.md example `name` as written, on free ports; its stdout.

        The example listens where REPLAY and LEARNER say, as a user's would, so
        its ports are picked here; one taken by another process between the
        pick and the bind ("cannot listen on") is picked again, up to 3 times."""
        with open(self.dir + "/example.py", "w") as f:
            f.write(self._docs_example(name))
        for _ in range(3):
            ports = []
            for _ in range(2):
                with socket.socket() as s:
                    s.bind(("127.0.0.1", 0))
                    ports.append(s.getsockname()[1])
            env = dict(os.environ, REPLAY=f"127.0.0.1:{ports[0]}", LEARNER=f"127.0.0.1:{ports[1]}", **env_vars,
                       PATH=os.path.dirname(os.path.abspath(DESAC_BIN)) + os.pathsep + os.environ["PATH"])
            # The cap is for a hung run only: the examples take 15-70 s, the whole file's limit is 600 s.
            out = subprocess.run([sys.executable, "example.py"], cwd=self.dir, env=env, capture_output=True,
                                 text=True, timeout=500)
            if out.returncode == 0 or "cannot listen on" not in out.stderr:
                break
        self.assertEqual(out.returncode, 0, out.stderr[-3000:])
        return out.stdout

    def test_the_example_of_docs_environments_md_runs_as_written(self):
        # The point mass learns to hold the origin: above -60, where a mass
        # left at its start (E x^2 = 4/3) costs about -133.
        stdout = self._run_docs_example("point-mass")
        mean = float(re.search(r"^mean return (\S+)$", stdout, re.M).group(1))
        self.assertGreater(mean, -60, stdout)
        self.assertEqual(json.load(open(self.dir + "/runs/point-mass/eval.json"))["episodes"], 100)

    def test_the_two_action_examples_baselines_are_those_docs_environments_md_quotes(self):
        # The example's own Reach class (its text up to the spec), 1,000 copies
        # seeded 5, one episode each: random forces (uniform, seeded 0) and no
        # force, far below the trained bounds of the next test (-40, 70 steps).
        example = self._docs_example("reach")
        scope = {}
        exec(example[:example.index("spec = {")], scope)

        def fly(actions_of):
            env, n = scope["Reach"](1000, seed=5), 1000
            returns, lengths, ended = np.zeros(n), np.zeros(n), np.zeros(n, bool)
            for t in range(1, 101):
                _, reward, terminated, truncated, _ = env.step(actions_of(n))
                returns += np.where(ended, 0, reward)
                now = (terminated | truncated) & ~ended
                lengths[now], ended = t, ended | now
            self.assertTrue(ended.all())
            return returns.mean(), lengths.mean(), (lengths < 100).mean()

        rng = np.random.default_rng(0)
        random_return, random_length, random_reached = fly(lambda n: rng.uniform(-1, 1, (n, 2)))
        still_return, _, still_reached = fly(lambda n: np.zeros((n, 2)))
        self.assertAlmostEqual(random_return, -188.5, delta=0.5)
        self.assertAlmostEqual(random_length, 94.9, delta=0.05)
        self.assertAlmostEqual(random_reached, 0.067, delta=0.0005)
        self.assertAlmostEqual(still_return, -103.8, delta=0.5)
        self.assertAlmostEqual(still_reached, 0.006, delta=0.0005)

    def test_the_two_action_example_trains_with_sac_and_desac_and_its_policies_act_in_two(self):
        # Measured at 3,000 updates (docs/ENVIRONMENTS.md), three runs each:
        # SAC -11.0 to -1.4 (mean lengths 49 to 26), DESAC -4.9 to -0.5 (33 to
        # 23); random forces -188 (length 95), no force -104. Both bounds fail
        # for a policy that does not reach its goal.
        for algo in ("sac", "desac"):
            with self.subTest(algo=algo):
                stdout = self._run_docs_example("reach", ALGO=algo)
                m = re.search(r"^mean return (\S+) mean length (\S+)$", stdout, re.M)
                self.assertGreater(float(m.group(1)), -40, stdout)
                self.assertLess(float(m.group(2)), 70, stdout)
                policy = desac.Policy.load(f"{self.dir}/runs/reach-{algo}/checkpoint.pt")
                obs = np.random.default_rng(0).uniform(-1, 1, (5, 6)).astype(np.float32)
                actions = policy.act(obs)
                self.assertEqual(actions.shape, (5, 2))
                self.assertTrue(np.all(np.abs(actions) <= 1))
                self.assertEqual(policy.act(obs[0]).shape, (1, 2))
                self.assertEqual(policy.has_uncertainty, algo == "desac")
                if algo == "desac":
                    ue, ua = policy.uncertainty(obs, actions)
                    self.assertEqual((ue.shape, ua.shape), ((5,), (5,)))
                    with self.assertRaisesRegex(ValueError, "actions must hold 10 values"):
                        policy.uncertainty(obs, actions[:, :1])

    def test_every_shape_of_the_matrix_loads_in_python_and_acts_in_its_sizes(self):
        # The shapes of tests/shapes_test.cc and an observation of 256: a
        # learner stopped before its first update still writes its checkpoint,
        # whose policy must take (n, observation) and give (n, action) in [-1, 1].
        rng = np.random.default_rng(4)
        for obs_size, action_size in ((1, 1), (3, 1), (6, 2), (11, 3), (17, 6), (64, 16), (256, 16)):
            for algo in ("sac", "desac"):
                with self.subTest(observation=obs_size, action=action_size, algo=algo):
                    directory = f"{self.dir}/{algo}-{obs_size}x{action_size}"
                    os.mkdir(directory)
                    with open(directory + "/spec.json", "w") as f:
                        json.dump({"name": "shape", "observation_size": obs_size, "action_size": action_size,
                                   "time_limit": 100, "max_abs_observation": 10}, f)
                    Service(directory, ["--algo", algo], env_flags=("--env-spec", directory + "/spec.json")).stop()
                    policy = desac.Policy.load(directory + "/run/checkpoint.pt")
                    obs = rng.uniform(-1, 1, (7, obs_size)).astype(np.float32)
                    actions = policy.act(obs)
                    self.assertEqual(actions.shape, (7, action_size))
                    self.assertTrue(np.all(np.abs(actions) <= 1))
                    self.assertEqual(policy.act(obs, deterministic=False).shape, (7, action_size))
                    self.assertEqual(policy.has_uncertainty, algo == "desac")
                    if algo == "desac":
                        ue, ua = policy.uncertainty(obs, actions)
                        self.assertEqual((ue.shape, ua.shape), ((7,), (7,)))
                    with self.assertRaisesRegex(ValueError, rf"observations must have shape \(n, {obs_size}\)"):
                        policy.act(np.zeros((2, obs_size + 1), np.float32))

    def test_a_reward_beyond_the_specs_bound_is_refused_on_the_first_chunk_naming_the_field(self):
        class RewardOfFive(NumpyPendulum):
            def step(self, actions):
                obs, reward, terminated, truncated, info = super().step(actions)
                return obs, np.full_like(reward, 5.0), terminated, truncated, info

        spec = {"name": "numpy-pendulum", "observation_size": 3, "action_size": 1, "max_abs_observation": 8,
                "time_limit": 200, "min_reward": -16.3, "max_reward": 0}
        json.dump(spec, open(self.dir + "/spec.json", "w"))
        service = Service(self.dir, ["--algo", "sac"], env_flags=("--env-spec", self.dir + "/spec.json"))
        try:
            actor = desac.Actor(RewardOfFive(8), replay=service.replay_address, learner=service.learner_address,
                                chunk=64)
            with self.assertRaisesRegex(ValueError, r"chunk 0 refused, nothing of it inserted: transition 0: "
                                                    r"reward 5 is outside what the environment can give, "
                                                    r"\[-16.3, 0\] \(min_reward, max_reward\)"):
                actor.run()
            counters, inserted = actor.counters, desac.replay_info(service.replay_address)["inserted"]
        finally:
            service.stop()
        # The first chunk of 64 (8 steps of 8 copies) is refused whole: nothing acknowledged, nothing kept.
        self.assertEqual((counters["transitions_sent"], inserted), (0, 0))

    def test_an_environment_of_another_shape_is_refused_in_one_line(self):
        service = Service(self.dir, ["--algo", "sac", "--updates", "100000"])
        try:
            radar = desac.RadarVecEnv(num_envs=4, seed=1)  # 5 observations, not the pendulum learner's 3
            with self.assertRaisesRegex(ValueError, r"environment shapes differ: 'python' has observations of 5 "
                                                    r"and actions of 1, 'the networks' 3 and 1"):
                desac.Actor(radar, replay=service.replay_address, learner=service.learner_address).run()
        finally:
            service.stop()

    def test_an_environment_that_raises_ends_the_actor_and_keeps_what_was_acknowledged(self):
        service = Service(self.dir, ["--algo", "sac", "--updates", "100000"])
        try:
            actor = desac.Actor(NumpyPendulum(8, fail_at_step=400), replay=service.replay_address,
                                learner=service.learner_address, chunk=64)
            with self.assertRaisesRegex(RuntimeError,
                                        "the environment's step raised ValueError: the simulator lost its state"):
                actor.run()
            sent = actor.counters["transitions_sent"]
            inserted = desac.replay_info(service.replay_address)["inserted"]
        finally:
            service.stop()
        self.assertGreater(sent, 0)
        self.assertGreaterEqual(inserted, sent)  # every acknowledged transition is in the replay

    def test_python_m_desac_actor_takes_the_actors_flags(self):
        out = subprocess.run([sys.executable, "-m", "desac.actor", "--make", "no_such_module:make"],
                             capture_output=True, text=True, timeout=60)
        self.assertEqual(out.returncode, 1)
        self.assertEqual(out.stderr.count("\n"), 1, out.stderr)
        self.assertIn("desac actor 0: error: No module named 'no_such_module'", out.stderr)
        self.assertEqual(subprocess.run([sys.executable, "-m", "desac.actor"], capture_output=True).returncode, 2)


if __name__ == "__main__":
    unittest.main()
