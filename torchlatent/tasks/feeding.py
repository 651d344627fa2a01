"""The paper's feeding task on a simulated arm (Sec. IV, Eq. 18): the Barrett WAM, the Franka
Panda, or any arm given as an MJCF feeding scene.

A spoon-holding arm moves from a start area over the table to the mannequin's mouth. The reward
of a path is R = -||p_low - c_bowl||^2 (metres), p_low the lowest point of the ee path and c_bowl
the bowl centre. ``rollout`` solves IK of the commanded Cartesian path, tracks it in MuJoCo and
scores the path the ee actually followed (FK of the measured joint angles).

With ``space="joint"`` trajectories are (T, n) joint-angle paths instead: demonstrations are the
measured joint angles, rollouts execute the joint path as given (clamped to the joint limits)
and return the measured joint angles, and rewards use the ee path of FK.

A feeding scene is an MJCF file with the arm and these sites: ``bowl_center`` in a body ``bowl``
(moved to the requested bowl position), ``mouth_approach`` (where demonstrations end, in front of
the mouth) and ``start``, a box site spanning the demonstrations' start area; an optional
keyframe ``rest`` gives IK's rest posture.

The spoon of the shipped arms lies along the ee frame's z axis (handle to tip); its tilt is the
angle between that axis and the world's downward vertical. With ``keep_level`` IK holds it
vertical (yaw free) and a path whose tilt cannot stay under that bound is not executed.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch

from torchlatent._checks import DTYPE, as_tensor, as_trajectory, check_choice, check_positive_int
from torchlatent.sim.arm import Arm
from torchlatent.sim.ik import IKResult, UnreachableError
from torchlatent.sim.kinematics import turned_onto
from torchlatent.sim.model import ASSETS, has_body, site_positions
from torchlatent.tasks.base import Rollout
from torchlatent.tasks.feeding_reward import LowestPointMetrics, lowest_point_reward
from torchlatent.tasks.motion import smooth_bump, via_point_path

ROBOTS = ("wam", "panda")
DEFAULT_DEMOS = {"wam": ASSETS / "feeding" / "demos_wam.npz", "panda": ASSETS / "feeding" / "demos_panda.npz"}
SCENE_SITES = ("bowl_center", "mouth_approach", "start")
# Reward of an execution whose simulation diverged: as if the lowest point were 1 m away.
PENALTY_REWARD = -1.0
SPOON_AXIS = (0.0, 0.0, 1.0)  # in the ee frame
DOWN = (0.0, 0.0, -1.0)
LEVEL_WEIGHT = 0.1  # metres per radian of tilt in IK's residual


def make_arm(robot: str = "wam", ee: str | None = None) -> Arm:
    """The arm of ``robot``: "wam", "panda" or the path of an MJCF feeding scene with site or
    body ``ee`` (default "ee")."""
    if robot in ROBOTS:
        if ee not in (None, "ee"):
            raise ValueError(f"ee {ee!r} cannot be chosen for the shipped {robot}: its ee is its spoon tip 'ee'")
        return Arm.wam() if robot == "wam" else Arm.panda()
    if not isinstance(robot, (str, Path)) or not Path(robot).suffix == ".xml":
        raise ValueError(f"robot must be one of {list(ROBOTS)} or the path of an MJCF .xml file, got {robot!r}")
    return Arm.from_mjcf(robot, ee or "ee")


class FeedingTask(LowestPointMetrics):
    """Feeding on a simulated arm.

    Args:
        bowl: (x, y, z) of the bowl centre in the scene's world frame, metres; must be reachable
            (default: where the scene puts it).
        seed: seed of the demonstrator.
        duration: seconds each trajectory takes.
        ik_tolerance: IK accuracy per point, metres.
        space: ``"cartesian"`` (r = 3 ee positions) or ``"joint"`` (r = n joint angles).
        robot: ``"wam"``, ``"panda"`` or the path of a feeding scene (see the module docstring).
        ee: the ee site or body of a scene file (default ``"ee"``).
        keep_level: largest tilt of the spoon from the vertical, radians (0: not constrained).
            IK then also targets a vertical spoon (its yaw free); a commanded path whose IK tilt
            exceeds the bound anywhere is a failed rollout, and rollouts report ``tilt_rad``, the
            executed path's largest tilt. Cartesian space only.

    Example:
        >>> task = FeedingTask(bowl=(0.55, 0.05, 0.02))
        >>> demos = task.load_demonstrations()        # (50, 150, 3), the shipped default set
        >>> task.rollout(demos[0]).info["distance_m"]
    """

    def __init__(self, bowl=None, seed: int = 0, duration: float = 3.0, ik_tolerance: float = 1e-4,
                 space: str = "cartesian", robot: str = "wam", ee: str | None = None, keep_level: float = 0.0):
        self.space = check_choice(space, "space", ("cartesian", "joint"))
        if not (isinstance(keep_level, (int, float)) and 0 <= keep_level < np.pi):
            raise ValueError(f"keep_level must be a tilt bound in [0, pi) radians (0: off), got {keep_level!r}")
        if keep_level and space != "cartesian":
            raise ValueError("keep_level needs space='cartesian': a joint-space path is executed as given")
        self.keep_level = float(keep_level)
        if self.keep_level:
            self.metric_names = (*LowestPointMetrics.metric_names, "tilt_rad")
        self.robot = robot
        self.arm = make_arm(robot, ee)
        self.model, self.kinematics = self.arm.model, self.arm.kinematics
        self.n_dof = 3 if space == "cartesian" else len(self.arm.joint_names)
        sites = {name: torch.tensor(p, dtype=DTYPE) for name, p in site_positions(self.model, SCENE_SITES).items()}
        missing = [name for name in SCENE_SITES if name not in sites]
        if missing or not has_body(self.model, "bowl"):
            raise ValueError(f"robot {robot}: a feeding scene needs a body 'bowl' and the sites {list(SCENE_SITES)}"
                             f" (missing: {missing or ['bowl']})")
        if not duration > 0:
            raise ValueError(f"duration must be positive, got {duration!r}")
        self.duration = float(duration)
        self.ik_tolerance = float(ik_tolerance)
        self.seed = int(seed)
        self._level = self._level_orientation() if self.keep_level else None
        self.bowl = as_tensor(sites["bowl_center"] if bowl is None else bowl, "bowl", ndim=1)
        if self.bowl.shape != (3,):
            raise ValueError(f"bowl must be (x, y, z), got shape {tuple(self.bowl.shape)}")
        try:
            self.solve_ik(self.bowl[None], strict=True)
        except UnreachableError:
            raise ValueError(f"bowl {self.bowl.tolist()} is out of the arm's reach") from None
        self._place_bowl()
        self.mouth_approach = sites["mouth_approach"]
        self.start = sites["start"], torch.tensor(self.model.site("start").size, dtype=DTYPE)

    @property
    def limits(self) -> torch.Tensor:
        """(2, n) joint limits of the arm."""
        return self.arm.joint_limits

    def _place_bowl(self) -> None:
        bowl_body = self.model.body("bowl")
        self.model.body_pos[bowl_body.id] = self.bowl.numpy() - self.model.site("bowl_center").pos

    context_scale = 0.05  # metres: bowl positions this far apart share what is learned (prior median)

    @property
    def context(self) -> torch.Tensor:
        """The bowl centre (3,), metres: what tells one feeding run from another."""
        return self.bowl.clone()

    def via_points(self, demos) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Where a path for this bowl should pass: the bowl centre at the median phase of the demos'
        lowest points; phases (1,) and points (1, 3). None in joint space."""
        if self.space == "joint":
            return None
        phases = torch.stack([d[:, 2].argmin() / (d.shape[0] - 1.0) for d in demos]).to(DTYPE)
        return phases.median().reshape(1), self.bowl[None].clone()

    def ee_path(self, trajectory) -> torch.Tensor:
        """The (T, 3) ee path of a trajectory (FK of a joint path, the path itself otherwise)."""
        path = as_trajectory(trajectory, self.n_dof)
        return self.arm.fk(path) if self.space == "joint" else path

    def reward(self, trajectory) -> float:
        """Eq. 18 reward of a recorded trajectory."""
        return lowest_point_reward(self.ee_path(trajectory), self.bowl)[0]

    def distance(self, trajectory) -> float:
        """Distance of a trajectory's lowest ee point to the bowl centre, metres."""
        return lowest_point_reward(self.ee_path(trajectory), self.bowl)[1]

    def solve_ik(self, ee_path: torch.Tensor, strict: bool = False) -> IKResult:
        """IK of a (T, 3) ee path with this task's tolerance (and, with ``keep_level``, a vertical
        spoon, tilt within the bound)."""
        if not self.keep_level:
            return self.arm.ik(ee_path, tolerance=self.ik_tolerance, strict=strict)
        level = self._level.expand(ee_path.shape[0], 3, 3)
        return self.arm.ik(ee_path, level, (1.0, 1.0, 1.0, LEVEL_WEIGHT, LEVEL_WEIGHT, 0.0),
                           tolerance=self.ik_tolerance, strict=strict, orientation_tolerance=self.keep_level)

    def tilt(self, q) -> torch.Tensor:
        """Tilt of the spoon from the vertical (...,), radians, at joint positions q (..., n)."""
        axis = self.arm.rotation(q) @ torch.tensor(SPOON_AXIS, dtype=DTYPE)
        return torch.acos(torch.clamp(axis @ torch.tensor(DOWN, dtype=DTYPE), -1.0, 1.0))

    def _level_orientation(self) -> torch.Tensor:
        """The ee orientation (3, 3) at the rest posture turned (about a horizontal axis) until
        the spoon points straight down: IK's orientation target with ``keep_level``."""
        return turned_onto(self.arm.rotation(self.arm.q_rest), torch.tensor(SPOON_AXIS, dtype=DTYPE),
                           torch.tensor(DOWN, dtype=DTYPE))

    def joint_path(self, trajectory) -> torch.Tensor:
        """(T, n) joint angles of a trajectory: IK of an ee path (the closest posture where out of
        reach), or a joint path clamped to the limits."""
        path = as_trajectory(trajectory, self.n_dof)
        if self.space == "joint":
            return torch.clamp(path, self.limits[0], self.limits[1])
        return self.solve_ik(path).q

    def rollout(self, trajectory) -> Rollout:
        """Execute a commanded trajectory in MuJoCo and score the executed ee path.

        A Cartesian path that IK cannot follow (a point missed by more than ``ik_tolerance``, or
        reachable only by a jump of the joints, or tilted beyond ``keep_level``) is not executed:
        :class:`UnreachableError` names the first such point, and the learning loop records a
        failed rollout with that reason as its ``error``. Otherwise ``info["ik_error_m"]`` is the
        largest IK miss. A diverging simulation returns ``PENALTY_REWARD`` with a warning.
        """
        path = as_trajectory(trajectory, self.n_dof)
        info = {}
        if self.space == "cartesian":
            ik = self.solve_ik(path)
            if not ik.reachable.all():
                raise UnreachableError(f"IK cannot follow the commanded path, not executed: {ik.failure}")
            q_ref, commanded_ee, info["ik_error_m"] = ik.q, ik.position, ik.error.max().item()
        else:
            q_ref = self.joint_path(path)
            commanded_ee = self.arm.fk(q_ref)
        execution = self.arm.execute(q_ref.numpy(), self.duration)
        info["diverged"] = execution.diverged
        if execution.diverged:
            warnings.warn("simulation diverged; the rollout gets the penalty reward", RuntimeWarning, stacklevel=2)
            return Rollout(path.clone(), PENALTY_REWARD, {**info, "distance_m": float(np.sqrt(-PENALTY_REWARD))})
        measured = torch.from_numpy(execution.q)
        executed_ee = self.arm.fk(measured)
        reward, distance = lowest_point_reward(executed_ee, self.bowl)
        info["distance_m"] = distance
        info["tracking_error_m"] = (executed_ee - commanded_ee).norm(dim=-1).max().item()
        if self.keep_level:
            info["tilt_rad"] = self.tilt(measured).max().item()
        return Rollout(measured if self.space == "joint" else executed_ee, reward, info)

    def demonstrations(self, n: int = 50, n_steps: int = 150, seed: int | None = None) -> torch.Tensor:
        """Kinesthetic-like demonstrations, executed on the simulated arm: (n, n_steps, r).

        Each demo is a minimum-jerk motion start -> food -> mouth: the start is drawn in the start
        area, the end within 3 cm of the mouth approach point, the food lies on the table 3-15 cm
        from the bowl centre (in any direction, 0-4 cm high), reached at a random time in
        [0.4, 0.6] of the motion, and two random lateral bumps vary the shape. The recorded demo
        is what the robot executed (its ee path, or its measured joint angles for
        ``space="joint"``).
        """
        n = check_positive_int(n, "n")
        n_steps = check_positive_int(n_steps, "n_steps", minimum=10)
        g = torch.Generator().manual_seed(self.seed if seed is None else int(seed))
        rand = lambda *shape: torch.rand(*shape, dtype=DTYPE, generator=g)
        start_centre, half = self.start
        end_centre = self.mouth_approach
        demos = []
        while len(demos) < n:
            radius = 0.03 + 0.12 * rand(1).item()
            angle = 2 * torch.pi * rand(1).item()
            food = torch.tensor([self.bowl[0] + radius * np.cos(angle), self.bowl[1] + radius * np.sin(angle),
                                 0.04 * rand(1).item()], dtype=DTYPE)
            points = torch.stack([start_centre + half * (2 * rand(3) - 1), food, end_centre + 0.03 * (2 * rand(3) - 1)])
            times = torch.tensor([0.0, 0.4 + 0.2 * rand(1).item(), 1.0], dtype=DTYPE)
            path = via_point_path(points, times, n_steps)
            for axis in (0, 1):
                path[:, axis] += 0.06 * (rand(1).item() - 0.5) * smooth_bump(n_steps, 0.2 + 0.6 * rand(1).item(), 0.12)
            path[:, 2] = torch.maximum(path[:, 2], food[2].expand(n_steps))  # the scoop stays the lowest point
            ik = self.solve_ik(path)
            if not ik.reachable.all():
                continue
            execution = self.arm.execute(ik.q.numpy(), self.duration)
            if execution.diverged:
                continue
            measured = torch.from_numpy(execution.q)
            demos.append(measured if self.space == "joint" else self.arm.fk(measured))
        return torch.stack(demos)

    def load_demonstrations(self, path=None) -> torch.Tensor:
        """Demonstrations written by :func:`make_default_demos` (default: the shipped set of the
        robot): (N, T, 3) ee paths, or (N, T, n) measured joint angles for ``space="joint"``."""
        if path is None:
            if self.robot not in DEFAULT_DEMOS:
                raise ValueError(f"robot {self.robot} has no shipped demonstrations: generate them "
                                 "(task.demos: generate, or FeedingTask.demonstrations)")
            path = DEFAULT_DEMOS[self.robot]
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"path {path} does not exist; regenerate it with `torchlatent demos`")
        with np.load(path) as archive:
            return torch.from_numpy(archive["joints" if self.space == "joint" else "demos"]).to(DTYPE)


def make_default_demos(path, n: int = 50, seed: int = 0, robot: str = "wam", ee: str | None = None) -> torch.Tensor:
    """Generate feeding demos on ``robot`` (its scene's bowl, ``seed``; ``ee`` of a scene file)
    and write them to ``path``.

    The file holds ``demos`` (N, T, 3) ee paths and ``joints`` (N, T, n), the same executions'
    measured joint angles. Returns the ee paths.
    """
    joints = FeedingTask(seed=seed, space="joint", robot=robot, ee=ee).demonstrations(n)
    task = FeedingTask(seed=seed, robot=robot, ee=ee)
    demos = task.arm.fk(joints)
    np.savez_compressed(path, demos=demos.numpy(), joints=joints.numpy(), bowl=task.bowl.numpy(), seed=seed,
                        duration=task.duration)
    return demos
