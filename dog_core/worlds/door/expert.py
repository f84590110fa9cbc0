"""The door's scripted behaviour policy: a phase controller for gymnasium-robotics' AdroitHandDoor-v1.

D4RL's door data (human demonstrations) cannot be downloaded here, so the offline data comes from
this controller (`datasets.py`). It reads the simulation's state (privileged: joint velocities,
the door's pose) and acts only through the env's action, as a human teleoperator would.

    env = make_door_env(); obs, _ = env.reset(seed=s)
    ex = DoorExpert(env.unwrapped)
    ex.reset(obs, rng=np.random.default_rng(s), plan="open")       # or ("open_to", 0.8), ...
    for t in range(200):
        obs, *_ = env.step(ex.act(obs))

Recipe: approach -> descend -> close (grasp the horizontal lever, palm down, 12 cm from the pivot)
-> turn (the grasp frame rotated with the lever about the latch axis, with a 0.8 rad lead so the
arm pushes through the latch's friction; the forearm roll follows) -> pull (the grasp frame
carried along the door's hinge circle with a lead; the latch kept >= 1.4 rad while the hinge is
under 0.4 so the bolt clears the jamb) -> release (fingers open, back off along the door normal)
-> pre / pre2 (the palm rolled to face +x, round the door's free edge, aiming at where the
swinging door will stop) -> in / hook (the palm against the free edge, fingers curled round it)
-> sweep (the contact point carried along the free edge's circle) -> hold. Other plans stop or
branch on the way: open to an angle (a velocity-limited pull, held with the lever or the edge),
open then close (pushed back from the front), turn the latch only, reach and stop, idle, wander.
Per-episode noise varies rates, grasp points and timing; OU noise moves the joint targets.
"""

from __future__ import annotations

import numpy as np

from dog_core.worlds.door.expert_kinematics import DT, RP0, ExpertKinematics, _Ry, parse_plan


