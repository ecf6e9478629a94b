"""Scripted privileged oracles of the aux tasks (tasks/aux_tasks.py) and Category Pick.

They reuse the Rearrange oracle's building blocks (tasks/scripted/rearrange.py: navigation legs, handle
opening, Cartesian-servo pick / place, return to rest) and differ only in the plan:

  pick, pick_from_fridge, category_pick, coordinate_pick: goto(object's receptacle) -> pick (ends at rest)
  place:                       goto(goal's receptacle) -> place -> rest (grip held from the start;
                               after the release the ee backs off along the piece's front normal to a
                               point frozen at the release, so it does not drag the object off the
                               goal on its way to rest, which Place's success needs)
  open_fridge, open_cabinet:   goto(handle) -> open (ends at rest; retries as the Rearrange oracle;
                               when the arm cannot reach rest after the pull, e.g. blocked by the
                               open door, the base backs off up to 0.45 m)

Category Pick's oracle reads the privileged target (the object actor). `tasks.scripted.make_oracle`
/ `run_episode` (and so `auxdistill-oracle`) find this class through the aux specs' `oracle` field.
"""
from __future__ import annotations

import numpy as np

from tasks.scripted.rearrange import RearrangeOracle

PICK_TASKS = ("pick", "pick_from_fridge", "category_pick", "coordinate_pick")
OPEN_TASKS = {"open_fridge": "fridge", "open_cabinet": "cabinet"}


class AuxOracle(RearrangeOracle):
    """The Rearrange oracle with the plan of one aux task (sub-scene 0's spec)."""

    def reset(self):
        super().reset()
        e = self.env
        task = e.unique_specs[int(e.task_id[0])].name
        self.task = task
        ep = self.ep
        if task in PICK_TASKS:
            rec = ep["obj_receptacle"]
            self.plan = [("goto", rec, "pick"), ("pick", rec)]
        elif task == "place":
            goal = ep["goal_receptacle"]
            self.plan = [("goto", goal, "place"), ("place", goal), ("rest",)]
            self.grip = 1.0  # the object starts in the gripper
        elif task in OPEN_TASKS:
            rec = OPEN_TASKS[task]
            self.plan = [("goto", rec, "handle"), ("open", rec)]
        else:
            raise ValueError(f"AuxOracle: no plan for task {task!r}; expected one of "
                             f"{sorted(PICK_TASKS + ('place',) + tuple(OPEN_TASKS))}")


    def _place(self, kind, base, q, tgt, sub):
        if sub["phase"] != 2:
            return super()._place(kind, base, q, tgt, sub)
        self.grip = -1.0
        if "retreat" not in sub:
            ee = self.env.ee_pos[0].cpu().numpy()
            sub["retreat"] = ee + 0.12 * self._front_normal(kind) + np.array([0.0, 0.0, 0.04])
        arm, there = self._reach(sub["retreat"], q, tgt, sub, "qret")
        if there:
            sub["phase"] = 3
        return self._pack(arm if sub["t"] > 3 else np.zeros(7), 0.0, 0.0)

    def act(self):
        a = super().act()
        sub = self.sub
        if sub is not None and self.step_i < len(self.plan) and self.plan[self.step_i][0] == "open" \
                and sub["phase"] == 2 and sub["t"] > 60 and sub.get("backed", 0) < 30:
            a[7] = -0.3  # x 1 m/s: 1.5 cm per control step
            sub["backed"] = sub.get("backed", 0) + 1
        return a
