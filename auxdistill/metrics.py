"""Training statistics: per-task windows of finished episodes' outcomes, and the metrics.jsonl row
of an update (losses, episode outcomes, action std, PopArt), summed or averaged over
data-parallel ranks."""
from __future__ import annotations

from collections import deque
from typing import Dict, Sequence

import torch

from auxdistill.distributed import SINGLE_PROCESS, DistributedContext, aggregate_metrics, all_reduce_sum

# Episode outcomes averaged per task over its last EPISODE_WINDOW finished episodes (train/<outcome>/<task>),
# from the contract's info["episode_<outcome>"] (tasks/api.py), and "horizon": the episode ran out of
# steps (truncated) without success or failure. With success, released, force and wrong_pick (failed
# counts those and the rest, e.g. a stage cap) they say why each episode ended; picked and opened
# are the plan's stages (opened: the receptacle was open or opened, so the Open tasks' stage).
INFO_OUTCOMES = ("success", "return", "picked", "opened", "failed", "wrong_pick", "released", "force")
EPISODE_OUTCOMES = INFO_OUTCOMES + ("horizon",)
ACTION_DIM_NAMES = tuple(f"arm{i}" for i in range(7)) + ("base_forward", "base_yaw", "grip")
EPISODE_WINDOW = 20


class EpisodeWindows:
    """task name -> outcome -> the last EPISODE_WINDOW finished episodes' values."""

    def __init__(self, task_names: Sequence[str]):
        self.task_names = list(task_names)
        self.windows = {n: {k: deque(maxlen=EPISODE_WINDOW) for k in EPISODE_OUTCOMES} for n in self.task_names}

    def record(self, done: torch.Tensor, trunc: torch.Tensor, info: dict, task_index: torch.Tensor) -> None:
        """Adds the finished episodes' outcomes to their task's windows (one host read)."""
        b = done.nonzero(as_tuple=True)[0]
        horizon = trunc[b] & ~info["episode_success"][b] & ~info["episode_failed"][b]
        rows = torch.stack([task_index[b].to(torch.float64)] + [
            info[f"episode_{k}"][b].to(torch.float64) for k in INFO_OUTCOMES] + [horizon.to(torch.float64)], 1)
        for task, *outcomes in rows.cpu().tolist():
            window = self.windows[self.task_names[int(task)]]
            for k, v in zip(EPISODE_OUTCOMES, outcomes):
                window[k].append(v)

    def state_dict(self) -> dict:
        return {n: {k: list(d) for k, d in w.items()} for n, w in self.windows.items()}

    def load_state_dict(self, state: dict) -> None:
        """Each outcome is restored apart: a checkpoint from before an outcome existed resumes
        without its window."""
        for n, w in state.items():
            if n in self.windows:
                for k, vals in w.items():
                    self.windows[n][k].extend(vals)

    def rates(self, stepped: set, dist: DistributedContext = SINGLE_PROCESS) -> Dict[str, float]:
        """train/<outcome>/<task> of the tasks that step envs now (e.g. no aux envs in a
        curriculum's stage 2), and train/finish/<task>: of the episodes that picked, the share that
        succeeded; the windows of every rank pooled."""
        w = self.windows
        # [task, outcome, (sum, episodes)], summed over data-parallel ranks
        sums = torch.tensor([[[sum(w[n][k]), len(w[n][k])] for k in EPISODE_OUTCOMES] for n in self.task_names],
                            dtype=torch.float64)
        sums = all_reduce_sum(sums, dist)
        js, jp = EPISODE_OUTCOMES.index("success"), EPISODE_OUTCOMES.index("picked")
        row = {}
        for i, name in enumerate(self.task_names):
            for j, k in enumerate(EPISODE_OUTCOMES):
                if name in stepped and sums[i, j, 1] > 0:
                    row[f"train/{k}/{name}"] = float(sums[i, j, 0] / sums[i, j, 1])
            if name in stepped and sums[i, jp, 0] > 0:
                row[f"train/finish/{name}"] = float(sums[i, js, 0] / sums[i, jp, 0])
        return row


def update_row(*, step: int, update: int, stage: int, layout, task_names: Sequence[str],
               losses: Dict[str, float], storage, model, windows: EpisodeWindows, t_roll: float,
               t_upd: float, lr: float, dist: DistributedContext = SINGLE_PROCESS) -> Dict:
    """The metrics.jsonl row of one update (time/ keys: wall-clock seconds of its phases)."""
    row = {"step": step, "update": update, "train/stage": stage}
    ids = layout.onehot_indices
    task_of_id = {oid: task_names[layout.tasks[ids.index(oid)]] for oid in sorted(set(ids))}
    local = {f"losses/{k}": v for k, v in losses.items()}
    for oid, name in task_of_id.items():
        local[f"losses/value_mean/{name}"] = float(storage.values[:, storage.onehot_index == oid].mean())
    row.update(aggregate_metrics(local, None, dist))  # mean over data-parallel ranks
    row.update(windows.rates({task_names[t] for t in layout.tasks}, dist))
    std = model.log_std.detach().exp().cpu().tolist()  # the same on every rank
    row.update({f"train/action_std/{d}": s for d, s in zip(ACTION_DIM_NAMES, std)})
    head = model.value_head
    for oid, name in task_of_id.items():  # PopArt: the same on every rank
        row[f"losses/popart_mu/{name}"] = float(head.mu[oid])
        row[f"losses/popart_sigma/{name}"] = float(head.sigma[oid])
    steps = storage.T * storage.B * dist.world_size
    row["time/rollout_s"] = t_roll
    row["time/update_s"] = t_upd
    row["time/steps_per_s"] = steps / max(1e-9, t_roll + t_upd)
    row["train/lr"] = lr
    return row
