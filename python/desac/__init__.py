"""DESAC from Python: the radar environment, trained policies, actors for
environments you bring, and status clients.

    import desac
    env = desac.RadarVecEnv(num_envs=1024, seed=1)   # or desac.VecEnv("pendulum", 16, seed=1)
    obs, info = env.reset()
    obs, reward, terminated, truncated, info = env.step(actions)
    policy = desac.Policy.load("models/desac-fast-seed1.pt")
    actions = policy.act(obs)
    u_e, u_a = policy.uncertainty(obs, actions)
    desac.status("127.0.0.1:50052")
    desac.Actor(my_vector_env, replay="127.0.0.1:50051", learner="127.0.0.1:50052").run()

The environment is the project's C++ kernel (docs/ENV.md), stepped in place:
the arrays `reset` and `step` return are read-only views of its buffers, valid
until the next call (copy what you keep).
"""

import json
import threading

import numpy as np

from . import _core

__all__ = ["Actor", "Box", "Policy", "RadarVecEnv", "VecEnv", "OUTCOMES", "status", "replay_info"]

# Codes of info["outcome"]: how each environment's last step ended.
OUTCOMES = {0: "running", 1: "target", 2: "detected", 3: "timeout", 4: "terminated"}


class Box:
    """A box of float32 values (gymnasium.spaces.Box's fields, without gymnasium)."""

    def __init__(self, low, high, shape):
        self.shape = tuple(shape)
        self.dtype = np.dtype(np.float32)
        self.low = np.full(self.shape, low, dtype=np.float32)
        self.high = np.full(self.shape, high, dtype=np.float32)

    def contains(self, x):
        x = np.asarray(x)
        return x.shape == self.shape and bool(np.all(x >= self.low) and np.all(x <= self.high))

    def __repr__(self):
        return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, float32)"


def _box(low, high, shape):
    try:
        import gymnasium

        return gymnasium.spaces.Box(low, high, shape, np.float32)
    except ImportError:
        return Box(low, high, shape)


class RadarVecEnv:
    """num_envs radar environments stepped together, with Gymnasium's vector API.

    Environment i is seeded (seed, 0, i) as in `desac env` and `desac eval`, so
    its first episode is their episode i. An environment whose episode ends is
    reset in the same step ("same-step" autoreset, as Gymnasium 0.29's vector
    envs): `step` returns its new first observation, and info holds
    final_observation / _final_observation (Gymnasium's keys) and, for every
    environment, episode_return, episode_length and outcome (OUTCOMES), valid
    where _final_observation is True.
    """

    metadata = {"autoreset_mode": "same-step"}

    def __init__(self, num_envs, seed=0, detection_scale=9.0, start_x=45.0, start_y=0.0, start_heading=None,
                 time_limit=500):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self._core = _core.RadarVecEnvCore(num_envs, seed, detection_scale, start_x, start_y, start_heading,
                                           time_limit)
        self.num_envs = num_envs
        bound = self._core.max_abs_observation
        self.single_observation_space = _box(-bound, bound, (5,))
        self.single_action_space = _box(-1.0, 1.0, (1,))
        self.observation_space = _box(-bound, bound, (num_envs, 5))
        self.action_space = _box(-1.0, 1.0, (num_envs, 1))
        # The environment's buffers never move, so these views are made once.
        core = self._core
        self._views = (core.observations, core.rewards, core.terminated.view(np.bool_),
                       core.truncated.view(np.bool_))
        self._outcome, self._final = core.outcomes, (core.final_observations, core.final_returns, core.final_lengths)

    def reset(self, seed=None, options=None):
        """Restarts every environment (with seed: as a new env of that seed would)."""
        if options:
            raise ValueError(f"RadarVecEnv.reset takes no options, got {options!r}")
        if seed is not None:
            self._core.reseed(seed)
        else:
            self._core.reset()
        return self._views[0], {}

    def step(self, actions):
        """actions: (num_envs,) or (num_envs, 1) in [-1, 1] (clipped)."""
        self._core.step(actions)
        info = {}
        if self._core.episodes_ended:
            ended = self._outcome != 0
            rows, returns, lengths = self._final
            final = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(ended):
                final[i] = rows[i]
            info = {
                "final_observation": final,
                "_final_observation": ended,
                "episode_return": returns,
                "episode_length": lengths,
                "outcome": self._outcome,
            }
        return (*self._views, info)

    def set_parameters(self, parameters):
        """From the next step: {"detection_scale": sigma2} (what a learner's curriculum sends)."""
        self._core.set_parameters(parameters)

    def close(self):
        pass


