"""The observation of FetchHomeEnv (a mixin): the paper's state vector (tasks/api.py lists its
parts) and the task one-hot in `extra`; the agent part is empty."""
from __future__ import annotations

import torch
from mani_skill.utils.geometry.rotation_conversions import quaternion_apply

from tasks.layout import into_frame, wrap_angle


class StateObservation:
    """Observation of FetchHomeEnv (see the module docstring)."""

    def _get_obs_agent(self):
        return dict()

    def contract_obs(self, raw_obs) -> dict:
        """The learner's contract keys (tasks/api.py) from a raw observation of this env."""
        from tasks.observations import to_contract_obs
        return to_contract_obs(raw_obs)

    def _get_obs_extra(self, info: dict):
        qpos = self.robot_qpos
        base, s0 = qpos[:, 0:3], self.base_start
        ee = self.ee_pos
        c0, sn0 = torch.cos(s0[:, 2:3]), torch.sin(s0[:, 2:3])
        c, s = torch.cos(base[:, 2:3]), torch.sin(base[:, 2:3])
        # [ee->obj_start, ee->goal] rotated into the target frame; ee - base into the base frame
        v = torch.stack([self.obj_start - ee, self.goal_pos - ee], 1)  # [B, 2, 3]
        vx, vy = v[..., 0], v[..., 1]
        if self.target_frame == "ee":
            q_inv = self.ee_pose().inv().q[:, None].expand(-1, 2, -1)
            v_target = quaternion_apply(q_inv, v).reshape(-1, 6)
        else:
            ct, st = (c0, sn0) if self.target_frame == "start" else (c, s)
            v_target = torch.stack([*into_frame(vx, vy, ct, st), v[..., 2]], 2).reshape(-1, 6)
        rx, ry = ee[:, 0:1] - base[:, 0:1], ee[:, 1:2] - base[:, 1:2]
        ee_base = torch.cat([*into_frame(rx, ry, c, s), ee[:, 2:3]], 1)
        dx, dy = base[:, 0:1] - s0[:, 0:1], base[:, 1:2] - s0[:, 1:2]
        ego = torch.cat([*into_frame(dx, dy, c0, sn0), wrap_angle(base[:, 2:3] - s0[:, 2:3])], 1)
        # holding: the ee grasps anything, the object or a handle (the paper's holding sensor; not
        # the object-only plan_holding / info "holding")
        state = torch.cat([v_target, self.holding_anything().float()[:, None], self.ee_rest_base[None] - ee_base,
                           qpos[:, self.arm_idx], ego], 1)
        return dict(state=state, task_onehot=self._onehot)
