"""Damped least-squares inverse kinematics of the arm on a MuJoCo model (site pose targets)."""

from __future__ import annotations

import mujoco
import numpy as np

ERR_IK_FAILED = (
    "inverse kinematics did not converge for target position {pos} (residual {res:.2e}); "
    "the pose may be out of the Piper's reach or joint limits"
)


def orientation_error(target_mat: np.ndarray, current_mat: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame) turning ``current_mat`` into ``target_mat``."""
    err = np.empty(3)
    q_t, q_c = np.empty(4), np.empty(4)
    mujoco.mju_mat2Quat(q_t, np.ascontiguousarray(target_mat).ravel())
    mujoco.mju_mat2Quat(q_c, np.ascontiguousarray(current_mat).ravel())
    mujoco.mju_subQuat(err, q_t, q_c)
    # mju_subQuat gives the error in the current frame's coordinates; rotate to world.
    return current_mat @ err


def solve_ik(
    model: mujoco.MjModel,
    site: str,
    target_pos: np.ndarray,
    target_mat: np.ndarray,
    q_init: np.ndarray,
    joint_ids: np.ndarray,
    iters: int = 200,
    tol: float = 1e-6,
    damping: float = 1e-3,
    max_step: float = 0.2,
    data: mujoco.MjData | None = None,
    raise_on_fail: bool = True,
) -> tuple[np.ndarray, float]:
    """Joint angles placing ``site`` at (``target_pos``, ``target_mat``); returns (q, residual)."""
    d = data if data is not None else mujoco.MjData(model)
    sid = model.site(site).id
    qadr = model.jnt_qposadr[joint_ids]
    dadr = model.jnt_dofadr[joint_ids]
    lo, hi = model.jnt_range[joint_ids, 0], model.jnt_range[joint_ids, 1]
    q = np.clip(np.array(q_init, dtype=float), lo, hi)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    res = np.inf
    for _ in range(iters):
        d.qpos[qadr] = q
        mujoco.mj_kinematics(model, d)
        e = np.concatenate(
            [target_pos - d.site_xpos[sid], orientation_error(target_mat, d.site_xmat[sid].reshape(3, 3))]
        )
        res = float(np.linalg.norm(e))
        if res < tol:
            break
        mujoco.mj_comPos(model, d)
        mujoco.mj_jacSite(model, d, jacp, jacr, sid)
        J = np.vstack([jacp[:, dadr], jacr[:, dadr]])
        dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), e)
        n = np.linalg.norm(dq)
        if n > max_step:
            dq *= max_step / n
        q = np.clip(q + dq, lo, hi)
    if raise_on_fail and res > 1e-4:
        raise RuntimeError(ERR_IK_FAILED.format(pos=np.round(target_pos, 4).tolist(), res=res))
    return q, res
