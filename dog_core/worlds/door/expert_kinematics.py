"""The door expert's kinematics: where the lever and the door's free edge are, inverse kinematics of
the palm's grasp frame on a scratch copy of the model, and the arm's joint-target law.

Why a module of its own: the phase controller (`expert.py`) decides where the grasp frame should
be; this part says how to get it there. Everything runs on a private `MjData` (`sd`): the env's
own data is only read, and the controller acts on the simulation only through its action.
"""

from __future__ import annotations

import mujoco
import numpy as np

GRASP_LOCAL = np.array([0.007, -0.05, 0.07])  # S_grasp site in the palm body frame
RP0 = np.array([[-1.0, 0, 0], [0, 0, 1], [0, 1, 0]])  # palm frame: palm down, fingers +y

DT = 0.01  # env step (frame_skip 5 x 0.002)


def _Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _rot_err(R, Rd):
    return 0.5 * (np.cross(R[:, 0], Rd[:, 0]) + np.cross(R[:, 1], Rd[:, 1]) + np.cross(R[:, 2], Rd[:, 2]))


BEHAVIOURS = ("open", "open_to", "open_then_close", "idle", "wander", "reach", "latch")
"""What a scripted episode does (`sample_plan` draws one per episode, with `PLAN_WEIGHTS`)."""
PLAN_WEIGHTS = (0.3, 0.25, 0.1, 0.05, 0.1, 0.1, 0.1)


def parse_plan(plan):
    """Accepts 'open', 'idle', 'wander', 'reach', 'latch', 'open_to:0.8', ('open_to', 0.8),
    {'kind': 'open_to', 'angle': 0.8}, ('open_then_close', 0.6), ('latch', 1.2) ..."""
    if plan is None:
        return {"kind": "open"}
    if isinstance(plan, dict):
        p = dict(plan)
        p.setdefault("kind", "open")
        return p
    if isinstance(plan, str):
        if ":" in plan:
            k, a = plan.split(":", 1)
            return {"kind": k, "angle": float(a)}
        return {"kind": plan}
    if isinstance(plan, (tuple, list)):
        p = {"kind": plan[0]}
        if len(plan) > 1 and plan[1] is not None:
            p["angle"] = float(plan[1])
        return p
    raise ValueError(f"bad plan {plan!r}")


def sample_plan(rng, weights=None):
    """Random plan mix for data generation."""
    kinds = BEHAVIOURS
    w = np.array(weights if weights is not None else PLAN_WEIGHTS, float)
    k = kinds[rng.choice(len(kinds), p=w / w.sum())]
    if k == "open_to":
        return {"kind": k, "angle": float(rng.uniform(0.2, 1.5))}
    if k == "open_then_close":
        return {"kind": k, "angle": float(rng.choice([rng.uniform(0.3, 0.7), 1.5]))}
    if k == "latch":
        return {"kind": k, "angle": float(rng.uniform(0.5, 1.5))}
    return {"kind": k}


# ----------------------------------------------------------------------------- expert


