"""Gymnasium environments as tasks: one seeded episode per rollout.

A :class:`GymnasiumTask` wraps any Gymnasium environment with a ``Box`` action space (a
registered id such as ``"Reacher-v5"`` or ``"PointMaze_OpenDense-v3"`` of gymnasium-robotics,
or a factory returning an env). Every rollout is one episode reset with the task's ``seed``, so
a trajectory always meets the same initial state and goal and the same trajectory gives the same
episode, bit for bit. The reward is the episode return, or ``reward(episode)`` of the user's.

What the ProMP describes is chosen by ``mode``:

- ``"actions"``: the trajectory (T, action_dim) *is* the open-loop action sequence, a_t = tau_t
  clipped to the action space (how much was clipped is recorded);
- ``"targets"``: the trajectory (T, k) is a desired path of an observed position p_t (``position``:
  e.g. the end effector of Fetch, the joint angles of Reacher) that a tracking controller turns
  into actions, a_t = controller(tau_t, p_t, o_t) (a PD law by default, :class:`PDController`).

The executed trajectory is the applied actions (``actions``) or the positions reached after each
step (``targets``); an episode that terminates before T steps repeats its last row (info
``steps`` says where it ended). Info: ``return``, ``steps``, ``terminated``, ``truncated``,
``episode_seed``, the clipping (``clipped_fraction``, ``clip_excess``), ``distance_m`` where the
task knows a distance to the goal, and ``is_success`` where the env reports one. An exception
raised by the env is a failed rollout for the driver, never a crash of the study.

Goal-conditioned envs (dict observations with ``desired_goal``) give their goal as the task's
``context``, so runs at other goals warm-start a new one (:mod:`torchlatent.bo.contextual`).

    >>> task = GymnasiumTask("Reacher-v5", mode="actions", seed=3)
    >>> demos = task.demonstrations(n=20, seed=0)            # (20, 50, 2) scripted noisy reaches
    >>> history = optimize(task, demos, method="mi-gplvm", budget=30, n_seed=10)
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import torch

from torchlatent._checks import DTYPE, as_tensor, check_choice, check_positive_int
from torchlatent.objects import import_object
from torchlatent.tasks.base import Rollout

try:
    import gymnasium
except ImportError:  # the [gym] extra is not installed: GymnasiumTask says so when used
    gymnasium = None

MODES = ("actions", "targets")
VECTORIZATION = ("sync", "async")
GYM_EXTRA = 'pip install "torchlatent[gym]"'


def require_gymnasium():
    """The gymnasium module, or ImportError naming the ``[gym]`` extra."""
    if gymnasium is None:
        raise ImportError(f"GymnasiumTask needs gymnasium and gymnasium-robotics: {GYM_EXTRA}")
    return gymnasium


def make_env(env_id: str, **make_kwargs):
    """``gymnasium.make(env_id, **make_kwargs)``, registering gymnasium-robotics' envs first when
    the id is not known (Fetch, PointMaze, Franka Kitchen, ...)."""
    gym = require_gymnasium()
    if env_id not in gym.registry:
        try:
            import gymnasium_robotics
        except ImportError:
            raise ValueError(f"env {env_id!r} is not a registered Gymnasium environment (gymnasium-robotics, "
                             f"which registers more, is not installed: {GYM_EXTRA})") from None
        gym.register_envs(gymnasium_robotics)
    if env_id not in gym.registry:
        raise ValueError(f"env {env_id!r} is not a registered Gymnasium environment")
    return gym.make(env_id, **make_kwargs)


# ---------------------------------------------------------------------- episodes
@dataclass
class Episode:
    """One episode as it happened (what a user's ``reward(episode)`` is given).

    Attributes:
        observations: the n + 1 observations (the reset's first), as the env gave them.
        actions: (n, action_dim) actions applied (clipped).
        rewards: (n,) step rewards.
        infos: the n step infos.
        terminated, truncated: how it ended (``truncated`` also when the horizon was reached).
    """

    observations: list = field(default_factory=list)
    actions: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    infos: list = field(default_factory=list)
    terminated: bool = False
    truncated: bool = False

    @property
    def steps(self) -> int:
        return len(self.actions)

    @property
    def ret(self) -> float:
        """The episode return sum_t r_t."""
        return float(np.sum(self.rewards, dtype=np.float64))


# ---------------------------------------------------------------------- observations
def position_selector(spec) -> Callable:
    """A function observation -> (k,) position from ``spec``: a callable, ``"module:function"``,
    or an index expression ``"[a:b]"`` / ``"key[a:b]"`` (``key`` a dict observation's entry,
    e.g. ``"observation[0:3]"`` for Fetch's gripper position)."""
    if callable(spec):
        return spec
    if not isinstance(spec, str):
        raise ValueError(f"position must be a callable or a string like 'observation[0:3]', got {spec!r}")
    match = re.fullmatch(r"\s*(\w*)\s*\[\s*(-?\d*)\s*:\s*(-?\d*)\s*\]\s*", spec)
    if match is None:
        if ":" in spec:
            return import_object(spec, "position")
        raise ValueError(f"position must look like 'key[a:b]', '[a:b]' or 'module:function', got {spec!r}")
    key, start, stop = match.group(1) or None, match.group(2), match.group(3)
    return _IndexSelector(key, int(start) if start else None, int(stop) if stop else None)


@dataclass(frozen=True)
class _IndexSelector:
    key: str | None
    start: int | None
    stop: int | None

    def __call__(self, observation) -> np.ndarray:
        if self.key is not None:
            if not isinstance(observation, dict) or self.key not in observation:
                raise ValueError(f"position: the observation has no entry {self.key!r}")
            observation = observation[self.key]
        return np.asarray(observation, dtype=np.float64).reshape(-1)[self.start:self.stop]


def desired_goal(observation) -> np.ndarray | None:
    """The ``desired_goal`` of a goal-conditioned (dict) observation, else None."""
    if isinstance(observation, dict) and "desired_goal" in observation:
        return np.asarray(observation["desired_goal"], np.float64).copy()
    return None


def goal_distance(observation) -> float | None:
    """||achieved_goal - desired_goal|| of a goal-conditioned observation, else None."""
    if isinstance(observation, dict) and "achieved_goal" in observation and "desired_goal" in observation:
        gap = np.asarray(observation["achieved_goal"], np.float64) - np.asarray(observation["desired_goal"], np.float64)
        return float(np.linalg.norm(gap))
    return None


# ---------------------------------------------------------------------- controllers
class PDController:
    """Tracking law a = kp e_t + kd (e_t - e_{t-1}), e_t = target_t - position_t (per step).

    With ``kd = 0`` it is a P controller, e.g. on Fetch's position-delta actions
    (``PDController(kp=20.0, action_index=[0, 1, 2])``: a step of 0.05 * 20 e = e metres, the
    gripper action left at 0). ``angular=True`` wraps e to (-pi, pi] (joint angles).

    Args:
        kp, kd: gains (>= 0) of the error and its per-step change.
        action_index: the action entries it drives, one per position coordinate (default: the
            first k); the other entries are 0.
        angular: wrap the error as an angle.

    Example:
        >>> task = GymnasiumTask("Reacher-v5", mode="targets", controller=PDController(kp=4.0, kd=20.0,
        ...                      angular=True))
    """

    def __init__(self, kp: float = 1.0, kd: float = 0.0, action_index=None, angular: bool = False):
        for name, value in (("kp", kp), ("kd", kd)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        self.kp, self.kd, self.angular = float(kp), float(kd), bool(angular)
        self.action_index = None if action_index is None else [int(i) for i in action_index]
        self._previous = None

    def reset(self) -> None:
        """Forget the previous error (called at the start of every episode)."""
        self._previous = None

    def __call__(self, target: np.ndarray, position: np.ndarray, observation, action_dim: int) -> np.ndarray:
        """The (action_dim,) action for a (k,) target at a (k,) position."""
        error = np.asarray(target, np.float64) - np.asarray(position, np.float64)
        if self.angular:
            error = np.arctan2(np.sin(error), np.cos(error))
        change = np.zeros_like(error) if self._previous is None else error - self._previous
        self._previous = error
        index = list(range(error.shape[0])) if self.action_index is None else self.action_index
        if len(index) != error.shape[0] or max(index) >= action_dim:
            raise ValueError(f"controller action_index {index} does not fit {error.shape[0]} position coordinates "
                             f"and {action_dim} actions")
        action = np.zeros(action_dim)
        action[index] = self.kp * error + self.kd * change
        return action


def controller_of(spec):
    """A controller from ``spec``: an object, a dict of :class:`PDController` arguments, or
    ``"module:attribute"`` (a class is instantiated without arguments)."""
    if isinstance(spec, dict):
        return PDController(**spec)
    if isinstance(spec, str):
        spec = import_object(spec, "controller")
        return spec() if isinstance(spec, type) else spec
    if not callable(spec):
        raise ValueError(f"controller must be callable as controller(target, position, observation, action_dim), "
                         f"got {spec!r}")
    return spec


# ---------------------------------------------------------------------- envs this module knows
def reacher_angles(observation) -> np.ndarray:
    """Reacher's joint angles (2,) from its observation [cos q, sin q, target, qdot, tip - target]."""
    observation = np.asarray(observation, np.float64)
    return np.arctan2(observation[2:4], observation[0:2])


def reacher_distance(observation) -> float:
    """Reacher's fingertip-to-target distance, metres (observation entries 8-9)."""
    return float(np.linalg.norm(np.asarray(observation, np.float64)[8:10]))


def reacher_target(observation) -> np.ndarray:
    """Reacher's target (x, y), metres (observation entries 4-5)."""
    return np.asarray(observation, np.float64)[4:6].copy()


def _low_pass(previous: np.ndarray, rng: np.random.Generator, std: float, a: float = 0.8) -> np.ndarray:
    """One step of AR(1) noise n_t = a n_{t-1} + (1 - a) e_t whose stationary std is ``std``
    (e_t ~ N(0, (std sqrt(1 - a^2) / (1 - a))^2))."""
    return a * previous + (1 - a) * rng.normal(0.0, std * math.sqrt(1 - a * a) / (1 - a), previous.shape)


class ReacherDemonstrator:
    """Scripted noisy reaches for Reacher: joint-space PD control to the IK solution of an aim
    point near the target.

    tau = -kp wrap(q - q_aim) - kd qdot + n_t, q_aim the planar 2-link inverse kinematics (links
    0.1 m and 0.11 m to the fingertip; the elbow on the side it starts on) of the target moved by
    an offset drawn per episode (1-4 cm in a random direction), kp scaled by U(0.6, 1.4) per
    episode, n_t low-pass filtered Gaussian noise (std ``noise``): reaches near, not at, the target.
    """

    links = (0.1, 0.11)

    def __init__(self, kp: float = 0.5, kd: float = 0.1, noise: float = 0.1):
        self.kp, self.kd, self.noise = float(kp), float(kd), float(noise)
        self.reset(0)

    def reset(self, seed: int) -> None:
        """Draw the episode's aim offset, gain and noise stream from ``seed``."""
        self._rng = np.random.default_rng(seed)
        radius, angle = self._rng.uniform(0.01, 0.04), self._rng.uniform(-np.pi, np.pi)
        self._offset = radius * np.array([np.cos(angle), np.sin(angle)])
        self._gain = self.kp * self._rng.uniform(0.6, 1.4)
        self._filtered = np.zeros(2)

    def inverse_kinematics(self, point: np.ndarray, elbow: float) -> np.ndarray:
        """Joint angles (2,) putting the fingertip at ``point`` (projected into the reachable
        annulus), elbow angle of the sign of ``elbow``."""
        l1, l2 = self.links
        reach = np.clip(np.linalg.norm(point), abs(l1 - l2) + 1e-6, l1 + l2 - 1e-6)
        point = point * reach / max(np.linalg.norm(point), 1e-12)
        q2 = np.copysign(np.arccos(np.clip((reach**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)), elbow)
        q1 = np.arctan2(point[1], point[0]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        return np.array([q1, q2])

    def __call__(self, observation) -> np.ndarray:
        observation = np.asarray(observation, np.float64)
        q, qdot = reacher_angles(observation), observation[6:8]
        aim = self.inverse_kinematics(reacher_target(observation) + self._offset, elbow=q[1] or 1.0)
        error = np.arctan2(np.sin(aim - q), np.cos(aim - q))
        self._filtered = _low_pass(self._filtered, self._rng, self.noise)
        return self._gain * error - self.kd * qdot + self._filtered


class PointMazeDemonstrator:
    """Scripted noisy runs for gymnasium-robotics' point mazes without walls in the way
    (``PointMaze_Open*``): a PD push, F = kp (x_aim - x) - kd v, toward an aim point 0.2-0.6 m from
    the goal in a random direction (drawn per episode), with per-episode gain U(0.5, 1.5) and
    low-pass filtered Gaussian force noise (std ``noise``)."""

    def __init__(self, kp: float = 2.0, kd: float = 1.5, noise: float = 0.3):
        self.kp, self.kd, self.noise = float(kp), float(kd), float(noise)
        self.reset(0)

    def reset(self, seed: int) -> None:
        """Draw the episode's aim offset, gain and noise stream from ``seed``."""
        self._rng = np.random.default_rng(seed)
        radius, angle = self._rng.uniform(0.2, 0.6), self._rng.uniform(-np.pi, np.pi)
        self._offset = radius * np.array([np.cos(angle), np.sin(angle)])
        self._gain = self.kp * self._rng.uniform(0.5, 1.5)
        self._filtered = np.zeros(2)

    def __call__(self, observation) -> np.ndarray:
        state = np.asarray(observation["observation"], np.float64)
        aim = np.asarray(observation["desired_goal"], np.float64) + self._offset
        self._filtered = _low_pass(self._filtered, self._rng, self.noise)
        return self._gain * (aim - state[:2]) - self.kd * state[2:4] + self._filtered


class FetchReachDemonstrator:
    """Scripted noisy reaches for FetchReach: a P law on the position-delta actions,
    a = (clip(g (x_aim - x_grip) / 0.05 + n_t), 0) (0.05 m is the env's step per unit action), toward
    an aim point 2-6 cm from the goal in a random direction (drawn per episode), with per-episode
    gain U(0.3, 0.8) and low-pass filtered Gaussian noise (std ``noise``); the gripper stays put."""

    def __init__(self, noise: float = 0.2):
        self.noise = float(noise)
        self.reset(0)

    def reset(self, seed: int) -> None:
        """Draw the episode's aim offset, gain and noise stream from ``seed``."""
        self._rng = np.random.default_rng(seed)
        direction = self._rng.normal(size=3)
        self._offset = self._rng.uniform(0.02, 0.06) * direction / np.linalg.norm(direction)
        self._gain = self._rng.uniform(0.3, 0.8)
        self._filtered = np.zeros(3)

    def __call__(self, observation) -> np.ndarray:
        grip = np.asarray(observation["observation"], np.float64)[:3]
        aim = np.asarray(observation["desired_goal"], np.float64) + self._offset
        self._filtered = _low_pass(self._filtered, self._rng, self.noise)
        return np.append(self._gain * (aim - grip) / 0.05 + self._filtered, 0.0)


@dataclass(frozen=True)
class EnvDefaults:
    """What the task knows of an env family: the ``targets`` position and controller, the
    distance metric, the context, goals and the shipped demonstrator."""

    position: Callable | str | None = None
    controller: Callable | None = None  # a factory of a fresh controller
    distance: Callable | None = None
    context: Callable | None = None
    context_scale: float = 1.0
    goals: dict = field(default_factory=dict)
    demonstrator: Callable | None = None  # a factory of a fresh demonstrator


KNOWN_ENVS = {
    "Reacher": EnvDefaults(position=reacher_angles, controller=partial(PDController, kp=0.5, kd=5.0, angular=True),
                           distance=reacher_distance, context=reacher_target, context_scale=0.05,
                           goals={"2cm": ("distance_m", 0.02), "1cm": ("distance_m", 0.01)},
                           demonstrator=ReacherDemonstrator),
    "FetchReach": EnvDefaults(position="observation[0:3]",
                              controller=partial(PDController, kp=20.0, action_index=[0, 1, 2]),
                              context_scale=0.05, goals={"5cm": ("distance_m", 0.05), "1cm": ("distance_m", 0.01)},
                              demonstrator=FetchReachDemonstrator),
    "PointMaze_Open": EnvDefaults(position="observation[0:2]", controller=partial(PDController, kp=4.0, kd=20.0),
                                  context_scale=0.5, goals={"10cm": ("distance_m", 0.1)},
                                  demonstrator=PointMazeDemonstrator),
}


def env_defaults(env_id: str | None) -> EnvDefaults:
    """The :class:`EnvDefaults` of an env id's family (``"Reacher-v5"`` -> ``Reacher``), else empty ones."""
    family = re.sub(r"(Dense)?-v\d+$", "", env_id or "")
    return KNOWN_ENVS.get(family, EnvDefaults())


# ---------------------------------------------------------------------- the task
class GymnasiumTask:
    """A Gymnasium environment as a :class:`torchlatent.Task`: one episode per rollout.

    Args:
        env: a registered env id (gymnasium or gymnasium-robotics) or a factory () -> env.
        mode: ``"actions"`` (the trajectory is the action sequence) or ``"targets"`` (a path of
            ``position`` that ``controller`` tracks).
        horizon: steps per episode, T of every trajectory (default: the env's
            ``max_episode_steps``).
        seed: the reset seed of every episode (same seed, same initial state and goal).
        position: ``targets``: the observed position the trajectory describes: a callable
            observation -> (k,), ``"module:function"`` or ``"key[a:b]"`` (default: the env's, for
            the envs in ``KNOWN_ENVS``).
        controller: ``targets``: ``controller(target (k,), position (k,), observation,
            action_dim) -> action`` with an optional ``reset()`` at every episode start; a dict
            of :class:`PDController` arguments or ``"module:attribute"`` (default: the env's, else
            ``PDController()``). Its actions are clipped to the action space.
        reward: ``reward(episode) -> float`` of an :class:`Episode` (default: the return).
        distance: ``distance(final observation) -> float``, reported as ``distance_m`` (default:
            the env's, else ||achieved_goal - desired_goal|| for goal-conditioned envs).
        context: ``context(first observation) -> (C,)`` (default: the env's, else the
            ``desired_goal`` of goal-conditioned envs); context_scale: its length scale
            (:func:`torchlatent.bo.contextual.context_scale_of`; default: the env's, else 1).
        goals: name -> (metric, threshold) the summaries count executions to (default: the env's).
        vectorization: ``rollout_batch`` through ``gymnasium.vector.SyncVectorEnv`` (``"sync"``)
            or ``AsyncVectorEnv`` (``"async"``, one process per episode of the batch).
        make_kwargs: keyword arguments of ``gymnasium.make`` (ids only).

    The constructor makes the env and resets it once with ``seed`` (the context, the position's
    size), stepping it once with the centre of the action space unless the reset's info already
    names the success flag.

    Raises:
        ImportError: gymnasium is not installed (the ``[gym]`` extra).
        ValueError: naming the argument: an unknown mode, an action space that is not a Box, a
            horizon the env does not have, ``targets`` without a position.
    """

    def __init__(self, env, mode: str = "actions", horizon: int | None = None, seed: int = 0, position=None,
                 controller=None, reward: Callable | str | None = None, distance: Callable | None = None,
                 context: Callable | None = None, context_scale: float | None = None, goals: dict | None = None,
                 vectorization: str = "sync", **make_kwargs):
        require_gymnasium()
        self.env_id = env if isinstance(env, str) else None
        if self.env_id is None and not callable(env):
            raise ValueError(f"env must be a registered env id or a factory returning an env, got {env!r}")
        if self.env_id is None and make_kwargs:
            raise ValueError(f"make_kwargs {sorted(make_kwargs)} apply to env ids only, not to a factory")
        self.factory = None if self.env_id is not None else env
        self.make_kwargs = dict(make_kwargs)
        self.mode = check_choice(mode, "mode", MODES)
        self.vectorization = check_choice(vectorization, "vectorization", VECTORIZATION)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self.seed = int(seed)
        defaults = env_defaults(self.env_id)
        self.defaults = defaults
        self.reward_fn = import_object(reward, "reward") if isinstance(reward, str) else reward
        self.distance_fn = distance or defaults.distance or goal_distance
        self.context_fn = context or defaults.context or desired_goal
        self.context_scale = float(defaults.context_scale if context_scale is None else context_scale)
        self.goals = dict(defaults.goals if goals is None else goals)
        self._controller_spec = controller
        self.position_fn = None
        if self.mode == "targets":
            spec = position if position is not None else defaults.position
            if spec is None:
                raise ValueError("position: mode 'targets' needs the observed position the trajectory describes "
                                 "(e.g. position='observation[0:3]')")
            self.position_fn = position_selector(spec)
            self.controller = self._new_controller()
        self._env = None
        self._vector = None
        env_now = self._get_env()
        space = env_now.action_space
        if not isinstance(space, gymnasium.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"env: only 1-D Box action spaces can be driven by a trajectory, got {space}")
        self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
        self.action_dim = int(space.shape[0])
        limit = env_now.spec.max_episode_steps if env_now.spec is not None else None
        if horizon is None:
            if limit is None:
                raise ValueError("horizon: the env has no max_episode_steps; give the number of steps per episode")
            horizon = limit
        self.horizon = check_positive_int(horizon, "horizon", minimum=2)
        self._probe()

    # ------------------------------------------------------------------ set-up
    def _new_controller(self):
        if self._controller_spec is not None:
            return copy.deepcopy(controller_of(self._controller_spec))
        return self.defaults.controller() if self.defaults.controller is not None else PDController()

    def make(self):
        """A new env (``gymnasium.make`` of the id, or the factory's)."""
        return make_env(self.env_id, **self.make_kwargs) if self.env_id is not None else self.factory()

    def _get_env(self):
        if self._env is None:
            self._env = self.make()
        return self._env

    def _probe(self) -> None:
        """Reset once: the first observation (context, position size) and the metrics."""
        env = self._get_env()
        first, info = env.reset(seed=self.seed)
        context = self.context_fn(first)
        self._context = None if context is None else np.asarray(context, np.float64).reshape(-1)
        if self.mode == "targets":
            self.n_dof = int(np.asarray(self.position_fn(first)).reshape(-1).shape[0])
        else:
            self.n_dof = self.action_dim
        names = ["return"]
        if self.distance_fn(first) is not None:
            names.append("distance_m")
        self._success_key = next((k for k in ("is_success", "success") if k in info), None)
        if self._success_key is None:
            _, _, _, _, step_info = env.step((self.low + self.high) / 2)
            self._success_key = next((k for k in ("is_success", "success") if k in step_info), None)
        if self._success_key is not None:
            names.append("is_success")
        self.metric_names = tuple(names)

    @property
    def context(self) -> torch.Tensor | None:
        """(C,) the goal of the episode (the ``desired_goal`` of goal-conditioned envs), or None."""
        return None if self._context is None else torch.as_tensor(self._context).clone()

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_env"], state["_vector"] = None, None  # envs are made again where the task is unpickled
        return state

    def close(self) -> None:
        """Close the env and the vector env of ``rollout_batch``."""
        for env in (self._env, self._vector[1] if self._vector else None):
            if env is not None:
                env.close()
        self._env, self._vector = None, None

    # ------------------------------------------------------------------ episodes
    def _check(self, trajectory) -> np.ndarray:
        path = as_tensor(trajectory, "trajectory", ndim=2)
        if path.shape != (self.horizon, self.n_dof):
            raise ValueError(f"trajectory must have shape ({self.horizon}, {self.n_dof}) (horizon x "
                             f"{'action_dim' if self.mode == 'actions' else 'position size'}), got {tuple(path.shape)}")
        return path.numpy()

    def _action(self, row: np.ndarray, observation, controller) -> np.ndarray:
        """The unclipped action of step t: the trajectory row, or the controller's for it."""
        if self.mode == "actions":
            return row
        position = np.asarray(self.position_fn(observation), np.float64).reshape(-1)
        return np.asarray(controller(row, position, observation, self.action_dim), np.float64).reshape(-1)

    def _executed_row(self, action: np.ndarray, observation) -> np.ndarray:
        if self.mode == "actions":
            return action
        return np.asarray(self.position_fn(observation), np.float64).reshape(-1)

    def episode(self, trajectory, policy=None) -> tuple[Episode, np.ndarray, dict]:
        """Run one episode from reset(seed): the trajectory's actions (or a ``policy``'s,
        observation -> action, for demonstrations).

        Returns:
            The :class:`Episode`, the (T, r) executed trajectory and the clipping record.
        """
        path = None if trajectory is None else self._check(trajectory)
        env = self._get_env()
        controller = self._new_controller() if self.mode == "targets" else None
        try:
            observation, _ = env.reset(seed=self.seed)
            episode = Episode(observations=[observation])
            executed, clipped, excess = [], 0, 0.0
            for t in range(self.horizon):
                raw = (np.asarray(policy(observation), np.float64).reshape(-1) if policy is not None
                       else self._action(path[t], observation, controller))
                if raw.shape != (self.action_dim,) or not np.isfinite(raw).all():
                    raise ValueError(f"step {t}: the action must be {self.action_dim} finite numbers, got {raw}")
                action = np.clip(raw, self.low, self.high)
                clipped += int(np.count_nonzero(action != raw))
                excess = max(excess, float(np.max(np.abs(action - raw))))
                observation, reward, terminated, truncated, info = env.step(action)
                episode.observations.append(observation)
                episode.actions.append(action)
                episode.rewards.append(float(reward))
                episode.infos.append(info)
                executed.append(self._executed_row(action, observation))
                if terminated or truncated:
                    episode.terminated, episode.truncated = bool(terminated), bool(truncated)
                    break
            else:
                episode.truncated = True  # the horizon was reached
        except Exception:
            self.close()  # an env that raised is made afresh for the next episode
            raise
        executed = self._finish_rows(executed)
        return episode, executed, {"clipped_fraction": clipped / (self.horizon * self.action_dim),
                                   "clip_excess": excess}

    def _finish_rows(self, rows: list[np.ndarray]) -> np.ndarray:
        """(T, r) executed trajectory: the last row repeated after an early end; angles (a
        controller with ``angular`` set) unwrapped along time, so that a path through +-pi stays
        continuous for the ProMP."""
        executed = np.stack(rows + [rows[-1]] * (self.horizon - len(rows)))
        if self.mode == "targets" and getattr(self.controller, "angular", False):
            executed = np.unwrap(executed, axis=0)
        return executed

    def _outcome(self, episode: Episode, executed: np.ndarray, clipping: dict) -> Rollout:
        reward = episode.ret if self.reward_fn is None else float(self.reward_fn(episode))
        info = {"return": episode.ret, "steps": episode.steps, "terminated": episode.terminated,
                "truncated": episode.truncated, "episode_seed": self.seed, **clipping}
        distance = self.distance_fn(episode.observations[-1])
        if distance is not None:
            info["distance_m"] = float(distance)
        if self._success_key is not None and episode.infos and self._success_key in episode.infos[-1]:
            info["is_success"] = float(bool(episode.infos[-1][self._success_key]))
        return Rollout(executed=torch.as_tensor(executed, dtype=DTYPE), reward=reward, info=info)

    def rollout(self, trajectory) -> Rollout:
        """Execute a (T, r) trajectory as one episode; an env exception propagates (the driver
        records a failed rollout)."""
        return self._outcome(*self.episode(trajectory))

    def reward(self, trajectory) -> float:
        """Reward of a recorded (T, r) trajectory (a demonstration): its episode is executed."""
        return self._recorded(trajectory).reward

    def metrics(self, trajectory, reward: float) -> dict:
        """The metrics of a recorded trajectory, from its executed episode (None each if that
        episode raises: a report, not a rollout)."""
        try:
            info = self._recorded(trajectory).info
        except Exception:
            info = {}
        return {name: info.get(name) for name in self.metric_names}

    def _recorded(self, trajectory) -> Rollout:
        """The rollout of a recorded trajectory; the last one is kept, as ``reward`` and then
        ``metrics`` are asked of each demonstration."""
        key = self._check(trajectory).tobytes()
        if getattr(self, "_last_recorded", (None,))[0] != key:
            self._last_recorded = (key, self.rollout(trajectory))
        return self._last_recorded[1]

    # ------------------------------------------------------------------ demonstrations
    def demonstrations(self, policy=None, n: int = 10, seed: int = 0) -> torch.Tensor:
        """Record n episodes of ``policy`` as (n, T, r) trajectories in the task's mode.

        Args:
            policy: observation -> action (a scripted, trained or replayed policy); if it has
                ``reset(seed)`` it is called before episode k with ``seed + k`` (the noise of a
                noisy demonstrator). None: the shipped scripted noisy demonstrator of the env
                (:class:`ReacherDemonstrator`, :class:`FetchReachDemonstrator`,
                :class:`PointMazeDemonstrator`).
            n: number of episodes; seed: the policy's seed (the env always resets with the
                task's ``seed``, so every demonstration is of the task's episode).

        Returns:
            (n, horizon, r): the applied actions (``actions``) or the positions reached after
            each step (``targets``), float64.

        Raises:
            ValueError: no policy for an env without a shipped demonstrator.
        """
        n = check_positive_int(n, "n")
        if policy is None:
            if self.defaults.demonstrator is None:
                raise ValueError(f"policy: no scripted demonstrator is shipped for {self.env_id or 'this env'}; "
                                 "give a policy (observation -> action)")
            policy = self.defaults.demonstrator()
        if not callable(policy):
            raise ValueError(f"policy must be callable as policy(observation) -> action, got {policy!r}")
        demos = []
        for k in range(n):
            if hasattr(policy, "reset"):
                policy.reset(int(seed) + k)
            demos.append(self.episode(None, policy=policy)[1])
        return torch.as_tensor(np.stack(demos), dtype=DTYPE)

    # ------------------------------------------------------------------ batches
    def rollout_batch(self, trajectories) -> list:
        """Execute q trajectories as q episodes at once in a ``gymnasium.vector`` env; one
        :class:`Rollout` (or the exception its episode raised) per trajectory, in order.

        The episodes are the same, bit for bit, as :meth:`rollout` gives one by one. If the vector
        env raises, the batch is executed again one episode at a time, so that only the episodes
        that raise are failed rollouts.
        """
        paths = [self._check(t) for t in trajectories]
        if len(paths) <= 1:
            return [_attempt(self.rollout, t) for t in trajectories]
        try:
            return self._vector_batch(paths)
        except Exception:
            self._close_vector()
            return [_attempt(self.rollout, t) for t in trajectories]

    def _vector_env(self, q: int):
        if self._vector is None or self._vector[0] != q:
            self._close_vector()
            cls = gymnasium.vector.SyncVectorEnv if self.vectorization == "sync" else gymnasium.vector.AsyncVectorEnv
            self._vector = (q, cls([self.make] * q))
        return self._vector[1]

    def _close_vector(self) -> None:
        if self._vector is not None:
            try:
                self._vector[1].close()
            finally:
                self._vector = None

    def _vector_batch(self, paths: list[np.ndarray]) -> list:
        q = len(paths)
        vector = self._vector_env(q)
        from gymnasium.vector.utils import iterate

        controllers = [self._new_controller() for _ in range(q)] if self.mode == "targets" else [None] * q
        observations, _ = vector.reset(seed=[self.seed] * q)
        observations = list(iterate(vector.observation_space, observations))
        episodes = [Episode(observations=[o]) for o in observations]
        executed = [[] for _ in range(q)]
        clipped, excess = [0] * q, [0.0] * q
        running = [True] * q
        for t in range(self.horizon):
            actions = np.zeros((q, self.action_dim))
            for i in range(q):
                if running[i]:
                    raw = self._action(paths[i][t], episodes[i].observations[-1], controllers[i])
                    if raw.shape != (self.action_dim,) or not np.isfinite(raw).all():
                        raise ValueError(f"step {t}: the action must be {self.action_dim} finite numbers, got {raw}")
                    actions[i] = np.clip(raw, self.low, self.high)
                    clipped[i] += int(np.count_nonzero(actions[i] != raw))
                    excess[i] = max(excess[i], float(np.max(np.abs(actions[i] - raw))))
            observations, rewards, terminated, truncated, infos = vector.step(actions)
            observations = list(iterate(vector.observation_space, observations))
            for i in range(q):
                if not running[i]:
                    continue  # the sub-env resets itself on this step (next-step autoreset): ignored
                episode = episodes[i]
                episode.observations.append(observations[i])
                episode.actions.append(actions[i].copy())
                episode.rewards.append(float(rewards[i]))
                episode.infos.append(_info_at(infos, i))
                executed[i].append(self._executed_row(actions[i].copy(), observations[i]))
                if terminated[i] or truncated[i]:
                    episode.terminated, episode.truncated, running[i] = bool(terminated[i]), bool(truncated[i]), False
            if not any(running):
                break
        outcomes = []
        for i in range(q):
            if running[i]:
                episodes[i].truncated = True
            clipping = {"clipped_fraction": clipped[i] / (self.horizon * self.action_dim), "clip_excess": excess[i]}
            outcomes.append(self._outcome(episodes[i], self._finish_rows(executed[i]), clipping))
        return outcomes


def _info_at(infos: dict, i: int) -> dict:
    """Sub-env i's info from a vector env's batched info dict (entries masked by ``_key``)."""
    info = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        mask = infos.get("_" + key)
        if mask is not None and not mask[i]:
            continue
        info[key] = _info_at(value, i) if isinstance(value, dict) else value[i]
    return info


def _attempt(function, argument):
    """``function(argument)``, or the exception it raised."""
    try:
        return function(argument)
    except Exception as err:
        return err
