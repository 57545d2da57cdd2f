"""Trajectory generation with Ruckig (the open successor of Reflexxes, the paper's TGA).

State to state from the current (q, qdot) to a target at rest, within velocity,
acceleration (and optionally jerk) limits, recomputed every control step.  The sequence
handed to the MPC is the mean acceleration of each sample interval,
``u_i = (v((i+1) Ts) - v(i Ts)) / Ts``, so that the double integrator reproduces the
trajectory's velocities at the samples exactly.
"""

from __future__ import annotations

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from toolbox.errors import SolverError


class TrajectoryGenerator:
    """Ruckig state-to-state trajectories for ``n`` joints.

    Parameters
    ----------
    v_max, a_max : array (n,)
        Velocity (rad/s) and acceleration (rad/s^2) limits.
    j_max : float or array
        Jerk limit, rad/s^3 (inf for acceleration-limited, piecewise-constant acceleration).
    """

    def __init__(self, v_max, a_max, j_max=np.inf, a_brake=None) -> None:
        self.n = len(v_max)
        self.v_max = np.asarray(v_max, float)
        self.a_max = np.asarray(a_max, float)
        self.a_brake = self.a_max if a_brake is None else np.asarray(a_brake, float)
        self.j_max = np.broadcast_to(np.asarray(j_max, float), (self.n,)).copy()
        self.otg = Ruckig(self.n)
        self.inp = InputParameter(self.n)
        self.traj = Trajectory(self.n)
        self.inp.max_velocity = self.v_max.tolist()
        self.inp.max_acceleration = self.a_max.tolist()
        self.inp.max_jerk = self.j_max.tolist()
        self._v_tol = self.v_max + 1e-9
        self._a_min = -self.a_max
        self._zeros = [0.0] * self.n

    def plan(self, q, qd, q_target) -> Trajectory:
        """Time-optimal trajectory from (q, qd) to q_target at rest."""
        inp = self.inp
        inp.current_position = np.asarray(q, float).tolist()
        # Ruckig rejects a start beyond the velocity limit: clip (the MPC may move faster
        # than the task's collaborative speed during a hard correction)
        # (np.minimum / np.maximum: np.clip's numbers at a fraction of its call cost)
        inp.current_velocity = np.minimum(np.maximum(qd, -self.v_max), self.v_max).tolist()
        inp.current_acceleration = self._zeros
        inp.target_position = np.asarray(q_target, float).tolist()
        inp.target_velocity = self._zeros
        inp.target_acceleration = self._zeros
        result = self.otg.calculate(inp, self.traj)
        if int(result) < 0 and result != Result.Working:
            raise SolverError(f"Ruckig failed ({result}) from q={list(q)} to {list(q_target)}")
        return self.traj

    def accelerations(self, q, qd, q_target, Ts: float, N: int) -> np.ndarray:
        """Mean accelerations of the first N sample intervals, (N, n), rad/s^2.

        A start faster than the velocity limit (after a hard correction, which may use the
        robot's full speed) is first braked back to the limit at ``a_brake`` (the robot's
        full deceleration), then the trajectory takes over.
        """
        q, qd = np.asarray(q, float).copy(), np.asarray(qd, float).copy()
        out = np.zeros((N, self.n))
        i = 0
        while i < N and (np.abs(qd) > self._v_tol).any():
            excess = np.maximum(np.abs(qd) - self.v_max, 0.0)
            out[i] = -np.sign(qd) * np.minimum(self.a_brake, excess / Ts)
            q += Ts * qd + 0.5 * Ts ** 2 * out[i]
            qd += Ts * out[i]
            i += 1
        if i < N:
            traj = self.plan(q, qd, q_target)
            at_time, end = traj.at_time, traj.duration
            v = np.array([at_time(min(j * Ts, end))[1] for j in range(N - i + 1)])
            v[0] = qd
            # (v[1:] - v[:-1]: np.diff's operation; -a_max held: the same bits, fewer calls)
            out[i:] = np.minimum(np.maximum((v[1:] - v[:-1]) / Ts, self._a_min), self.a_max)
        return out

    def duration(self, q, qd, q_target) -> float:
        """Duration of the trajectory, s."""
        return float(self.plan(q, qd, q_target).duration)


def braking(qd, a_max, Ts: float) -> np.ndarray:
    """Maximal braking: the acceleration that stops each joint fastest, rad/s^2."""
    qd = np.asarray(qd, float)
    return -np.sign(qd) * np.minimum(np.asarray(a_max, float), np.abs(qd) / Ts)
