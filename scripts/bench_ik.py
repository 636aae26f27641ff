"""Benchmark the arm's damped-least-squares IK (`ArmKinematics.solve`) against the same iteration written with
plain numpy calls (np.linalg.solve, np.clip, np.linalg.norm), measured in the same run on the same targets.

Targets: the palm pose at random arm configurations (reachable) and, one in five, one moved 1.5 m away
(unreachable: every restart runs its full iteration budget, as the skill's rejected hypotheses do). Each
solve starts from the middle of the joint range with 4 random restarts, as the skill's first solve of a
hypothesis does. Prints the times, their ratio and whether the two give the same joint angles bit for bit.

    python scripts/bench_ik.py [--targets 200] [--hand armar] [--seed 0]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from taskgrasp_skill.hands import get_hand
from taskgrasp_skill.kinematics import ArmKinematics, IKResult


def reference_solve(arm: ArmKinematics, base_T_palm: np.ndarray, q_init: np.ndarray, max_iter: int = 150,
                    damping: float = 1e-3, pos_tol: float = 1e-3, rot_tol: float = 1e-2, restarts: int = 4,
                    seed: int = 0) -> IKResult:
    """The baseline: `ArmKinematics.solve`'s algorithm in the plain numpy calls."""
    target = pin.SE3(base_T_palm[:3, :3], base_T_palm[:3, 3])
    rng = np.random.default_rng(seed)
    best = None
    for q in [q_init] + [rng.uniform(arm.lower, arm.upper) for _ in range(restarts)]:
        q = q.copy()
        for it in range(max_iter):
            pin.framesForwardKinematics(arm.model, arm.data, q)
            err = pin.log6(arm.data.oMf[arm.palm].actInv(target)).vector
            pe, re = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
            if pe < pos_tol and re < rot_tol:
                break
            J = pin.computeFrameJacobian(arm.model, arm.data, q, arm.palm, pin.ReferenceFrame.LOCAL)
            J = -pin.Jlog6(arm.data.oMf[arm.palm].actInv(target)) @ J
            dq = -J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err)
            q = np.clip(q + np.clip(dq, -0.3, 0.3), arm.lower, arm.upper)
        res = IKResult(q, pe < pos_tol and re < rot_tol, pe, re, it + 1)
        if res.success:
            return res
        if best is None or pe + 0.1 * re < best.position_error + 0.1 * best.rotation_error:
            best = res
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--targets", type=int, default=200)
    ap.add_argument("--hand", default="armar", choices=["sdh", "armar"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    arm = ArmKinematics(get_hand(args.hand))
    rng = np.random.default_rng(args.seed)
    q_mid = 0.5 * (arm.lower + arm.upper)
    targets = []
    for i in range(args.targets):
        T = arm.palm_pose(rng.uniform(arm.lower, arm.upper))
        if i % 5 == 4:
            T[:3, 3] += [1.5, 0.0, 0.0]
        targets.append(T)
    times, results = {}, {}
    for name, fn in [("numpy calls", lambda T, s: reference_solve(arm, T, q_mid, seed=s)),
                     ("ArmKinematics.solve", lambda T, s: arm.solve(T, q_mid, seed=s))]:
        t = time.perf_counter()
        results[name] = [fn(T, s) for s, T in enumerate(targets)]
        times[name] = time.perf_counter() - t
    base, ours = times["numpy calls"], times["ArmKinematics.solve"]
    same = all(np.array_equal(a.q, b.q) and a.iterations == b.iterations
               for a, b in zip(results["numpy calls"], results["ArmKinematics.solve"]))
    reached = sum(r.success for r in results["ArmKinematics.solve"])
    print(f"{args.targets} IK solves ({reached} reached), {args.hand} hand on the Panda")
    print(f"  baseline, plain numpy calls: {1e3 * base / args.targets:7.2f} ms a solve")
    print(f"  ArmKinematics.solve:         {1e3 * ours / args.targets:7.2f} ms a solve  ({base / ours:.1f}x)")
    print(f"  same joint angles and iterations bit for bit: {same}")


if __name__ == "__main__":
    main()
