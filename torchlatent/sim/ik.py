"""Inverse kinematics of ee paths: a batched first guess, then path following.

A path of T targets (positions, optionally orientations) is solved in two passes.

1. **Batched guess.** Every point starts from ``q_start`` (default: the rest posture q_rest) and
   all are iterated together by damped least squares, one batched FK + Jacobian pass per
   iteration: dq = J^T (J J^T + damping^2 I)^-1 e + null_gain (I - J^+ J)(q_start - q), clamped to
   the limits.
2. **Path following.** The points are taken in order. A point keeps its guess when the guess
   reaches the target (position error <= ``tolerance``, orientation error <=
   ``orientation_tolerance``) and no joint moved more than ``max_joint_step`` from the solution
   kept for the previous point. Otherwise that point and the next ``CHUNK - 1`` are re-solved in
   one batch, warm-started from the previous solution, by Levenberg-Marquardt steps inside the
   continuity box |q - q_prev| <= max_joint_step (k max_joint_step for the k-th point of the chunk)
   and the joint limits: an iteration moves no joint more than ``max_joint_step``, a step that
   raises the error is rejected and the damping raised (an iteration never overshoots), and joints
   held at a bound drop out of the step. A point that still misses gets a multi-start: the previous
   solution and ``n_restarts`` postures drawn uniformly in its box (seeded); the best is kept
   (the first point: q_start, q_rest and 4 n_restarts postures anywhere in the limits).
   After a missed point the next ones get ``QUICK_ITER`` iterations until one is reached again
   (an unreachable stretch costs little; a point just after it may be reported missed). When a
   point is missed that some posture reaches (its guess, or a multi-start anywhere in the
   limits), the path is followed again from each such posture, backwards to the first point and
   forwards to the last, until a pass misses nothing.

What is guaranteed: no joint moves more than ``max_joint_step`` between consecutive solutions
(the first point is free) and every solution lies within the limits. A point not reached within
that bound is reported unreachable (``reachable`` False, ``failure`` says where and by how much);
its solution is the closest posture found inside the bound, so the returned path never jumps.

Where the batched guess already reaches every point without a jump (the shipped feeding paths),
the result is that guess, bit for bit the solver of earlier versions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from pytorch_kinematics.transforms import matrix_to_axis_angle, quaternion_to_matrix

from torchlatent._checks import DTYPE, as_tensor
from torchlatent.sim.kinematics import ArmKinematics

CHUNK = 10  # points re-solved together by path following
DEFAULT_ORIENTATION_WEIGHT = 0.1  # metres per radian: 1 rad of orientation error counts as 10 cm
MAX_DAMPING = 1e3  # Levenberg-Marquardt gives a point up once its damping grows beyond this
GLOBAL_STARTS = 4  # a search anywhere in the limits draws this many times n_restarts postures
QUICK_ITER = 10  # iterations of the points after a missed one, until one is reached again
STALL = 1e-6  # ... or once a step lowers its squared residual by less than this fraction


class UnreachableError(ValueError):
    """Raised when points of a path lie outside what the arm can reach (without a jump)."""


@dataclass
class IKResult:
    """Joint solution of an ee path.

    Attributes:
        q: (T, n) joint positions, within the joint limits, no joint moving more than the step
            bound between consecutive points.
        position: (T, 3) their ee positions, FK(q).
        error: (T,) distance between FK(q) and the target positions (over the weighted axes), m.
        reachable: (T,) bool: position and orientation errors within their tolerances.
        step: (T,) largest joint move from the previous solution (0 for the first point).
        resolved: (T,) bool: points re-solved by path following (False: the batched guess kept).
        orientation_error: (T,) rotation angle between the ee frame and its target over the
            weighted axes, radians; None without orientation targets.
        failure: "" if every point is reachable, else one line naming the first point missed.
    """

    q: torch.Tensor
    position: torch.Tensor
    error: torch.Tensor
    reachable: torch.Tensor
    step: torch.Tensor
    resolved: torch.Tensor
    orientation_error: torch.Tensor | None = None
    failure: str = ""


class _Targets:
    """Targets of a path and the weighted residual e = W (target - pose) with its Jacobian.

    Without orientation targets or weights the residual is the plain position error and the
    Jacobian the positional one, the arithmetic of the batched solver of earlier versions.
    """

    def __init__(self, kinematics: ArmKinematics, positions, rotations, weights):
        self.kinematics, self.positions, self.rotations, self.weights = kinematics, positions, rotations, weights
        m = 3 if rotations is None else 6
        self.position_axes = torch.ones(3, dtype=torch.bool) if weights is None else weights[:3] > 0
        self.orientation_axes = None if rotations is None else weights[3:] > 0
        self.eye = torch.eye(m, dtype=DTYPE)

    def flipped(self) -> _Targets:
        """The same targets in reverse order."""
        return _Targets(self.kinematics, self.positions.flip(0), None if self.rotations is None else
                        self.rotations.flip(0), self.weights)

    def residual(self, q: torch.Tensor, rows: torch.Tensor | None = None, lazy: bool = False):
        """e (B, m), J (B, m, n), ee position (B, 3), position error (B,) and orientation error
        (B,) (zeros without orientation targets) at q (B, n) for the target ``rows`` (B,);
        ``lazy``: a function returning J instead of J."""
        targets = self.positions if rows is None else self.positions[rows]
        if self.rotations is None:
            position, jacobian = self.kinematics.position_then_jacobian(q)
            e = targets - position
            position_error = (e if self.weights is None else e * self.position_axes).norm(dim=-1)
            if self.weights is not None:
                e, unweighted = e * self.weights, jacobian
                jacobian = lambda: unweighted() * self.weights[:, None]
            return e, jacobian if lazy else jacobian(), position, position_error, torch.zeros_like(position_error)
        position, rotation, J = self.kinematics.pose_and_jacobian(q)
        wanted = self.rotations if rows is None else self.rotations[rows]
        e_p = targets - position
        e_o = matrix_to_axis_angle(wanted @ rotation.transpose(-1, -2))  # world frame, radians
        e, J = torch.cat([e_p, e_o], dim=-1) * self.weights, J * self.weights[:, None]
        return (e, (lambda: J) if lazy else J, position, (e_p * self.position_axes).norm(dim=-1),
                (e_o * self.orientation_axes).norm(dim=-1))


def solve_ik(
    kinematics: ArmKinematics,
    targets,
    limits,
    q_rest,
    tolerance: float = 1e-4,
    damping: float = 1e-3,
    null_gain: float = 0.1,
    max_iter: int = 60,
    strict: bool = False,
    *,
    orientations=None,
    weights=None,
    q_start=None,
    orientation_tolerance: float = 1e-3,
    max_joint_step: float = 0.25,
    n_restarts: int = 8,
    seed: int = 0,
) -> IKResult:
    """Joint angles whose ee follows ``targets`` (T, 3) (and ``orientations``), see the module
    docstring for the method and its guarantee.

    Args:
        targets: (T, 3) ee positions, metres, in path order.
        limits: (2, n) joint limits (+-inf for unlimited joints).
        q_rest: (n,) preferred posture (the batched guess's start and null-space pull unless
            ``q_start`` is given).
        tolerance: position accuracy, metres.
        strict: raise :class:`UnreachableError` when a point is not reached (otherwise the
            closest posture within the step bound is returned and ``reachable`` says where).
        orientations: (T, 3, 3) rotation matrices or (T, 4) unit quaternions (w, x, y, z, as
            MuJoCo writes them) of the ee frame; None: positions only.
        weights: residual weights, (3,) for positions only, (6,) (x, y, z, then rotation about
            the world x, y, z axes, metres per radian) with orientations; a zero weight frees that
            axis (e.g. (1, 1, 1, w, w, 0): the ee frame's tilt is held, its yaw free). Default:
            ones, and 0.1 m/rad for rotations.
        q_start: (n,) posture the batched guess starts from and pulls towards (so a first point
            it reaches is solved by q_start itself), the multi-start's first start; default q_rest.
        orientation_tolerance: orientation accuracy, radians.
        max_joint_step: largest move of any joint between consecutive solutions (rad; m for
            slides).
        n_restarts: random starts of the multi-start fallback per missed point.
        seed: seed of those starts (same seed, same result).

    Raises:
        ValueError: naming the argument, for wrong shapes, NaN/inf, a non-rotation orientation,
            negative weights or tolerances.
    """
    targets = as_tensor(targets, "targets", ndim=2)
    if targets.shape[1] != 3 or targets.shape[0] < 1:
        raise ValueError(f"targets must have shape (T >= 1, 3), got {tuple(targets.shape)}")
    limits = torch.as_tensor(limits, dtype=DTYPE)
    if limits.dim() != 2 or limits.shape[0] != 2 or limits.isnan().any() or (limits[0] > limits[1]).any():
        raise ValueError(f"limits must be (2, n) lower and upper bounds (+-inf for none), got {limits.tolist()}")
    n = limits.shape[1]
    q_rest = _posture(q_rest, "q_rest", n)
    start = q_rest if q_start is None else torch.clamp(_posture(q_start, "q_start", n), limits[0], limits[1])
    rotations = None if orientations is None else _rotations(orientations, targets.shape[0])
    weights = _weights(weights, rotations is not None)
    for name, value in (("tolerance", tolerance), ("orientation_tolerance", orientation_tolerance),
                        ("max_joint_step", max_joint_step), ("damping", damping)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value!r}")
    if not (isinstance(n_restarts, int) and n_restarts >= 0):
        raise ValueError(f"n_restarts must be an integer >= 0, got {n_restarts!r}")
    problem = _Targets(kinematics, targets, rotations, weights)
    tol, otol = float(tolerance), float(orientation_tolerance)

    guess = _batched_guess(problem, start, start, limits, damping, null_gain, max_iter, tol, otol)
    q, position, error, o_error = guess
    step = torch.zeros(targets.shape[0], dtype=DTYPE)
    step[1:] = (q[1:] - q[:-1]).abs().amax(dim=-1)
    reachable = (error <= tol) & (o_error <= otol)
    resolved = torch.zeros(targets.shape[0], dtype=torch.bool)
    if not (reachable.all() and (step <= max_joint_step).all()):
        follow = _PathFollower(problem, limits, start, q_rest, tol, otol, float(max_joint_step), damping, null_gain,
                               max_iter, n_restarts, seed)
        q, position, error, o_error, resolved = follow(guess)
        step[1:] = (q[1:] - q[:-1]).abs().amax(dim=-1)
        reachable = (error <= tol) & (o_error <= otol)
    result = IKResult(q=q, position=position, error=error, reachable=reachable, step=step, resolved=resolved,
                      orientation_error=None if rotations is None else o_error)
    if not reachable.all():
        result.failure = _failure(result, targets, tol, otol, float(max_joint_step), guess)
        if strict:
            raise UnreachableError(result.failure)
    return result


def _batched_guess(problem: _Targets, start, pull, limits, damping, null_gain, max_iter, tol, otol):
    """Damped least squares of all points at once from ``start``, with the null-space pull to
    ``pull``; stops when every point is within a tenth of the tolerances."""
    T = problem.positions.shape[0]
    q = start.expand(T, -1).clone()
    e, J, position, error, o_error = _first_residual(problem, q)
    eye_n = torch.eye(q.shape[1], dtype=DTYPE)
    for _ in range(max_iter):
        if error.max() <= 0.1 * tol and o_error.max() <= 0.1 * otol:
            break
        J = J()  # the Jacobian of this pass, only once it is needed
        JJt = J @ J.transpose(-1, -2) + damping**2 * problem.eye
        J_pinv = J.transpose(-1, -2) @ torch.linalg.solve(JJt, problem.eye)  # (T, n, m)
        dq = (J_pinv @ e.unsqueeze(-1)).squeeze(-1)
        null = eye_n - J_pinv @ J
        dq = dq + null_gain * (null @ (pull - q).unsqueeze(-1)).squeeze(-1)
        q = torch.clamp(q + dq, limits[0], limits[1])
        e, J, position, error, o_error = problem.residual(q, lazy=True)
    return q, position, error, o_error


def _first_residual(problem: _Targets, q):
    """The residual at q (T, n), whose rows are all one posture: FK of one row, broadcast (a
    row's FK does not depend on the batch it is computed in)."""
    T = q.shape[0]
    if problem.rotations is None and problem.weights is None:
        _, J, position, _, _ = problem.residual(q[:1], torch.zeros(1, dtype=torch.long))
        e = problem.positions - position  # the targets differ between rows; the pose does not
        return e, lambda: J.expand(T, -1, -1), position.expand(T, -1), e.norm(dim=-1), torch.zeros(T, dtype=DTYPE)
    return problem.residual(q, lazy=True)


class _PathFollower:
    """Path following of the points a batched guess did not settle (see the module docstring)."""

    def __init__(self, problem, limits, start, q_rest, tol, otol, max_step, damping, null_gain, max_iter,
                 n_restarts, seed):
        self.problem, self.limits, self.start, self.q_rest = problem, limits, start, q_rest
        self.tol, self.otol, self.max_step = tol, otol, max_step
        self.damping, self.null_gain, self.max_iter, self.n_restarts = damping, null_gain, max_iter, n_restarts
        self.generator = torch.Generator().manual_seed(int(seed))
        limited = torch.isfinite(limits[0]) & torch.isfinite(limits[1])
        self.middle = torch.where(limited, (limits[0] + limits[1]) / 2, torch.zeros_like(limits[0]))
        self.limited = limited

    def __call__(self, guess):
        """(q, position, error, orientation error, resolved) of the path, followed from the first
        point's guess. If it misses a point that some posture reaches (its guess, or a multi-start
        anywhere in the limits), the path is followed again from each such posture of that point,
        backwards to the first point and forwards to the last, until a pass misses nothing."""
        best = self._follow(guess, 0, None, None)
        missed = torch.nonzero(~((best[2] <= self.tol) & (best[3] <= self.otol))).flatten()
        if missed.numel() == 0:
            return best
        f, T = int(missed[0]), guess[0].shape[0]
        backwards = None
        for anchor in self._postures_at(f, guess):
            forward = self._follow(guess, f, anchor, 0)
            if forward is None:
                continue
            backwards = backwards or self._reversed()
            backward = backwards._follow(tuple(x.flip(0) for x in guess), T - 1 - f, anchor, 0)
            if backward is not None:
                return tuple(torch.cat([b.flip(0)[:f], a[f:]]) for a, b in zip(forward, backward))
        return best

    def _reversed(self):
        """The follower of the same path taken from its last point to its first."""
        follower = _PathFollower(self.problem.flipped(), self.limits, self.start, self.q_rest, self.tol, self.otol,
                                 self.max_step, self.damping, self.null_gain, self.max_iter, self.n_restarts, 0)
        follower.generator = self.generator
        return follower

    def _postures_at(self, t, guess):
        """Distinct postures reaching point t: its guess if it does, then the multi-start's
        (anywhere in the limits, most room to the limits first)."""
        found = [tuple(x[t] for x in guess)] if guess[2][t] <= self.tol and guess[3][t] <= self.otol else []
        for candidate in self._multi_start(t, None, guess[0][t]):
            q, _, error, o_error = candidate
            if not (error <= self.tol and o_error <= self.otol):
                break
            if all((q - other[0]).abs().max() > self.max_step for other in found):
                found.append(candidate)
        return found

    def _follow(self, guess, start, anchor, give_up):
        """Follow the path from point ``start`` on, its solution ``anchor`` (None: point 0 from
        its guess or multi-start); None as soon as more than ``give_up`` points are missed (None:
        never give up). Points before ``start`` keep their guess."""
        q, position, error, o_error = (x.clone() for x in guess)
        T = q.shape[0]
        resolved = torch.zeros(T, dtype=torch.bool)
        if anchor is not None:
            self._keep(start, anchor, q, position, error, o_error)
            resolved[start] = True
        chunk = None  # (first index, solutions of the points from there)
        misses, missed_before = 0, False
        for t in range(start + (anchor is not None), T):
            previous = q[t - 1] if t > 0 else None
            candidate = tuple(x[t] for x in guess)
            if not self._fits(candidate, previous):
                resolved[t] = True
                candidate, chunk = self._resolve(t, previous, q, guess, chunk, missed_before)
            self._keep(t, candidate, q, position, error, o_error)
            missed_before = not (candidate[2] <= self.tol and candidate[3] <= self.otol)
            misses += missed_before
            if give_up is not None and misses > give_up:
                return None
        return q, position, error, o_error, resolved

    def _resolve(self, t, previous, q, guess, chunk, missed_before):
        """(solution of point t, chunk in use) when its guess does not fit: the current chunk's
        (after a missed point, even if it misses too, as long as it stays within the step bound),
        else a new chunk's, else (unless the point before was missed too) the multi-start's best."""
        if chunk is not None and chunk[0] < t < chunk[0] + chunk[1][0].shape[0]:
            candidate = tuple(x[t - chunk[0]] for x in chunk[1])
            if self._fits(candidate, previous) or (missed_before and self._continues(candidate, previous)):
                return candidate, chunk
        if t > 0:
            rows = torch.arange(t, min(t + CHUNK, q.shape[0]))
            velocity = q[t - 1] - q[t - 2] if t > 1 else torch.zeros_like(previous)
            chunk = (t, self._solve_chunk(rows, previous, velocity, QUICK_ITER if missed_before else self.max_iter))
            candidate = tuple(x[0] for x in chunk[1])
            if self._fits(candidate, previous) or missed_before:
                return candidate, chunk
        return self._multi_start(t, previous, guess[0][t])[0], None

    def _fits(self, candidate, previous) -> bool:
        q, _, error, o_error = candidate
        if not (error <= self.tol and o_error <= self.otol):
            return False
        return previous is None or bool((q - previous).abs().max() <= self.max_step)

    def _continues(self, candidate, previous) -> bool:
        return bool((candidate[0] - previous).abs().max() <= self.max_step)

    @staticmethod
    def _keep(t, candidate, q, position, error, o_error):
        q[t], position[t], error[t], o_error[t] = candidate

    def _box(self, centre, reach):
        """Bounds (B, n) of the continuity boxes |q - centre| <= reach (B,) within the limits."""
        reach = reach[:, None] * (1 - 1e-9)  # so that |q - centre| <= reach holds after rounding
        lo = torch.maximum(self.limits[0], centre - reach)
        hi = torch.minimum(self.limits[1], centre + reach)
        return lo, hi

    def _solve_chunk(self, rows, previous, velocity, max_iter):
        """Solutions of points ``rows``, warm-started from ``previous`` moved on by the path's
        last joint velocity (per point), the k-th within k steps of ``previous``."""
        k = torch.arange(1, rows.shape[0] + 1, dtype=DTYPE)
        centre = previous.expand(rows.shape[0], -1)
        lo, hi = self._box(centre, k * self.max_step)
        return self._levenberg_marquardt(rows, centre + k[:, None] * velocity, lo, hi, max_iter)

    def _multi_start(self, t, previous, guess):
        """Candidates for point t, best first: LM from the previous solution and ``n_restarts``
        random postures in its continuity box (``previous`` given), or from q_start, q_rest, the
        guess and GLOBAL_STARTS * n_restarts random postures anywhere in the limits (unlimited
        joints within a turn of q_start).
        Returns a list of (q, position, error, orientation error)."""
        n = self.limits.shape[1]
        if previous is None:
            centre, reach = self.start, math.pi
            fixed = [self.start, self.q_rest, torch.clamp(guess, self.limits[0], self.limits[1])]
        else:
            centre, reach = previous, self.max_step
            fixed = [previous]
        lo, hi = self._box(centre[None], torch.tensor([reach], dtype=DTYPE))
        n_random = self.n_restarts * (GLOBAL_STARTS if previous is None else 1)
        u = torch.rand(n_random, n, generator=self.generator, dtype=DTYPE)
        starts = torch.cat([torch.stack(fixed), lo + (hi - lo) * u])
        count = starts.shape[0]
        rows = torch.full((count,), t, dtype=torch.long)
        q, position, error, o_error = self._levenberg_marquardt(rows, starts, lo.expand(count, -1),
                                                                hi.expand(count, -1), self.max_iter)
        reached = (error <= self.tol) & (o_error <= self.otol)
        score = torch.where(reached, -self._room(q), error / self.tol + o_error / self.otol)
        order = sorted(range(count), key=lambda i: (not bool(reached[i]), float(score[i])))
        return [(q[i], position[i], error[i], o_error[i]) for i in order]

    def _room(self, q):
        """Smallest distance of the limited joints of q (B, n) to a limit, in half-ranges."""
        half = ((self.limits[1] - self.limits[0]) / 2).where(self.limited, torch.ones_like(self.middle))
        room = 1 - ((q - self.middle).abs() / half).where(self.limited, torch.zeros_like(q))
        return room.amin(dim=-1)

    def _levenberg_marquardt(self, rows, q, lo, hi, max_iter):
        """Solutions (q (B, n), position (B, 3), errors (B,), (B,)) of target ``rows`` (B,) from
        q (B, n) inside the bounds lo, hi (B, n): damped least-squares steps with a null-space pull
        towards the start (weakened as the damping grows), each capped at the step bound; a step
        that does not lower the residual is rejected and the damping raised."""
        problem = self.problem
        q = torch.minimum(torch.maximum(q, lo), hi)
        anchor = q.clone()
        e, J, position, error, o_error = problem.residual(q, rows)
        cost = (e * e).sum(dim=-1)
        lam = torch.full((q.shape[0],), float(self.damping), dtype=DTYPE)
        active = ~((error <= 0.1 * self.tol) & (o_error <= 0.1 * self.otol))
        for _ in range(max_iter):
            a = torch.nonzero(active).flatten()
            if a.numel() == 0:
                break
            pull = (self.null_gain * self.damping / lam[a])[:, None] * (anchor[a] - q[a])  # fades as lam grows
            dq = _bounded_step(J[a], e[a], lam[a], q[a], lo[a], hi[a], problem.eye, pull)
            scale = torch.clamp(self.max_step / dq.abs().amax(dim=-1).clamp_min(1e-300), max=1.0)
            q_new = torch.minimum(torch.maximum(q[a] + scale[:, None] * dq, lo[a]), hi[a])
            e_n, J_n, position_n, error_n, o_error_n = problem.residual(q_new, rows[a])
            cost_n = (e_n * e_n).sum(dim=-1)
            better = cost_n < cost[a]
            stalled = better & (cost_n > (1 - STALL) * cost[a])
            take = a[better]
            q[take], e[take], J[take], position[take] = q_new[better], e_n[better], J_n[better], position_n[better]
            error[take], o_error[take], cost[take] = error_n[better], o_error_n[better], cost_n[better]
            lam[a] = torch.where(better, torch.clamp(lam[a] / 3, min=self.damping), lam[a] * 4)
            done = (error[a] <= 0.1 * self.tol) & (o_error[a] <= 0.1 * self.otol)
            active[a] = ~done & ~stalled & (lam[a] <= MAX_DAMPING)
        return q, position, error, o_error


def _bounded_step(J, e, lam, q, lo, hi, eye, pull):
    """Damped least-squares step dq = J^+ e + (I - J^+ J) pull with J^+ = J^T (J J^T + lam^2 I)^-1
    (B, n), recomputed without the joints that sit at a bound and would be pushed past it."""
    def step(J, pull):
        JJt = J @ J.transpose(-1, -2) + (lam**2)[:, None, None] * eye
        rhs = (e - (J @ pull.unsqueeze(-1)).squeeze(-1)).unsqueeze(-1)
        return (J.transpose(-1, -2) @ torch.linalg.solve(JJt, rhs)).squeeze(-1) + pull

    dq = step(J, pull)
    blocked = ((q <= lo) & (dq < 0)) | ((q >= hi) & (dq > 0))
    if blocked.any():
        free = ~blocked
        dq = step(J * free[:, None, :], pull * free) * free
    return dq


def _failure(result: IKResult, targets, tol, otol, max_step, guess) -> str:
    """One line on the points missed: how many, the first (index, target, miss) and why."""
    bad = torch.nonzero(~result.reachable).flatten().tolist()
    first = bad[0]
    point = ", ".join(f"{v:.3f}" for v in targets[first].tolist())
    worst = result.error[bad].max().item()
    message = (f"targets: {len(bad)} point(s) out of reach (first index {first}, at ({point}); "
               f"{100 * worst:.1f} cm off at worst")
    if result.orientation_error is not None:
        message += f", orientation {math.degrees(result.orientation_error[bad].max().item()):.1f} deg off at worst"
    message += f"; tolerance {tol:g} m" + ("" if result.orientation_error is None else f", {otol:g} rad")
    if first > 0:
        message += f"; no joint may move more than {max_step:g} between consecutive points"
        q_guess, _, error, o_error = (x[first] for x in guess)
        jump = (q_guess - result.q[first - 1]).abs().max().item()
        if error <= tol and o_error <= otol and jump > max_step:
            message += f" (a solution of point {first} found {jump:.2f} away would jump)"
    return message + ")"


def _posture(value, name: str, n: int) -> torch.Tensor:
    posture = as_tensor(value, name, ndim=1)
    if posture.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {tuple(posture.shape)}")
    return posture


def _rotations(orientations, T: int) -> torch.Tensor:
    """(T, 3, 3) rotation matrices from (T, 3, 3) matrices or (T, 4) unit quaternions (w, x, y, z)."""
    value = as_tensor(orientations, "orientations", ndim=(2, 3))
    if value.shape == (T, 4):
        norm = value.norm(dim=-1)
        if ((norm - 1).abs() > 1e-6).any():
            raise ValueError(f"orientations: quaternions must have unit norm, got norms from "
                             f"{norm.min().item():.6g} to {norm.max().item():.6g}")
        return quaternion_to_matrix(value)
    if value.shape != (T, 3, 3):
        raise ValueError(f"orientations must have shape ({T}, 3, 3) or ({T}, 4), got {tuple(value.shape)}")
    orthogonal = (value @ value.transpose(-1, -2) - torch.eye(3, dtype=DTYPE)).abs().amax(dim=(-1, -2))
    if (orthogonal > 1e-6).any() or (torch.linalg.det(value) <= 0).any():
        raise ValueError("orientations must be rotation matrices (orthonormal, determinant +1)")
    return value


def _weights(weights, oriented: bool) -> torch.Tensor | None:
    m = 6 if oriented else 3
    if weights is None:
        if not oriented:
            return None
        return torch.tensor([1.0, 1.0, 1.0] + [DEFAULT_ORIENTATION_WEIGHT] * 3, dtype=DTYPE)
    weights = as_tensor(weights, "weights", ndim=1)
    if weights.shape != (m,):
        what = "(x, y, z, rx, ry, rz) with orientations" if oriented else "(x, y, z) without orientations"
        raise ValueError(f"weights must have shape ({m},): {what}; got {tuple(weights.shape)}")
    if (weights < 0).any() or not (weights > 0).any():
        raise ValueError(f"weights must be >= 0 with at least one positive, got {weights.tolist()}")
    return weights