class VecEnv:
    """num_envs copies of a built-in environment by name ("pendulum", "radar"
    with its default options), with Gymnasium's vector API and same-step
    autoreset as RadarVecEnv (whose radar options and fixed buffers it lacks).

    Copy i is seeded as `desac env --env NAME` seeds its episode i. Actions
    are (num_envs, action_size) in [-1, 1] (clipped), mapped by the
    environment (the pendulum: torque = 2 x action). The arrays returned are
    read-only views, valid until the next call.
    """

    metadata = {"autoreset_mode": "same-step"}

    def __init__(self, env, num_envs, seed=0):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self._core = _core.BatchEnvCore(env, num_envs, seed)
        self.num_envs, self._seed, self._resets = num_envs, seed, 0
        bound, d, a = self._core.max_abs_observation, self._core.observation_size, self._core.action_size
        self.single_observation_space = _box(-bound, bound, (d,))
        self.single_action_space = _box(-1.0, 1.0, (a,))
        self.observation_space = _box(-bound, bound, (num_envs, d))
        self.action_space = _box(-1.0, 1.0, (num_envs, a))

    def reset(self, seed=None, options=None):
        """Restarts every environment: with seed, as a new VecEnv of that seed; else from the next seed of its own."""
        if options:
            raise ValueError(f"VecEnv.reset takes no options, got {options!r}")
        self._resets += 1
        self._core.reseed(seed if seed is not None else hash((self._seed, self._resets)) & 0x7FFFFFFF)
        return self._core.observations, {}

    def step(self, actions):
        self._core.step(np.asarray(actions, np.float32).reshape(self.num_envs, -1))
        core = self._core
        outcome = core.outcomes
        info = {}
        if core.episodes_ended:
            ended = outcome != 0
            rows = core.final_observations
            final = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(ended):
                final[i] = rows[i]
            info = {"final_observation": final, "_final_observation": ended, "episode_return": core.final_returns,
                    "episode_length": core.final_lengths, "outcome": outcome}
        return core.observations, core.rewards, core.terminated.view(np.bool_), outcome == 3, info

    def set_parameters(self, parameters):
        self._core.set_parameters(parameters)

    def close(self):
        pass


class Policy:
    """A trained agent from a `desac train` checkpoint: its policy and, for DESAC, its critics."""

    def __init__(self, core):
        self._core = core

    @classmethod
    def load(cls, checkpoint, seed=1):
        """seed names the stream of stochastic actions. FileNotFoundError, ValueError if not a checkpoint."""
        return cls(_core.AgentCore(str(checkpoint), seed))

    @property
    def algo(self):
        return self._core.algo

    @property
    def critics(self):
        return self._core.critics

    @property
    def has_uncertainty(self):
        """Whether uncertainty() works: DESAC's quantile critics."""
        return self._core.has_uncertainty

    def act(self, observations, deterministic=True):
        """(n, observation_size) observations -> (n, action_size) actions: tanh(mu), or sampled when not deterministic."""
        return self._core.act(observations, deterministic)

    def uncertainty(self, observations, actions):
        """(u_e, u_a), each (n,), of the online critics at (observations, actions)."""
        return self._core.uncertainty(observations, actions)

    def reseed(self, seed):
        self._core.reseed(seed)


def _security(token_file, tls_ca, tls_cert, tls_key):
    return [str(x) if x else "" for x in (token_file, tls_ca, tls_cert, tls_key)]


def status(learner="127.0.0.1:50052", timeout=5.0, token_file=None, tls_ca=None, tls_cert=None, tls_key=None):
    """LearnerService.GetStatus as a dict (the fields of `desac status --json`).

    ConnectionError when the learner does not answer within timeout seconds,
    PermissionError when it refuses the token.
    """
    return json.loads(_core.learner_status_json(learner, timeout, *_security(token_file, tls_ca, tls_cert, tls_key)))


def replay_info(replay="127.0.0.1:50051", timeout=5.0, token_file=None, tls_ca=None, tls_cert=None, tls_key=None):
    """ReplayService.Info as a dict (the fields of `desac status --replay ADDR --json`)."""
    return json.loads(_core.replay_info_json(replay, timeout, *_security(token_file, tls_ca, tls_cert, tls_key)))


