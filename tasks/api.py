"""The batched multi-task environment contract between the world (tasks/) and the learner.

Every env the trainer steps (the CPU worker pool, the GPU batch, the toy test env) follows it.
Tensors are torch, batch-first over B = num_envs sub-environments, on `device`.

Task ids: the run lists its tasks [main, aux_1, ..., aux_N]; slot b runs task `task_index[b]`
of that list and shows the one-hot index `onehot_index[b]` (normally equal; the RL Curriculum's
second stage shows the main task under a fresh id). The one-hot width is `num_tasks_max`.

reset(seed, options=None) -> (obs, info), where options={"episode_index": [i per slot]} starts
the i-th episode of each slot's fixed episode list (episode_index_option checks it), and
options={"rebuild": True} builds every sub-scene anew, drawing new layouts and objects (a batch
that builds its scenes once, the GPU's, can otherwise only draw episodes of the built ones; envs
that build a new scene every episode, the CPU workers', need nothing more);
step(action [B, 10] in [-1, 1]) -> (obs, reward, terminated, truncated, info). Finished slots
reset automatically inside step(): the returned obs is the first observation of the new episode
and `info["final_obs"]` holds the last observation of the finished one (same keys as obs; rows
of unfinished slots are unspecified), so truncated episodes can be bootstrapped.

obs keys:
  "state"        float32 [B, S]       paper sensors: ee->object-start (3), ee->goal (3), holding (1:
                                       the ee grasps anything, the object or a handle), ee->rest (3),
                                       arm joints (7), base egomotion (3: dx, dy, dyaw)
  "task_onehot"  float32 [B, K]
  "depth"        float32 [B, 1, H, W] metres in whole millimetres (the cameras' int16 mm), only in
                                       depth / rgbd mode
  "rgb"          uint8   [B, 3, H, W] only in rgb / rgbd mode
  "target_onehot" float32 [B, C]      object category (Category Pick only)

info keys (tensors [B]):
  "success"          bool   the step just taken reached success
  "plan_receptacle"  long   0 open, 1 fridge, 2 cabinet: where the target object started
  "plan_picked"      bool   the object has been picked in this episode (sticky)
  "plan_opened"      bool   the receptacle is open or has been opened once (sticky; True for open)
  "plan_holding"     bool
  "plan_stage"       long   current oracle plan stage index
  "ee_at_rest"       bool   the end-effector is at its resting position
  "receptacle_open"  bool   the object's receptacle is open now (not sticky; True for open
                            surfaces). With ee_at_rest: an open skill's success; plan_holding with
                            ee_at_rest: a pick skill's (M3 hands over on them)
  The plan_* entries, ee_at_rest and receptacle_open describe the state of the returned obs (after any
  auto-reset). They are a training / evaluation signal only and never part of obs.
  "episode_done"     bool   slot finished an episode in this step
  "episode_return"   float  return of that episode (valid where episode_done)
  "episode_length"   long
  "episode_success"  bool
  "episode_picked"   bool   the finished episode picked its object at some step (sticky plan_picked
                            after its last step; true from the start where a task starts holding)
  "episode_opened"   bool   the finished episode's receptacle was open or opened at some step (sticky
                            plan_opened after its last step)
  "episode_failed"   bool   the finished episode ended by its task's failure condition (the world's
                            "fail" on its last step: a drop, a wrong pick, or the force limit)
  "episode_wrong_pick" bool the finished episode ended by gripping what its task must not grip
                            (Category Pick: a distractor; Open tasks: the object or the other
                            receptacle's handle; the world's "wrong_pick" on its last step)
  "episode_released" bool   the finished episode ended by dropping the object (its last step's
                            failure was a release; the world's "released")
  "episode_force"    bool   the finished episode ended by the force limit (the world's "fail_force")
"""
from __future__ import annotations

from typing import Protocol

import torch

from tasks.catalog import ACTION_DIM, RECEPTACLE_IDS, STATE_DIM
from tasks.observations import EGO, depth_m_to_mm, depth_mm_to_m, restart_state  # noqa: F401  (the learner's view)

# The named parts of obs["state"] (its layout above), for readers that pick one out.
STATE_PARTS = {"object": slice(0, 3), "goal": slice(3, 6), "holding": slice(6, 7), "rest": slice(7, 10),
               "arm_joints": slice(10, 17), "ego": slice(17, 20)}

__all__ = ["ACTION_DIM", "RECEPTACLE_IDS", "STATE_DIM", "STATE_VERSION", "STATE_VERSIONS", "RESET_OPTIONS",
           "BatchedTaskEnv", "episode_index_option", "rebuild_option", "STATE_PARTS", "EGO", "depth_m_to_mm",
           "depth_mm_to_m", "restart_state"]
# What obs["state"] means, by version; checkpoints record the version their policy saw.
STATE_VERSIONS = {1: "holding = the object only", 2: "holding = the object or a handle",
                  3: "the world's rules in world.*; the target vectors' frame is obs.target_frame (recorded in the config)"}
STATE_VERSION = max(STATE_VERSIONS)
RESET_OPTIONS = ("episode_index", "rebuild")


def rebuild_option(options: dict | None) -> bool:
    """options["rebuild"] of a batched env's reset (a bool; False when not given)."""
    rebuild = (options or {}).get("rebuild", False)
    if not isinstance(rebuild, bool):
        raise ValueError(f"reset option 'rebuild' must be True or False, got {rebuild!r}")
    return rebuild


def episode_index_option(options: dict | None, num_envs: int, owner: str) -> list[int] | None:
    """options["episode_index"] of a batched env's reset (one index >= 0 per slot: the position
    of the episode to start in that slot's fixed episode list), checked; None when not given.
    An option other than RESET_OPTIONS is refused, naming `owner`."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset options {unknown}: {owner} takes only {list(RESET_OPTIONS)}")
    rebuild_option(options)
    index = options.get("episode_index")
    if index is None:
        return None
    index = [int(i) for i in torch.as_tensor(index).reshape(-1).tolist()]
    if len(index) != num_envs:
        raise ValueError(f"episode_index has {len(index)} entries for {num_envs} slots")
    if min(index) < 0:
        raise ValueError(f"episode_index holds a negative index ({min(index)})")
    return index


class BatchedTaskEnv(Protocol):
    num_envs: int
    num_tasks_max: int
    task_index: torch.Tensor  # long [B]
    onehot_index: torch.Tensor  # long [B]
    obs_shapes: dict  # key -> per-slot shape tuple
    device: torch.device

    def reset(self, seed: int | None = None) -> tuple[dict, dict]: ...

    def step(self, action: torch.Tensor) -> tuple[dict, torch.Tensor, torch.Tensor, torch.Tensor, dict]: ...

    def close(self) -> None: ...
