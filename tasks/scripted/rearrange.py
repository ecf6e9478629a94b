"""Scripted privileged oracle for the rearrangement world (single sub-scene, physx_cpu).

It reads privileged state (layout, object, handles, joint positions) and outputs the same 10-D action
a policy does: navigate (turn, drive straight legs between the navigable floor and a piece's front),
open the receptacle if closed (grasp the handle, pull by reversing the base while the arm tracks the
handle), pick (position-only damped least-squares IK with pinocchio, suction grip), carry with the
arm at rest, place (release above the goal) and return the arm to rest.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from tasks import layout
from tasks.layout import wrap_angle
from tasks.world import BASE_YAW_SCALE
from tasks.world.robot import REST_POSES

STANDOFF = {"counter": 0.52, "table": 0.50, "side_table": 0.45, "fridge": 0.55, "cabinet": 0.55}
HANDLE_STANDOFF = {"fridge": 0.62, "cabinet": 0.55}
# The fridge front is the one piece face taller than an arm held ahead at its rest pose: the base
# stops this much farther out than the arm's reach (tasks.world.robot.RestPose.reach).
FRIDGE_ARM_MARGIN = 0.05
TUCKED_ARM = np.array(REST_POSES["tucked"].arm)


class ArmIK:
    def __init__(self, env):
        self.env = env
        robot = env.agent.robot
        self.pm = robot.create_pinocchio_model()
        self.ee = [l.name for l in robot.get_links()].index(env.agent.ee_link_name)
        self.arm = env.arm_idx.cpu().numpy()
        lim = robot.get_qlimits()[0].cpu().numpy()
        self.lo, self.hi = lim[self.arm, 0], lim[self.arm, 1]
        self.lo = np.where(np.isfinite(self.lo), self.lo, -10.0)
        self.hi = np.where(np.isfinite(self.hi), self.hi, 10.0)
        # the posture the IK's null space leans to (the tucked arm, whatever the rest pose): its
        # solutions reach into the fridge and drawer below their frames
        self.posture = TUCKED_ARM
        self.rest = np.array(env.rest_pose.arm)  # the rest pose's joints, where the arm returns

    def fk(self, q):
        self.pm.compute_forward_kinematics(q)
        return self.pm.get_link_pose(self.ee)

    def solve(self, q_full, target, iters=80, tol=0.01, rest_w=0.05):
        q = np.array(q_full, dtype=np.float64)
        for _ in range(iters):
            P = self.fk(q)
            err = np.asarray(target) - P.p
            if np.linalg.norm(err) < tol:
                break
            R = Rotation.from_quat([P.q[1], P.q[2], P.q[3], P.q[0]]).as_matrix()
            J = (R @ self.pm.compute_single_link_local_jacobian(q, self.ee)[:3])[:, self.arm]
            lam = 0.05
            JJt = J @ J.T + lam * lam * np.eye(3)
            dq = J.T @ np.linalg.solve(JJt, err)
            Jp = J.T @ np.linalg.inv(JJt)
            null = (np.eye(7) - Jp @ J) @ (rest_w * (self.posture - q[self.arm]))
            dq = dq + null
            n = np.abs(dq).max()
            if n > 0.2:
                dq *= 0.2 / n
            q[self.arm] = np.clip(q[self.arm] + dq, self.lo, self.hi)
        return q[self.arm], float(np.linalg.norm(np.asarray(target) - self.fk(q).p))


class RearrangeOracle:
    """Call `act()` each step; returns a float32 action [10]. One sub-scene (index 0)."""

    def __init__(self, env):
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.ik = ArmIK(self.env)
        self.reset()

    def reset(self):
        e = self.env
        self.ep = e.current_episodes[0]
        self.lay = e.layouts[0]
        self.plan = []
        rec = self.ep["obj_receptacle"]
        if not bool(e.opened[0]):
            self.plan += [("goto", rec, "handle"), ("open", rec)]
        self.plan += [("goto", rec, "pick"), ("pick", rec), ("goto", self.ep["goal_receptacle"], "place"),
                      ("place", self.ep["goal_receptacle"]), ("rest",)]
        self.step_i = 0
        self.sub = None
        self.last_piece = None
        self.grip = -1.0
        self.t = 0

    # ------------------------------------------------------------------------------------------
    def _state(self):
        e = self.env
        base = e.base_pose[0].cpu().numpy().astype(np.float64)
        q = e.agent.robot.get_qpos()[0].cpu().numpy().astype(np.float64)
        tgt = e.agent.controller.controllers["arm"]._target_qpos[0].cpu().numpy().astype(np.float64)
        return base, q, tgt

    def _arm_toward(self, q_goal, tgt, speed=1.0):
        d = (np.asarray(q_goal) - tgt) / self.env.arm_step  # the action that moves the target there
        return np.clip(d, -speed, speed)

    def _nav(self, base, goal_xy, goal_yaw=None, reverse=False, vmax=0.8):
        """(forward, yaw_rate) normalized; done flag."""
        d = np.asarray(goal_xy) - base[:2]
        dist = float(np.linalg.norm(d))
        if dist > 0.04:
            heading = math.atan2(d[1], d[0])
            if reverse:
                heading = wrap_angle(heading + math.pi)
            err = wrap_angle(heading - base[2])
            if abs(err) > 0.25 and dist > 0.15:
                return 0.0, float(np.clip(2.5 * err / BASE_YAW_SCALE, -1, 1)), False
            v = min(vmax, 1.5 * dist) * (-1 if reverse else 1)
            if dist <= 0.15:
                err = 0.0
            return float(v), float(np.clip(2.0 * err / BASE_YAW_SCALE, -1, 1)), False
        if goal_yaw is None:
            return 0.0, 0.0, True
        err = wrap_angle(goal_yaw - base[2])
        if abs(err) > 0.03:
            return 0.0, float(np.clip(2.5 * err / BASE_YAW_SCALE, -1, 1)), False
        return 0.0, 0.0, True

    def _targets(self, kind, purpose):
        """(pre-approach pose, approach pose) for going to `kind` for `purpose`."""
        lay, e = self.lay, self.env
        p = lay.pieces[kind]
        extra = 0.0
        if purpose == "handle":
            lat = -p.hinge_side * (p.size[1] / 2 - 0.07) if kind == "fridge" else 0.0
            so = HANDLE_STANDOFF[kind]
            if kind == "fridge":
                so = max(so, e.rest_pose.reach + FRIDGE_ARM_MARGIN)
        else:
            if purpose == "pick":
                pos = e.obj.pose.p[0].cpu().numpy()
            else:
                pos = e.goal_pos[0].cpu().numpy()
            c, s = math.cos(p.yaw), math.sin(p.yaw)
            lat = float(-s * (pos[0] - p.x) + c * (pos[1] - p.y))
            if kind == "fridge":
                lat = float(np.clip(lat, -0.05, 0.05)) - p.hinge_side * 0.12
            so = STANDOFF[kind]
            if kind == "cabinet":
                extra = float(e.drawer_qpos[0])
        return layout.pre_approach_pose(lay, kind, lat), layout.approach_pose(lay, kind, lat, standoff=so, extra=extra)

    # ------------------------------------------------------------------------------------------
    def act(self) -> np.ndarray:
        self.t += 1
        base, q, tgt = self._state()
        arm = np.zeros(7)
        fwd = yaw = 0.0
        if self.step_i >= len(self.plan):
            return self._pack(self._arm_toward(self.ik.rest, tgt), 0.0, 0.0)
        task = self.plan[self.step_i]
        if self.sub is None:
            self.sub = {"phase": 0, "t": 0}
        sub = self.sub
        sub["t"] += 1
        op = task[0]
        if op == "goto":
            kind, purpose = task[1], task[2]
            if "legs" not in sub:
                pre, app = self._targets(kind, purpose)
                legs = []
                if self.last_piece is not None:
                    lp_pre = layout.pre_approach_pose(self.lay, self.last_piece, self._last_lat)
                    legs.append(("rev", lp_pre[:2], None))
                legs += [("fwd", pre[:2], None), ("fwd", app[:2], app[2])]
                sub["legs"], sub["lat"] = legs, None
                # remember the lateral for leaving this piece later
                p = self.lay.pieces[kind]
                c, s = math.cos(p.yaw), math.sin(p.yaw)
                sub["lat"] = float(-s * (app[0] - p.x) + c * (app[1] - p.y))
            arm = self._arm_toward(self._carry_arm(), tgt)
            mode, xy, yaw_goal = sub["legs"][0]
            fwd, yaw, done = self._nav(base, xy, yaw_goal, reverse=(mode == "rev"))
            if done:
                sub["legs"].pop(0)
                if not sub["legs"]:
                    self.last_piece, self._last_lat = kind, sub["lat"]
                    self._next()
            return self._pack(arm, fwd, yaw)
        if op == "open":
            return self._open(task[1], base, q, tgt, sub)
        if op == "pick":
            return self._pick(task[1], base, q, tgt, sub)
        if op == "place":
            return self._place(task[1], base, q, tgt, sub)
        if op == "rest":
            return self._pack(self._arm_toward(self.ik.rest, tgt), 0.0, 0.0)
        raise RuntimeError(op)

    def _carry_arm(self) -> np.ndarray:
        """The arm's joint targets while driving: the rest pose, or the tucked arm under a rest pose
        that holds the arm ahead (its forearm catches the fridge's frame and open door, and a reach
        or place started from it runs its wrist into the wall behind a counter or table)."""
        if self.env.rest_pose.reach > 0.0:
            return TUCKED_ARM
        return self.ik.rest

    def _next(self):
        self.step_i += 1
        self.sub = None

    def _pack(self, arm, fwd, yaw):
        a = np.zeros(10, dtype=np.float32)
        a[:7] = arm
        a[7], a[8], a[9] = fwd, yaw, self.grip
        return a

    def _reach(self, target, q, tgt, sub, key, tol=0.025, step=0.04):
        """Servo the ee along a straight line toward `target` (IK on small waypoints from the
        commanded configuration); True once there."""
        qf = q.copy()
        qf[self.ik.arm] = tgt
        ee_cmd = self.ik.fk(qf).p
        ee = self.env.ee_pos[0].cpu().numpy()
        d = np.asarray(target) - ee_cmd
        n = float(np.linalg.norm(d))
        wp = ee_cmd + d * min(1.0, step / max(n, 1e-6))
        qa, err = self.ik.solve(qf, wp, iters=30, tol=0.003)
        sub[key + "_err"] = err
        arm = self._arm_toward(qa, tgt)
        settled = np.abs(q[self.ik.arm] - tgt).max() < 0.03
        there = (n < tol and settled) or float(np.linalg.norm(np.asarray(target) - ee)) < tol * 0.6
        stuck = sub.setdefault(key + "_n", 0)
        sub[key + "_n"] = stuck + 1
        if sub[key + "_n"] > 160:  # cannot get closer: accept where we are
            there = True
        return arm, there

    def _to_rest(self, q, tgt, sub):
        """Servo the ee to its rest position, then finish in joint space; True at rest."""
        if not sub.get("rest_cart"):
            rest = self.env.ee_rest_world()[0].cpu().numpy()
            arm, there = self._reach(rest, q, tgt, sub, "qrest", tol=0.08)
            if there:
                sub["rest_cart"] = True
            return arm, False
        arm = self._arm_toward(self.ik.rest, tgt)
        return arm, bool(np.abs(self.ik.rest - tgt).max() < 1e-3)

    def _front_normal(self, kind):
        p = self.lay.pieces[kind]
        return np.array([math.cos(p.yaw), math.sin(p.yaw), 0.0])

    def _open(self, kind, base, q, tgt, sub):
        e = self.env
        n = self._front_normal(kind)
        if sub["phase"] == 0:  # reach the handle
            h = (e.fridge_handle_pos() if kind == "fridge" else e.drawer_handle_pos())[0].cpu().numpy()
            self.grip = 1.0 if sub["t"] > 2 else -1.0
            arm, there = self._reach(h + 0.05 * n, q, tgt, sub, "qh")
            held = bool(e.holding_fridge[0] if kind == "fridge" else e.holding_drawer[0])
            if held:
                sub["phase"], sub["t"] = 1, 0
            elif there and sub["t"] > 150:
                sub.pop("qh_n", None)
                sub["t"] = 0  # grip off for two steps, then retry
            return self._pack(arm, 0.0, 0.0)
        if sub["phase"] == 1:  # pull
            self.grip = 1.0
            held = bool(e.holding_fridge[0] if kind == "fridge" else e.holding_drawer[0])
            yaw = 0.0
            if kind == "cabinet":
                done = float(e.drawer_qpos[0]) >= 0.47
                fwd = -0.25
                arm = np.zeros(7)
            else:
                done = float(e.fridge_qpos[0]) >= 1.38
                h = e.fridge_handle_pos()[0].cpu().numpy()
                hinge = e.geom.fridge_hinge[0].cpu().numpy()
                sgn = float(e.geom.fridge_sign[0])
                ee = e.ee_pos[0].cpu().numpy()
                r = ee[:2] - hinge[:2]
                rad = float(e.geom.fridge_handle_radius[0])  # stay on the handle's circle
                ang = math.atan2(r[1], r[0]) + sgn * 0.12  # a point ahead of the ee on it
                target = np.array([hinge[0] + rad * math.cos(ang), hinge[1] + rad * math.sin(ang), h[2]])
                qf = q.copy()
                qf[self.ik.arm] = tgt
                ee = e.ee_pos[0].cpu().numpy()
                d = target - self.ik.fk(qf).p
                wp = self.ik.fk(qf).p + d * min(1.0, 0.04 / max(float(np.linalg.norm(d)), 1e-6))
                qa, _ = self.ik.solve(qf, wp, iters=30, tol=0.003)
                arm = self._arm_toward(qa, tgt, speed=0.6)
                rel = h[:2] - base[:2]
                dist = float(np.linalg.norm(rel))
                fwd = -0.2 if dist < 0.65 else (-0.08 if dist < 0.8 else 0.0)  # make room for the arc
                yaw = float(np.clip(1.5 * wrap_angle(math.atan2(rel[1], rel[0]) - base[2]) / BASE_YAW_SCALE, -0.5, 0.5))
            if done or not held:
                sub["phase"], sub["t"] = 2, 0
                self.grip = -1.0
            if sub["t"] > 400:
                sub["phase"], sub["t"] = 2, 0
            return self._pack(arm, fwd, yaw)
        self.grip = -1.0
        arm, at_rest = self._to_rest(q, tgt, sub)
        if at_rest:
            if bool(e.opened[0]) or sub["t"] > 100:
                # reverse to the nav box edge before going on (done by the next goto's first leg)
                self.last_piece = kind
                self._last_lat = self._last_lat if hasattr(self, "_last_lat") else 0.0
                if not bool(e.opened[0]):  # retry once from the start
                    self.plan.insert(self.step_i + 1, ("goto", kind, "handle"))
                    self.plan.insert(self.step_i + 2, ("open", kind))
                    if sum(1 for p in self.plan if p[0] == "open") > 3:
                        self.plan = self.plan[: self.step_i + 1]
                self._next()
        return self._pack(arm, 0.0, 0.0)

    def _pick(self, kind, base, q, tgt, sub):
        e = self.env
        obj = e.obj.pose.p[0].cpu().numpy()
        n = self._front_normal(kind)
        up = np.array([0, 0, 1.0])
        if sub["phase"] <= 1:  # track the object until it is held (it may be nudged), then freeze
            drop = 0.02 * sub.get("retry", 0)  # aim lower after a stalled attempt
            if kind == "cabinet":
                sub["pre"], sub["grasp"] = obj + 0.22 * up - 0.05 * n, obj + (0.09 - drop) * up
            elif kind == "fridge":
                sub["pre"], sub["grasp"] = obj + 0.22 * n + 0.05 * up, obj + (0.07 - drop) * n + 0.04 * up
            else:
                sub["pre"], sub["grasp"] = obj + 0.15 * n + 0.12 * up, obj + 0.06 * n + (0.06 - drop) * up
        pre, grasp = sub["pre"], sub["grasp"]
        if sub["phase"] == 0:
            arm, there = self._reach(pre, q, tgt, sub, "qpre")
            if there:
                sub["phase"], sub["t"] = 1, 0
            return self._pack(arm, 0.0, 0.0)
        if sub["phase"] == 1:
            arm, there = self._reach(grasp, q, tgt, sub, "qg")
            self.grip = 1.0
            if bool(e.holding_obj[0]):
                sub["phase"], sub["t"] = 2, 0
            elif sub["t"] > 90 and sub.get("retry", 0) < 3:  # stalled: aim a little lower
                sub["retry"] = sub.get("retry", 0) + 1
                sub["t"] = 0
                sub.pop("qg_n", None)
            elif there and sub["t"] > 200:
                self.grip = -1.0
                self._next()  # give up
            return self._pack(arm, 0.0, 0.0)
        if sub["phase"] == 2:  # lift back out to the pre-grasp point
            self.grip = 1.0
            lift = pre + (0.18 if kind == "cabinet" else 0.05) * up  # clear the drawer's front panel
            arm, there = self._reach(lift, q, tgt, sub, "qlift")
            if there:
                sub["phase"] = 3
            return self._pack(arm, 0.0, 0.0)
        arm, at_rest = self._to_rest(q, tgt, sub)
        if at_rest:
            self._next()
        return self._pack(arm, 0.0, 0.0)

    def _place(self, kind, base, q, tgt, sub):
        e = self.env
        goal = e.goal_pos[0].cpu().numpy()
        ee = e.ee_pos[0].cpu().numpy()
        obj = e.obj.pose.p[0].cpu().numpy()
        n = self._front_normal(kind)
        up = np.array([0, 0, 1.0])
        off = ee - obj  # current ee-object offset (it turns with the ee)
        pre, drop = goal + 0.15 * up + off + 0.05 * n, goal + 0.03 * up + off
        if sub["phase"] == 0:
            self.grip = 1.0
            arm, there = self._reach(pre, q, tgt, sub, "qpre")
            if there:
                sub["phase"] = 1
            return self._pack(arm, 0.0, 0.0)
        if sub["phase"] == 1:
            self.grip = 1.0
            arm, there = self._reach(drop, q, tgt, sub, "qd")
            if there:
                sub["phase"], sub["t"] = 2, 0
            return self._pack(arm, 0.0, 0.0)
        if sub["phase"] == 2:
            self.grip = -1.0
            arm, there = self._reach(pre, q, tgt, sub, "qpre")
            if there:
                sub["phase"] = 3
            return self._pack(arm if sub["t"] > 3 else np.zeros(7), 0.0, 0.0)
        self.grip = -1.0
        arm, at_rest = self._to_rest(q, tgt, sub)
        if at_rest:
            self._next()
        return self._pack(arm, 0.0, 0.0)


def make_oracle(env):
    """The oracle of sub-scene 0's task: the class its spec names in `oracle` ("module:Class",
    e.g. the aux tasks' in tasks/scripted/aux.py), else RearrangeOracle."""
    import importlib

    u = env.unwrapped if hasattr(env, "unwrapped") else env
    path = getattr(u.unique_specs[int(u.task_id[0])], "oracle", None)
    if not path:
        return RearrangeOracle(env)
    mod, _, attr = path.partition(":")
    return getattr(importlib.import_module(mod), attr)(env)


def run_episode(env, episode=None, seed=0, max_steps=1500, on_step=None):
    """Run the oracle for one episode; returns dict(success, steps, return, info)."""
    opts = {"episodes": [episode]} if episode is not None else None
    obs, info = env.reset(seed=seed, options=opts)
    oracle = make_oracle(env)
    ret, steps, success = 0.0, 0, False
    for steps in range(1, max_steps + 1):
        a = oracle.act()
        obs, r, term, trunc, info = env.step(a)
        ret += float(np.asarray(r).reshape(-1)[0])
        if on_step is not None:
            on_step(env, obs, info, a)
        if bool(np.asarray(info["success"]).reshape(-1)[0]):
            success = True
            break
        if bool(np.asarray(term).reshape(-1)[0]) or bool(np.asarray(trunc).reshape(-1)[0]):
            break
    return dict(success=success, steps=steps, ret=ret, info=info)