class ExpertKinematics:
    """The door's geometry and the arm's inverse kinematics and control law, for `DoorExpert`."""

    KX = np.array([600.0, 600.0, 600.0, 400.0])  # extra stiffness on the 4 arm joints
    KD = np.array([68.0, 9.0, 9.0, 0.0])  # extra damping (measured qvel)
    KXW = 10.0  # extra stiffness on the 2 wrist joints
    SMOOTH = ("approach", "release", "pre", "pre2", "in", "retreat", "goto", "close_pre", "close_pre2")

    def __init__(self, env_unwrapped, **params):
        u = env_unwrapped
        self.u = u
        self.m = u.model
        self.d = u.data
        m = self.m
        self.sd = mujoco.MjData(m)  # scratch data for IK: never the env's data
        self.palm_b = m.body("palm").id
        self.door_b = m.body("door").id
        self.latch_b = m.body("latch").id
        self.hinge_q = m.jnt_qposadr[m.joint("door_hinge").id]
        self.latch_q = m.jnt_qposadr[m.joint("latch").id]
        self.hinge_v = m.jnt_dofadr[m.joint("door_hinge").id]
        self.lo = m.jnt_range[:6, 0].copy()
        self.hi = m.jnt_range[:6, 1].copy()
        self.amean = np.asarray(u.act_mean).copy()
        self.arng = np.asarray(u.act_rng).copy()
        self.jp = np.zeros((3, m.nv))
        self.jr = np.zeros((3, m.nv))
        self.base = dict(self.DEFAULTS)
        self.base.update(params)
        lo, hi = m.actuator_ctrlrange[6:, 0], m.actuator_ctrlrange[6:, 1]
        self.f_lo, self.f_hi = lo, hi
        self.f_open = np.clip(np.zeros(22), lo, hi)
        self.f_pre = self.f_open.copy()
        for j0 in (0, 4, 8, 13):  # FF, MF, RF (J3 first), LF (J4, J3 first) -> flex J2,J1,J0
            self.f_pre[j0 + 1 : j0 + 4] = (0.6, 0.4, 0.4)
        self.f_close = (self.amean + 0.9 * self.arng)[6:]
        self.f_hook = self.f_close.copy()
        self.reset(None, np.random.default_rng(0), "open", noise=0.0)

    # ------------------------------------------------------------------ geometry
    def _door(self, hinge):
        H = self._H
        u = np.array([-np.cos(hinge), -np.sin(hinge), 0.0])  # hinge -> free edge
        nf = np.array([np.sin(hinge), -np.cos(hinge), 0.0])  # door front normal (toward hand)
        return H, u, nf

    def _lever(self, hinge, latch, lx):
        """World pose of the grasp point on the lever and the grasp orientation."""
        Rd = _Rz(hinge)
        Rl = Rd @ _Ry(latch)
        L = self._H + Rd @ self._latch_off
        return L + Rl @ np.array([lx, -0.15, -self.p["GDEPTH"]])

    # ------------------------------------------------------------------ low level
    def _fk(self, q6):
        sd = self.sd
        sd.qpos[:6] = q6
        mujoco.mj_kinematics(self.m, sd)
        mujoco.mj_comPos(self.m, sd)

    def _ik(self, q6, tpos, tmat, wrot, iters):
        m, sd = self.m, self.sd
        q = q6.copy()
        for _ in range(iters):
            self._fk(q)
            R = sd.xmat[self.palm_b].reshape(3, 3)
            p = sd.xpos[self.palm_b] + R @ GRASP_LOCAL
            mujoco.mj_jac(m, sd, self.jp, self.jr, p, self.palm_b)
            ep = tpos - p
            if tmat is not None and wrot > 0:
                J = np.vstack([self.jp[:, :6], wrot * self.jr[:, :6]])
                e = np.concatenate([ep, wrot * _rot_err(R, tmat)])
            else:
                J = self.jp[:, :6]
                e = ep
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-3 * np.eye(J.shape[0]), e)
            q = np.clip(q + dq, self.lo, self.hi)
        return q

    MFF = np.array([4.9, 0.55, 0.55, 0.011])  # diagonal inertia for acceleration feed-forward

    def _arm_ctrl(self, q6, v6, a6=None):
        d = self.d
        q, qd = d.qpos[:6], d.qvel[:6]
        c = np.zeros(6)
        c[:4] = (
            d.qfrc_bias[:4] + 200.0 * q6[:4] + self.KX * (q6[:4] - q[:4]) + 20.0 * v6[:4] + self.KD * (v6[:4] - qd[:4])
        ) / 500.0
        if a6 is not None:
            c[:4] += self.p["AFF"] * self.MFF * a6[:4] / 500.0
        c[4:6] = q6[4:6] + (d.qfrc_bias[4:6] + self.KXW * (q6[4:6] - q[4:6]) + 0.5 * v6[4:6]) / 10.0
        return c

    def grasp_pos(self):
        R = self.d.xmat[self.palm_b].reshape(3, 3)
        return self.d.xpos[self.palm_b] + R @ GRASP_LOCAL

    def _ref(self, hinge, target, g, wmax=None, wacc=None):
        """Velocity/acceleration-limited hinge reference toward target (controlled plans)."""
        p = self.p
        e = target - self.h_ref
        wmax = p["WMAX"] if wmax is None else wmax
        wacc = p["WACC"] if wacc is None else wacc
        vmax = wmax * g
        v = np.sign(e) * min(vmax, np.sqrt(2 * wacc * abs(e)))
        v = float(np.clip(v, self.h_vel - wacc * DT, self.h_vel + wacc * DT))
        self.h_vel = v
        self.h_ref = float(np.clip(self.h_ref + v * DT, hinge - 0.2, hinge + 0.15))
        return self.h_ref

    # ------------------------------------------------------------------ wander targets
    def _random_target(self):
        r = self.rng
        hs = self.d.site_xpos[self.u.handle_site_id]
        yface = self._H[1] - 0.05  # door front face at hinge 0
        if r.random() < 0.4:  # near the handle, not grasping it
            off = r.uniform([-0.12, -0.18, -0.06], [0.12, -0.07, 0.12])
            tp = hs + off
        else:
            tp = np.array([r.uniform(-0.3, 0.35), r.uniform(-0.4, yface - 0.2), r.uniform(0.1, 0.45)])
        tp[1] = min(tp[1], yface - 0.16)
        roll = r.uniform(-0.9, 1.3)
        tm = _Ry(roll) @ RP0
        fing = [self.f_open, self.f_pre, self.f_close][r.integers(0, 3)]
        if r.random() < 0.3:
            fing = self.f_lo + r.random(22) * (self.f_hi - self.f_lo) * 0.8
        return tp, tm, np.array(fing), int(r.integers(15, 45))
