"""Scripted privileged oracles of the aux tasks (tasks/aux_tasks.py) and Category Pick.

They reuse the Rearrange oracle's building blocks (tasks/oracle.py: navigation legs, handle
opening, Cartesian-servo pick / place, return to rest) and differ only in the plan:

  pick, pick_from_fridge, category_pick, coordinate_pick: goto(object's receptacle) -> pick (ends at rest)
  place:                       goto(goal's receptacle) -> place -> rest (grip held from the start)
  open_fridge, open_cabinet:   goto(handle) -> open (ends at rest; retries as the Rearrange oracle)

Category Pick's oracle reads the privileged target (the object actor), as issue 4 allows.
`tasks.oracle.make_oracle` / `run_episode` (and so `auxdistill-oracle`) find this class through the
aux specs' `oracle` field.
"""
from __future__ import annotations

from tasks import oracle as O

PICK_TASKS = ("pick", "pick_from_fridge", "category_pick", "coordinate_pick")
OPEN_TASKS = {"open_fridge": "fridge", "open_cabinet": "cabinet"}


class AuxOracle(O.RearrangeOracle):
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