class _VectorOfOne:
    """One plain environment (Gymnasium's Env API) as a vector of one, reset in
    the step that ends its episode (same-step autoreset)."""

    def __init__(self, env):
        self._env = env
        self.num_envs = 1
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space

    def reset(self, seed=None):
        obs, info = self._env.reset(seed=seed)
        return np.asarray(obs, np.float32)[None], info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self._env.step(actions[0])
        info = {}
        if terminated or truncated:
            final = np.empty(1, dtype=object)
            final[0] = np.asarray(obs, np.float32)
            obs, _ = self._env.reset()
            info = {"final_observation": final, "_final_observation": np.array([True])}
        return (np.asarray(obs, np.float32)[None], np.array([reward], np.float32), np.array([terminated]),
                np.array([truncated]), info)

    def __getattr__(self, name):  # set_parameters, if the environment has it
        return getattr(self._env, name)


class _ToBox:
    """The policy's actions in [-1, 1] mapped to the action space's bounds, and
    observations of any shape as rows (a view where they are contiguous)."""

    def __init__(self, env, low, high):
        self._env, self._low, self._half = env, low, (high - low) / 2

    def reset(self, seed=None):
        obs, info = self._env.reset(seed=seed)
        return np.reshape(obs, (self._env.num_envs, -1)), info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self._env.step(
            (self._low + (actions + 1) * self._half).astype(np.float32, copy=False))
        return np.reshape(obs, (self._env.num_envs, -1)), reward, terminated, truncated, info

    def __getattr__(self, name):
        return getattr(self._env, name)


class Actor:
    """`desac actor` for an environment you bring: steps it with the learner's
    policy (in C++, the observations read where the environment left them)
    and streams its transitions to the replay, with the C++ actor's
    acknowledged inserts, resends after a reconnect, weights stream, episode
    reports, token and TLS.

        actor = desac.Actor(env, replay="127.0.0.1:50051", learner="127.0.0.1:50052")
        actor.run()   # until the learner is done (or stop(), or Ctrl-C)

    env: an object with Gymnasium's vector API (num_envs, single_observation_space
    and single_action_space Boxes, reset(seed=), step(actions) resetting an ended
    episode in the same step with its last observation in
    info["final_observation"]), or one plain environment (Gymnasium's Env API),
    which is wrapped. The policy's actions in [-1, 1] are mapped to the action
    space's bounds. An environment with set_parameters(dict) gets the learner's
    environment parameters with each policy. The learner's networks must have
    the environment's sizes; the learner refuses an actor whose do not.
    """

    def __init__(self, env, replay="127.0.0.1:50051", learner="127.0.0.1:50052", id=0, seed=1, chunk=256,
                 log_every_ms=10000, token_file=None, tls_ca=None, tls_cert=None, tls_key=None):
        if not hasattr(env, "num_envs"):
            env = _VectorOfOne(env)
        obs_space, act_space = env.single_observation_space, env.single_action_space
        low = np.asarray(act_space.low, np.float32).reshape(-1)
        high = np.asarray(act_space.high, np.float32).reshape(-1)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ValueError(f"the action space must be a bounded Box, got {act_space}")
        if len(obs_space.shape) != 1 or np.any(low != -1) or np.any(high != 1):
            env = _ToBox(env, low, high)
        self._core = _core.RemoteActorCore(env, int(np.prod(obs_space.shape)), int(low.size), int(env.num_envs),
                                           replay, learner, id, seed, chunk, log_every_ms,
                                           *_security(token_file, tls_ca, tls_cert, tls_key))

    def run(self):
        """Acts until the learner is done or stop() is called; raises what else ended it
        (the environment's exception as RuntimeError, a refusal as ValueError or PermissionError)."""
        errors = []

        def act():
            try:
                self._core.run()
            except BaseException as e:  # handed to the caller's thread
                errors.append(e)

        thread = threading.Thread(target=act, name="desac-actor", daemon=True)
        thread.start()
        try:
            while thread.is_alive():
                thread.join(0.2)
        except KeyboardInterrupt:
            self._core.stop()
            thread.join()
            raise
        if errors:
            raise errors[0]

    def stop(self):
        """Ends run() at the actor's next step (from any thread)."""
        self._core.stop()

    @property
    def counters(self):
        """env_steps, episodes, policy_version, chunks_sent and transitions_sent (acknowledged
        by the replay), transitions_unacknowledged."""
        return self._core.counters
