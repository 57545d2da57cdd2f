"""Cost of the safety geometry of one control step, relative to one Pinocchio FK pass.

One control step needs, at the current robot configuration ``q`` and human state:

1. the human's swept capsules over the horizon ``T = N Ts`` (from the current state only);
2. the robot's control capsules (one forward kinematics pass and the frame placements);
3. the signed distance, closest points and normal of every (robot, swept human) pair;
4. for every pair, the position Jacobian of the robot's closest point and the row
   ``n^T J`` of the safety constraint.  The axis point is used: by the envelope theorem
   ``d(distance)/dt = n^T (v_b - v_a)`` for the axis closest points.

Step 4 is timed two ways: through the public ``robot.point_jacobian`` (one
``computeJointJacobians`` per pair), and batched (one ``computeJointJacobians`` per step,
then each pair's Jacobian by shifting its frame's Jacobian to the point).

Run: ``python benchmarks/geometry.py [--scenario paper] [--t 3.0] [--repeat 2000]``.
Figures are wall-clock, machine-dependent; the ratios are what to compare across runs.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from robots import load_robot
from robots.human import load_scenario
from toolbox.geometry import fast_pairwise_capsule_distance, pairwise_capsule_distance

TS, N = 0.05, 5


def _median_time(fn: Callable[[], object], repeat: int) -> float:
    """Median over 20 batches of the mean time of one call (s)."""
    batch = max(repeat // 20, 1)
    fn()  # warm caches and lazy imports
    times = []
    for _ in range(20):
        t0 = time.perf_counter()
        for _ in range(batch):
            fn()
        times.append((time.perf_counter() - t0) / batch)
    return float(np.median(times))


def _skew_batch(r: np.ndarray) -> np.ndarray:
    """Skew matrices (..., 3, 3) of vectors (..., 3)."""
    z = np.zeros(r.shape[:-1])
    x, y, w = r[..., 0], r[..., 1], r[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], -2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--t", type=float, default=3.0, help="scenario time (s)")
    parser.add_argument("--repeat", type=int, default=2000)
    args = parser.parse_args()

    robot = load_robot("yumi_left")
    scenario = load_scenario(args.scenario)
    q_act = robot.named_configurations.get("pick", np.zeros(robot.n))
    q_full = robot.q_full(q_act)
    model, data = robot.model, robot.model.createData()
    frames = np.array([c.frame_id for c in robot.capsules])
    cols = robot.selection.idx_v
    state = scenario.state(args.t)
    horizon = N * TS

    def fk() -> None:
        pin.forwardKinematics(model, data, q_full)

    def distances():
        sw = state.swept(horizon)
        P0, P1, radii = robot.capsule_endpoints(q_act)
        return pairwise_capsule_distance(P0, P1, radii, sw.p0, sw.p1, sw.radius)

    def step_api() -> np.ndarray:
        res = distances()
        nr, nh = res.distance.shape
        rows = np.empty((nr, nh, robot.n))
        for i in range(nr):
            for j in range(nh):
                J = robot.point_jacobian(q_act, int(frames[i]), res.axis_a[i, j])
                rows[i, j] = res.normal[i, j] @ J
        return rows

    def step_batched() -> np.ndarray:
        res = distances()
        pin.computeJointJacobians(model, data, q_full)
        J6 = np.empty((len(frames), 6, model.nv))
        origins = np.empty((len(frames), 3))
        for k, fid in enumerate(frames):
            J6[k] = pin.getFrameJacobian(model, data, int(fid), pin.LOCAL_WORLD_ALIGNED)
            origins[k] = data.oMf[int(fid)].translation
        # A point p of a frame with origin o moves at v_o + w x (p - o).
        r = res.axis_a - origins[:, None, :]
        J = J6[:, None, :3, cols] - _skew_batch(r) @ J6[:, None, 3:, cols]
        return np.einsum("ijk,ijkn->ijn", res.normal, J)

    def step_generated() -> np.ndarray:
        # the control loop's path: generated kinematics (Robot.snapshot) and generated
        # pairwise distances (toolbox.geometry.fast_pairwise_capsule_distance)
        sw = state.swept(horizon)
        g = robot.snapshot(q_act)
        res = fast_pairwise_capsule_distance(g.P0, g.P1, g.radii, sw.p0, sw.p1, sw.radius)
        s = res.s[..., None, None]
        J = (1.0 - s) * g.J0[:, None] + s * g.J1[:, None]
        return np.einsum("ijk,ijkn->ijn", res.normal, J)

    np.testing.assert_allclose(step_api(), step_batched(), atol=1e-12)
    np.testing.assert_allclose(step_generated(), step_batched(), atol=1e-9)
    t_fk = _median_time(fk, args.repeat)
    t_state = _median_time(lambda: scenario.state(args.t), args.repeat // 4)
    t_dist = _median_time(distances, args.repeat)
    t_api = _median_time(step_api, args.repeat // 10)
    t_batch = _median_time(step_batched, args.repeat)
    t_gen = _median_time(step_generated, args.repeat)
    res = distances()
    nr, nh = res.distance.shape
    print(f"robot yumi_left: {nr} control capsules; human: {nh} swept capsules "
          f"(scenario {scenario.name!r} at t = {args.t} s, T = {horizon} s); {nr * nh} pairs")
    print(f"minimum robot-to-swept-human distance: {res.distance.min():.3f} m")
    print(f"one Pinocchio forwardKinematics pass:       {t_fk * 1e6:8.1f} us  (1.0)")
    rows = [
        ("human state from the scenario (not timed in the step)", t_state),
        ("swept capsules + robot capsules + all distances", t_dist),
        ("step, Jacobians via robot.point_jacobian per pair", t_api),
        ("step, Jacobians batched (one computeJointJacobians)", t_batch),
        ("step, generated kinematics and distances (controller)", t_gen),
    ]
    for label, t in rows:
        print(f"{label:55s} {t * 1e6:8.1f} us  ({t / t_fk:6.1f} x FK)")
    print(f"control period Ts = {TS * 1e3:.0f} ms: the controller's step takes "
          f"{100 * t_gen / TS:.2f} % of it")


if __name__ == "__main__":
    main()
