"""Execution of joint trajectories on a simulated arm.

Control law at every simulation step (the model's timestep, 2 ms = 500 Hz for the shipped arms):
tau = ID(q_ref, qd_ref, qdd_ref) + Kp (q_ref - q) + Kd (qd_ref - qd), clipped to the torque
limits, where ID is MuJoCo's inverse dynamics of the reference (computed-torque feedforward).

The law runs inside MuJoCo: actuator i is an affine actuator on joint i with force
u_i + bias, bias = -Kp_i q_i - Kd_i qd_i, clamped to its force range, and its control
u = ID + Kp q_ref + Kd qd_ref is known in advance; ``mujoco.rollout`` then steps the whole
motion in C, with the model's own integrator. Under Euler (the shipped arms) the PD term is
explicit, as a digital controller applies it (joint damping stays implicit), so this equals
applying tau from Python before each ``mj_step`` up to floating-point rounding (~1e-15 rad);
under RK4 the PD term is re-evaluated at the sub-steps (a continuous-time PD), under
``implicit`` / ``implicitfast`` its damping term Kd is integrated implicitly with the joint
damping.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

# MuJoCo warnings that mean the state blew up (MuJoCo then resets the data and carries on).
_W = mujoco.mjtWarning
INSTABILITY_WARNINGS = np.array([int(w) for w in (_W.mjWARN_BADQPOS, _W.mjWARN_BADQVEL, _W.mjWARN_BADQACC,
                                                  _W.mjWARN_BADCTRL)])
STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS  # time, qpos, qvel, ...
MAX_CONTROL = 1e10  # MuJoCo's mjMAXVAL: a larger control is "bad" (mjWARN_BADCTRL) and zeroed


@dataclass
class Execution:
    """What the simulated arm did.

    Attributes:
        q: (T, n) measured joint positions at the reference's sample times.
        diverged: True if the state became non-finite or MuJoCo flagged an unstable simulation.
        n_steps: simulation steps until the state diverged (all of them otherwise).
    """

    q: np.ndarray
    diverged: bool
    n_steps: int


class JointExecutor:
    """Runs (T, n) joint references of a given duration in an arm's execution model.

    Writes its control law into the model: every actuator becomes the affine PD actuator of the
    module docstring; the model's integrator is kept.

    Args:
        model: a model whose n joints are the arm's, actuator i acting on joint i
            (:func:`torchlatent.sim.model.execution_model`).
        kp, kd: (n,) PD gains.
        limits: (n, 2) torque bounds, +-inf where unbounded (default: the actuators' ctrlrange).
    """

    def __init__(self, model: mujoco.MjModel, kp, kd, limits=None):
        self.model = model
        self.data = mujoco.MjData(model)
        self._ref = mujoco.MjData(model)
        self.kp, self.kd = np.asarray(kp, float), np.asarray(kd, float)
        limits = model.actuator_ctrlrange.copy() if limits is None else np.asarray(limits, float)
        self.ctrl_range = limits
        model.actuator_dyntype[:] = mujoco.mjtDyn.mjDYN_NONE
        model.actuator_gaintype[:] = mujoco.mjtGain.mjGAIN_FIXED
        model.actuator_biastype[:] = mujoco.mjtBias.mjBIAS_AFFINE
        model.actuator_gear[:] = [1, 0, 0, 0, 0, 0]
        model.actuator_gainprm[:] = 0
        model.actuator_gainprm[:, 0] = 1
        model.actuator_biasprm[:] = 0
        model.actuator_biasprm[:, 1], model.actuator_biasprm[:, 2] = -self.kp, -self.kd
        model.actuator_ctrllimited[:] = 0
        bounded = np.isfinite(limits).all(axis=1)
        model.actuator_forcelimited[:] = bounded
        model.actuator_forcerange[:] = np.where(bounded[:, None], limits, 0)
        assert mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME) == 1

    def reference(self, q_ref: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration at every control step: 3 x (S, n)."""
        T = q_ref.shape[0]
        dt_sample = duration / (T - 1)
        qd = np.gradient(q_ref, dt_sample, axis=0)
        qdd = np.gradient(qd, dt_sample, axis=0)
        n_ctrl = int(round(duration / self.model.opt.timestep)) + 1
        t_ctrl = np.linspace(0.0, duration, n_ctrl)
        t_sample = np.linspace(0.0, duration, T)
        interp = lambda y: np.stack([np.interp(t_ctrl, t_sample, y[:, j]) for j in range(y.shape[1])], 1)
        return interp(q_ref), interp(qd), interp(qdd)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """MuJoCo's inverse dynamics ``qfrc_inverse`` (S, n) of a reference, one row per control step."""
        m, ref = self.model, self._ref
        qpos, qvel, qacc, qfrc = ref.qpos, ref.qvel, ref.qacc, ref.qfrc_inverse  # views, made once
        out = np.empty_like(q)
        for step in range(q.shape[0]):
            qpos[:], qvel[:], qacc[:] = q[step], qd[step], qdd[step]
            mujoco.mj_inverse(m, ref)
            out[step] = qfrc
        return out

    def run(self, q_ref: np.ndarray, duration: float) -> Execution:
        """Track ``q_ref`` (T, n), sampled uniformly over ``duration`` seconds, from rest at q_ref[0].

        Divergence: a control beyond MuJoCo's bound, a non-finite state, or a reset of the state
        by MuJoCo (its instability warnings reset the simulation to time 0). The samples from the
        first diverged step on are NaN.
        """
        m, d = self.model, self.data
        q_c, qd_c, qdd_c = self.reference(np.asarray(q_ref, float), duration)
        S, T = q_c.shape[0], q_ref.shape[0]
        control = (self.inverse_dynamics(q_c, qd_c, qdd_c) + self.kp * q_c + self.kd * qd_c)[:-1]
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = q_c[0], qd_c[0]
        initial = np.empty(mujoco.mj_stateSize(m, STATE))
        mujoco.mj_getState(m, d, initial, STATE)
        states = np.concatenate([initial[None], rollout.rollout(m, d, initial, control[None])[0][0]])  # (S, nstate)
        bad_control = ~(np.abs(control) <= MAX_CONTROL).all(axis=1)  # NaN included
        reset = np.diff(states[:, 0]) <= 0
        bad_state = ~np.isfinite(states[1:]).all(axis=1)
        bad = np.flatnonzero(bad_control | reset | bad_state)  # bad[k]: the state after step bad[k] + 1
        first_bad = int(bad[0]) + 1 if bad.size else (0 if d.warning.number[INSTABILITY_WARNINGS].any() else S)
        sample_steps = np.round(np.linspace(0, S - 1, T)).astype(int)
        measured = states[sample_steps, 1:1 + m.nq].copy()
        measured[sample_steps >= first_bad] = np.nan
        return Execution(q=measured, diverged=first_bad < S, n_steps=min(first_bad, S - 1))