class DoorExpert(ExpertKinematics):
    """Phase controller for AdroitHandDoor-v1 (see the module docstring)."""

    DEFAULTS = dict(
        LX=0.12,  # grasp point along the lever from the pivot (m)
        APP_DZ=0.05,  # pre-grasp height above the lever
        GDEPTH=0.0,
        GRIP_LO=0.02,
        GRIP_HI=0.04,  # hand-to-lever distance: full lead below LO, no lead above HI       # grasp-site target below the lever axis (deeper grasp)
        LEAD=0.8,  # latch lead while turning (rad)
        PHIMAX=1.5,  # latch target while turning / pulling
        TURN_SCALE=0.4,  # rate scale during the turn
        TLEAD=0.2,  # hinge lead while pulling with the lever (rad)
        PLEAD=0.4,  # latch lead while pulling (keeps the bolt clear)
        RELATCH=1.27,  # below this latch angle (and hinge < 0.4) stop pulling and re-press
        PHIEND=0.3,  # latch relaxes toward this once hinge > 0.4
        TH_SW=0.6,  # hinge angle at which the lever is let go (open / big open_to)
        VSTOP=0.3,
        PULL_MAX=1.0,  # open_to targets up to this are done with the lever only ...
        LEVER_MAX=0.9,  # ... held at most this far open
        SLOW_ZONE=0.25,  # open_to: lead shrinks within this distance of the target
        HOLD_BIAS=0.03,
        COAST_MARGIN=0.15,
        COAST_K=1.0,
        WMAX=2.5,
        WACC=8.0,
        CLEAD=0.06,
        CLEAD_SW=0.05,
        WMAX_SW=2.5,
        WACC_SW=4.0,  # controlled-plan hinge reference   # hold the lever slightly past the target (friction)    # open_to targets up to this are done with the lever only
        REL_D=0.12,
        REL_T=8,
        REL_WAIT=3,
        A1=(0.16, 0.10),
        A1X=0.05,
        A1N0=0.10,
        A1N0_C=0.25,
        A1G=0.06,
        A2=(0.10, -0.07),
        A2X=0.0,
        PFING=0,
        CSWFING=0,  # via points relative to the free edge: (radial, normal)
        TOL1=0.07,
        TOL2=0.05,
        PRED=1.0,  # use predicted stopping angle of the swinging door for via points
        SW_R=0.56,  # radius of the free edge from the hinge
        SW_LEAD=0.25,  # hinge lead while sweeping
        SW_ROLL=-1.4,
        SW_WROT=0.3,
        SW_BACK=0.015,
        SW_DZ=0.0,
        SW_DZ_C=-0.09,
        YMIN=-0.42,
        GOAL=1.57,
        RATE_SLIDE=0.02,
        RATE_ARM=0.05,
        RATE_ROLL=0.2,
        RATE_WR=0.1,
        ACC=0.25,
        IK_ITERS=3,
        AFF=1.0,
    )

    # ------------------------------------------------------------------ episode
    def reset(self, obs=None, rng=None, plan="open", noise=1.0):
        """obs: first observation (unused except for sanity), rng: np.random.Generator,
        plan: see parse_plan(); noise: 0 = deterministic, 1 = default variability."""
        d = self.d
        self.rng = rng if rng is not None else np.random.default_rng()
        self.plan = parse_plan(plan)
        self.noise = float(noise)
        self.p = p = dict(self.base)
        r = self.rng
        nz = self.noise
        # --- per-episode variability
        s = 1.0 + nz * r.uniform(-0.15, 0.15)
        for k in ("RATE_SLIDE", "RATE_ARM", "RATE_ROLL", "RATE_WR"):
            p[k] = p[k] * s
        p["LX"] += nz * r.uniform(-0.008, 0.008)
        p["APP_DZ"] += nz * r.uniform(-0.01, 0.015)
        p["TLEAD"] *= 1.0 + nz * r.uniform(-0.2, 0.2)
        p["SW_LEAD"] *= 1.0 + nz * r.uniform(-0.2, 0.2)
        p["A1"] = np.array(p["A1"]) + nz * r.uniform(-0.01, 0.01, 2)
        p["A2"] = np.array(p["A2"]) + nz * r.uniform(-0.01, 0.01, 2)
        self.f_pfing = [self.f_open, self.f_pre, self.f_close][int(p["PFING"])]
        self.f_csw = [self.f_open, self.f_pre, self.f_close][int(p["CSWFING"])]
        self.delay = int(r.integers(0, 9)) if nz > 0 else 0
        self.pause_close = int(r.integers(0, 4)) if nz > 0 else 0
        self.sig_q = nz * np.array([0.002, 0.004, 0.004, 0.008, 0.008, 0.008])
        self.sig_f = nz * 0.03
        self.ou = np.zeros(6)
        self.ouf = np.zeros(22)
        # --- geometry of this door (fixed per episode)
        self._H = d.xanchor[self.hinge_q].copy()
        # latch origin relative to the hinge, door at 0: door body (frame+0.29), hinge at +0.31, latch at -0.15,-0.025
        self._latch_off = np.array([-0.46, 0.0, -0.025])
        self._zc = d.xpos[self.door_b][2]
        # --- controller state
        self.sd.qpos[:] = d.qpos
        self.sd.qvel[:] = 0
        self.q = d.qpos[:6].copy()
        self.q_home = self.q.copy()
        self.v = np.zeros(6)
        self.stall = 0
        self.t = 0
        self.phi_cmd = 0.0
        self.h_ref = 0.0
        self.h_vel = 0.0
        self.hold_q = None
        self.fing = self.f_open.copy()
        self.tpos = self.grasp_pos().copy()
        k = self.plan["kind"]
        a = self.plan.get("angle")
        self.goal = 1.57
        self.pull_target = p["TH_SW"]
        self.after_pull = "release"
        self.controlled = k != "open"  # controlled (no-fling) lever pull
        self.coast = False
        self.w_rel = p["WMAX"]
        self.csweep = k != "open"  # velocity-limited sweep toward self.goal
        self.latch_goal = p["PHIMAX"]
        if k == "open":
            pass
        elif k == "open_to":
            self.goal = float(np.clip(a if a is not None else 1.0, 0.05, 1.55))
            if self.goal <= p["PULL_MAX"]:
                self.pull_target = min(self.goal, p["LEVER_MAX"])
                self.after_pull = "hold_lever"
            else:
                # pull with the lever at a chosen speed, let go at TH_SW and let the door coast
                # to about goal - COAST_MARGIN, then sweep the rest with the palm
                self.coast = True
                D = max(self.goal - p["COAST_MARGIN"] - p["TH_SW"], 0.05)
                ws = np.linspace(0.2, 4.0, 200)
                cs = p["COAST_K"] * 1.09 * (ws - 2.0 * np.log1p(ws / 2.0))
                self.w_rel = float(np.interp(D, cs, ws))
        elif k == "open_then_close":
            self.goal = float(np.clip(a if a is not None else 1.5, 0.1, 1.55))
            self.hold_steps = int(r.integers(3, 20)) if nz > 0 else 8
            if self.goal <= p["PULL_MAX"]:
                self.pull_target = self.goal
                self.after_pull = "hold_lever"
        elif k == "latch":
            self.latch_goal = float(np.clip(a if a is not None else r.uniform(0.5, 1.5), 0.2, 1.6))
            self.hold_steps = int(r.integers(10, 60))
        elif k == "reach":
            self.reach_close = bool(r.random() < 0.5)
            self.hold_steps = int(r.integers(20, 120))
        elif k in ("idle", "wander"):
            pass
        else:
            raise ValueError(f"unknown plan kind {k}")
        self.phase = "start"
        self.tph = 0
        self.wp = None
        self.phase_log = []

    def _set(self, ph):
        self.phase = ph
        self.tph = 0
        self.phase_log.append((self.t, ph))

    # ------------------------------------------------------------------ main step
    def act(self, obs=None):
        d, p = self.d, self.p
        hinge = float(d.qpos[self.hinge_q])
        latch = float(d.qpos[self.latch_q])
        w = float(d.qvel[self.hinge_v])
        kind = self.plan["kind"]
        ph = self.phase
        cur = self.grasp_pos()
        fing = self.f_open
        wrot = 0.3
        tmat = RP0
        tpos = cur
        rate_scale = 1.0
        H, u, nf = self._door(hinge)

        # ---------------- start / delay
        if ph == "start":
            tpos, tmat, fing = self.tpos, None, self.f_open
            if self.tph >= self.delay:
                if kind == "idle":
                    self._set("idle")
                elif kind == "wander":
                    self._set("goto")
                else:
                    self._set("approach")
            ph = self.phase

        # ---------------- lever phases
        if ph in ("approach", "descend", "close", "turn", "pull", "hold_lever", "close_lever", "unturn", "hold_latch"):
            l_cmd, h_cmd = latch, hinge
            fing = self.f_close
            dhl = np.linalg.norm(cur - self._lever(hinge, latch, p["LX"]))
            g = float(np.clip((p["GRIP_HI"] - dhl) / (p["GRIP_HI"] - p["GRIP_LO"]), 0.0, 1.0))
            self.grip = g
            if ph == "turn":
                l_cmd = min(latch + p["LEAD"] * g, self.latch_goal)
                rate_scale = p["TURN_SCALE"]
            elif ph == "pull":
                lead = p["TLEAD"] * g
                if self.coast:
                    href = self._ref(hinge, 1.57, g, self.w_rel)
                    h_cmd = href + p["CLEAD"] * g
                elif self.controlled:  # no fling: follow a velocity-limited reference
                    href = self._ref(hinge, self.pull_target, g)
                    h_cmd = min(href + p["CLEAD"] * g, self.pull_target + 0.03)
                else:
                    h_cmd = min(hinge + lead, self.pull_target + 0.03)
                if latch < p["RELATCH"] and hinge < 0.4:
                    h_cmd = max(hinge - 0.03, 0.0)
                if hinge > 0.4 and self.after_pull == "release" and not self.controlled:
                    self.phi_cmd = max(self.phi_cmd - 0.03, p["PHIEND"])
                elif hinge > 0.4:
                    self.phi_cmd = latch
                else:
                    self.phi_cmd = float(np.clip(latch + p["PLEAD"], 1.4, p["PHIMAX"]))
                l_cmd = self.phi_cmd
            elif ph == "hold_lever":
                h_cmd = self.pull_target + p["HOLD_BIAS"]
                if hinge < 0.45:
                    l_cmd = float(np.clip(latch + 0.2, 1.4, p["PHIMAX"]))
            elif ph == "close_lever":
                h_cmd = max(hinge - p["TLEAD"], -0.05)
                if hinge < 0.45:
                    l_cmd = float(np.clip(latch + p["PLEAD"], 1.4, p["PHIMAX"]))
            elif ph == "unturn":
                l_cmd = max(latch - 0.3, 0.0)
                h_cmd = 0.0
            elif ph == "hold_latch":
                l_cmd = self.latch_goal
                h_cmd = 0.0
            lx = p["LX"]
            tpos = self._lever(h_cmd, l_cmd, lx)
            tmat = _Ry(l_cmd) @ RP0
            err = np.linalg.norm(cur - tpos)
            if ph == "approach":
                fing = self.f_pre
                tpos = tpos + np.array([0, 0, p["APP_DZ"]])
                if np.linalg.norm(cur - tpos) < 0.025 or self.tph > 40:
                    self._set("descend")
            elif ph == "descend":
                fing = self.f_pre
                if err < 0.015 or self.tph > 15:
                    if kind == "reach" and not self.reach_close:
                        self._set("hold_still")
                    else:
                        self._set("close")
            elif ph == "close":
                if self.tph > 8 + self.pause_close:
                    if kind == "reach":
                        self._set("hold_still")
                    else:
                        self._set("turn")
            elif ph == "turn":
                if kind == "latch":
                    if latch > self.latch_goal - 0.05 or self.tph > 30:
                        self._set("hold_latch")
                elif latch > 1.28 or self.tph > 25:
                    self._set("pull")
                    self.phi_cmd = latch
                    self.h_ref, self.h_vel = hinge, 0.0
            elif ph == "pull":
                if hinge > 0.4 and abs(w) < 0.05:
                    self.stall += 1
                else:
                    self.stall = 0
                tgt = self.pull_target
                if self.coast:
                    done = hinge > tgt or self.stall > 4
                elif self.after_pull == "release" and not self.controlled:
                    done = (hinge > tgt - 0.04 and abs(w) < p["VSTOP"]) or hinge > tgt + 0.1 or self.stall > 4
                elif self.after_pull == "release":
                    done = (hinge > tgt - 0.05 and abs(w) < 0.1) or self.stall > 4
                else:
                    done = hinge > tgt - 0.03 or (self.stall > 4)
                if done:
                    if self.after_pull == "release":
                        self._set("release")
                        self.rel_pos = cur.copy()
                        self.rel_mat = d.xmat[self.palm_b].reshape(3, 3).copy()
                    else:
                        self._set("hold_lever")
            elif ph == "hold_lever":
                if kind == "open_then_close" and self.tph > self.hold_steps:
                    self._set("close_lever")
            elif ph == "close_lever":
                if hinge < 0.02 and self.tph > 5:
                    self._set("unturn")
            elif ph == "unturn":
                if latch < 0.1 or self.tph > 30:
                    self._set("retreat")
            elif ph == "hold_latch":
                if self.tph > self.hold_steps:
                    self._set("unturn" if self.rng.random() < 0.6 else "retreat")

        # ---------------- free-edge phases (behind the door)
        elif ph in ("release", "pre", "pre2", "in", "hook", "sweep", "hold_edge"):
            wrot = p["SW_WROT"]
            tmat = _Ry(p["SW_ROLL"]) @ RP0
            zc = self._zc + (p["SW_DZ_C"] if self.csweep else p["SW_DZ"])
            edge = H + p["SW_R"] * u
            wp_ = max(w, 0.0)
            th_pred = min(hinge + wp_ * wp_ / (2 * (2.0 + wp_) / 1.09) * p["PRED"], 1.57)
            th_pred = min(th_pred, self.goal) if kind != "open" else th_pred
            up = np.array([-np.cos(th_pred), -np.sin(th_pred), 0.0])
            nfp = np.array([np.sin(th_pred), -np.cos(th_pred), 0.0])
            edge_p = H + p["SW_R"] * up
            if ph == "release":
                slow = self.controlled and not self.coast
                k = max(self.tph - p["REL_WAIT"] - (4 if slow else 0), 0)
                base = self._lever(hinge, latch, p["LX"]) if self.coast else self.rel_pos
                tpos = base + nf * min(0.03 * k, p["REL_D"])
                tmat = self.rel_mat
                if self.tph >= p["REL_T"] + (4 if slow else 0):
                    self._set("pre")
            elif ph == "pre":
                fing = self.f_pfing
                rho1 = p["A1"][0] + p["A1X"] * max(th_pred - 0.6, 0.0)
                rc = np.dot(cur - edge_p, up)
                nu1 = p["A1"][1] if rc > rho1 - p["A1G"] else (p["A1N0"] if not self.controlled else p["A1N0_C"])
                tpos = edge_p + rho1 * up + nu1 * nfp
                if (np.linalg.norm(cur[:2] - tpos[:2]) < p["TOL1"] and nu1 == p["A1"][1]) or self.tph > 30:
                    self._set("pre2")
            elif ph == "pre2":
                fing = self.f_pfing
                tpos = edge_p + (p["A2"][0] + p["A2X"] * np.sin(th_pred)) * up + p["A2"][1] * nfp
                if np.linalg.norm(cur[:2] - tpos[:2]) < p["TOL2"] or self.tph > 20:
                    self._set("in")
            elif ph == "in":
                fing = self.f_pfing
                tpos = edge.copy()
                if np.dot(cur - H, u) < 0.62 or self.tph > 8:
                    self._set("hook")
            elif ph == "hook":
                tpos = edge.copy()
                fing = self.f_hook if not self.csweep else self.f_csw
                if self.tph > 3:
                    self._set("sweep")
                    self.h_ref, self.h_vel = hinge, max(w, 0.0)
            elif ph == "sweep":
                fing = self.f_hook if not self.csweep else self.f_csw
                pn = -d.xmat[self.palm_b].reshape(3, 3)[:, 1]  # palm outward normal
                if self.csweep:
                    h_cmd = min(
                        self._ref(hinge, self.goal, 1.0, p["WMAX_SW"], p["WACC_SW"]) + p["CLEAD_SW"], self.goal + 0.02
                    )
                    back = p["SW_BACK"]
                else:
                    h_cmd = min(hinge + p["SW_LEAD"], self.goal)
                    back = 0.0
                tpos = H + p["SW_R"] * np.array([-np.cos(h_cmd), -np.sin(h_cmd), 0.0]) - back * pn
                if kind != "open" and hinge > self.goal - 0.03:
                    self._set("hold_edge")
            elif ph == "hold_edge":
                fing = self.f_csw
                h_cmd = self.goal if kind == "open_to" else hinge
                pn = -d.xmat[self.palm_b].reshape(3, 3)[:, 1]
                tpos = H + p["SW_R"] * np.array([-np.cos(h_cmd), -np.sin(h_cmd), 0.0]) - p["SW_BACK"] * pn
                if kind == "open_then_close" and self.tph > self.hold_steps:
                    self._set("close_pre")
            tpos = tpos.copy()
            tpos[1] = max(tpos[1], p["YMIN"])
            if ph != "release":
                tpos[2] = zc

        # ---------------- close a wide-open door from the front (open_then_close, big angle)
        elif ph in ("close_pre", "close_pre2", "close_push"):
            fing = self.f_close
            zc = self._zc
            edge = H + p["SW_R"] * u
            tmat = RP0
            wrot = 0.15
            if ph == "close_pre":  # back off behind/below the free edge
                tpos = edge + np.array([-0.05, -0.2, 0.0])
                tmat = _Ry(p["SW_ROLL"]) @ RP0
                if np.linalg.norm(cur[:2] - tpos[:2]) < 0.06 or self.tph > 25:
                    self._set("close_pre2")
            elif ph == "close_pre2":  # in front of the door face, near the edge
                tpos = H + 0.5 * u + nf * 0.12
                if np.linalg.norm(cur[:2] - tpos[:2]) < 0.05 or self.tph > 25:
                    self._set("close_push")
            elif ph == "close_push":
                h_cmd = max(hinge - p["SW_LEAD"], -0.05)
                hu = np.array([-np.cos(h_cmd), -np.sin(h_cmd), 0.0])
                hn = np.array([np.sin(h_cmd), -np.cos(h_cmd), 0.0])
                tpos = H + 0.45 * hu + hn * 0.06
                if hinge < 0.02 and self.tph > 5:
                    self._set("retreat")
            tpos = tpos.copy()
            tpos[1] = max(tpos[1], p["YMIN"])
            tpos[2] = zc

        # ---------------- misc
        elif ph == "hold_still":
            fing = self.f_close if (kind == "reach" and self.reach_close) else self.f_pre
            tpos, tmat = self.tpos, None
            if kind == "reach" and self.tph > self.hold_steps:
                self._set("retreat" if self.rng.random() < 0.5 else "hold_forever")
        elif ph == "hold_forever":
            fing = self.fing
            tpos, tmat = self.tpos, None
        elif ph == "retreat":
            fing = self.f_open
            if self.wp is None or self.tph == 0:
                self.wp = cur + np.array([0.0, -0.12, 0.04]) + (self.rng.uniform(-0.05, 0.05, 3) if self.noise else 0)
            tpos, tmat, wrot = self.wp, RP0, 0.1
            if self.tph > 40:
                self._set("hold_forever")
        elif ph == "idle":
            fing = self.f_open
            tpos, tmat = self.tpos, None
        elif ph == "goto":
            if self.tph == 0 or self.wp is None:
                self.wp = self._random_target()
            tpos, tmat, fing, dur = self.wp
            wrot = 0.2
            if self.tph > dur:
                self.wp = None
                self._set("goto")

        # ---------------- IK + rate limiting + noise
        qn = self._ik(self.q, tpos, tmat, wrot, p["IK_ITERS"])
        rl = np.array([p["RATE_SLIDE"], p["RATE_ARM"], p["RATE_ARM"], p["RATE_ROLL"], p["RATE_WR"], p["RATE_WR"]])
        rl = rl * rate_scale
        e = qn - self.q
        if self.phase in self.SMOOTH or ph in self.SMOOTH:
            al = rl * p["ACC"]
            vdes = np.sign(e) * np.minimum(rl, np.sqrt(2 * al * np.abs(e)))
            dq = np.clip(vdes, self.v - al, self.v + al)
        else:
            dq = np.clip(e, -rl, rl)
        acc = (dq - self.v) / (DT * DT)
        self.v = dq
        self.q = self.q + dq
        if self.noise > 0:
            self.ou = 0.9 * self.ou + self.rng.normal(0, 1, 6) * self.sig_q
            self.ouf = 0.9 * self.ouf + self.rng.normal(0, 1, 22) * self.sig_f
        qc = np.clip(self.q + self.ou, self.lo, self.hi)
        ctrl = np.empty(28)
        smooth = self.phase in self.SMOOTH or ph in self.SMOOTH
        ctrl[:6] = self._arm_ctrl(qc, dq / DT, acc if smooth else None)
        ctrl[6:] = np.clip(fing + self.ouf, self.f_lo, self.f_hi)
        self.fing = fing
        if ph not in ("hold_still", "idle", "hold_forever", "start"):
            self.tpos = np.asarray(tpos, float).copy()
        self.tph += 1
        self.t += 1
        return np.clip((ctrl - self.amean) / self.arng, -1.0, 1.0)
