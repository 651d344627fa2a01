"""Task wrappers that make runs resumable, robust to failing rollouts, and inspectable.

Every method in torchlatent is deterministic for a given seed and only talks to the world through
``task.reward`` and ``task.rollout``; wrapping the task is therefore enough to resume a run
(:class:`ReplayTask`), to survive a rollout that raises (:class:`FailureGuard`) and to ask what a
run would execute next without executing it (:class:`ProbeTask`).
"""

from __future__ import annotations

import warnings

import torch

from .task import Rollout, Task


class ReplayMismatchError(ValueError):
    """A resumed run asked for a different trajectory than the one recorded."""


class StopRun(RuntimeError):
    """Raised by a task to end the run (not to record a failed rollout), e.g. when nobody is left
    to answer; everything executed so far is kept and the run can be resumed."""


class NextRollout(Exception):
    """Raised by :class:`ProbeTask` with the trajectory a run wants to execute next."""

    def __init__(self, trajectory: torch.Tensor):
        super().__init__("next rollout requested")
        self.trajectory = trajectory


class _Wrapper:
    def __init__(self, task: Task):
        self.task = task

    def reward(self, trajectory) -> float:
        return self.task.reward(trajectory)

    def __getattr__(self, name):
        return getattr(self.task, name)


class ReplayTask(_Wrapper):
    """Answers the first rollouts from a record, then executes for real.

    Re-running a method against a ``ReplayTask`` makes exactly the requests of the interrupted
    run: those already executed are answered from ``recorded`` (each commanded trajectory is
    checked against the recorded one) and the run goes on from the first rollout never executed.
    A task that keeps per-rollout state can follow along by defining
    ``on_replay(trajectory, rollout)``, called for every replayed rollout.

    Args:
        task: the real task.
        recorded: (commanded trajectory (T, r), Rollout) pairs in execution order.
        atol: tolerance of the commanded-trajectory check, in trajectory units.
    """

    def __init__(self, task: Task, recorded: list[tuple[torch.Tensor, Rollout]], atol: float = 1e-6):
        super().__init__(task)
        self.recorded, self.atol = list(recorded), atol
        self.n_replayed = 0

    def rollout(self, trajectory) -> Rollout:
        k = self.n_replayed
        if k >= len(self.recorded):
            return self.task.rollout(trajectory)
        commanded, rollout = self.recorded[k]
        trajectory = torch.as_tensor(trajectory, dtype=torch.float64)
        if commanded.shape != trajectory.shape or not torch.allclose(commanded, trajectory, atol=self.atol):
            raise ReplayMismatchError(
                f"resume: rollout {k} commands a different trajectory than the recorded run "
                "(was the config or the code changed?)"
            )
        self.n_replayed += 1
        on_replay = getattr(self.task, "on_replay", None)
        if on_replay is not None:
            on_replay(trajectory, rollout)
        return rollout

    @property
    def replaying(self) -> bool:
        """True while recorded rollouts remain to be served."""
        return self.n_replayed < len(self.recorded)


class FailureGuard(_Wrapper):
    """Turns a rollout that raises into a recorded failure instead of a crash.

    A failed rollout gets the worst reward seen so far (demonstrations included), so that the
    search moves away from it, its commanded trajectory as ``executed``, and
    ``info = {"failed": True, "error": "<type>: <message>"}``; a RuntimeWarning says so.
    With ``on_failure="stop"`` the exception propagates instead, as :class:`StopRun` always does.
    """

    def __init__(self, task: Task, on_failure: str = "penalise"):
        super().__init__(task)
        if on_failure not in ("penalise", "stop"):
            raise ValueError(f"on_failure must be 'penalise' or 'stop', got {on_failure!r}")
        self.on_failure = on_failure
        self.worst: float | None = None

    def _seen(self, reward: float) -> float:
        self.worst = reward if self.worst is None else min(self.worst, reward)
        return reward

    def reward(self, trajectory) -> float:
        return self._seen(float(self.task.reward(trajectory)))

    def rollout(self, trajectory) -> Rollout:
        try:
            rollout = self.task.rollout(trajectory)
        except (ReplayMismatchError, NextRollout, StopRun):
            raise
        except Exception as err:
            if self.on_failure == "stop" or self.worst is None:
                raise
            message = f"{type(err).__name__}: {err}"
            warnings.warn(f"rollout failed ({message}); recorded with the worst reward so far", RuntimeWarning,
                          stacklevel=2)
            return Rollout(torch.as_tensor(trajectory, dtype=torch.float64), self.worst,
                           {"failed": True, "error": message})
        self._seen(float(rollout.reward))
        return rollout


class KnownRewards(_Wrapper):
    """Answers ``reward`` of known trajectories (the demonstrations) from a table.

    Rewards a person had to measure are asked for once: a resumed run, or a second pass over the
    demos, gets the recorded values.

    Args:
        trajectories: the known trajectories (N, T, r) or a sequence of (T_n, r).
        rewards: (N,) their rewards.
    """

    def __init__(self, task: Task, trajectories, rewards):
        super().__init__(task)
        self.known = [(torch.as_tensor(t, dtype=torch.float64), float(r)) for t, r in zip(trajectories, rewards)]

    def reward(self, trajectory) -> float:
        trajectory = torch.as_tensor(trajectory, dtype=torch.float64)
        for known, reward in self.known:
            if known.shape == trajectory.shape and torch.equal(known, trajectory):
                return reward
        return self.task.reward(trajectory)


class ProbeTask(_Wrapper):
    """Raises :class:`NextRollout` instead of executing: what would the run do next?"""

    def rollout(self, trajectory) -> Rollout:
        raise NextRollout(torch.as_tensor(trajectory, dtype=torch.float64))
