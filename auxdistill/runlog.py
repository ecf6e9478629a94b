"""The rerun-sdk recording of a run (docs/run_directory.md): scalar curves and evaluation episodes."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, Optional

import torch

from tasks.api import STATE_PARTS


def recording_segment(path: Path) -> Path:
    """Where this process records: `path` (recording.rrd) for a run's first process, then
    recording.1.rrd, recording.2.rrd, ... for each resume, so that a resume never overwrites the
    curves recorded before it (rerun-sdk cannot append to a saved file)."""
    path = Path(path)
    k = 0
    candidate = path
    while candidate.exists():
        k += 1
        candidate = path.with_name(f"{path.stem}.{k}{path.suffix}")
    return candidate


class Recorder:
    """rerun-sdk recording saved offline to <run dir>/recording.rrd (no viewer, no network); a
    resumed run records a numbered segment beside it (recording_segment). Every segment of a run
    carries one recording id (derived from the run directory), so `rerun recording*.rrd` shows
    them as one recording."""

    def __init__(self, path: Optional[Path]):
        self.rec = None
        self.path = None
        if path is None:
            return
        import uuid

        import rerun as rr

        self.rr = rr
        self.path = recording_segment(path)
        run_id = uuid.uuid5(uuid.NAMESPACE_URL, str(Path(path).resolve().parent))
        self.rec = rr.RecordingStream("auxdistill", recording_id=run_id)
        self.rec.save(str(self.path))

    def scalars(self, step: int, values: Dict[str, float]) -> None:
        if self.rec is None:
            return
        self.rec.set_time("step", sequence=int(step))
        for k, v in values.items():
            if isinstance(v, (int, float)) and math.isfinite(v):
                self.rec.log(k, self.rr.Scalars([float(v)]))

    def eval_frame(self, episode: int, t: int, obs: Dict[str, torch.Tensor], slot: int) -> None:
        if self.rec is None:
            return
        rr = self.rr
        self.rec.set_time("eval_step", sequence=int(t))
        base = f"eval/episode_{episode}"
        state = obs["state"][slot].detach().cpu()
        # The robot's end-effector at the origin; object start and goal relative to it.
        self.rec.log(f"{base}/ee", rr.Points3D([[0.0, 0.0, 0.0]], colors=[[255, 255, 255]]))
        self.rec.log(f"{base}/object", rr.Points3D([state[STATE_PARTS["object"]].tolist()], colors=[[255, 128, 0]]))
        self.rec.log(f"{base}/goal", rr.Points3D([state[STATE_PARTS["goal"]].tolist()], colors=[[0, 200, 0]]))
        self.rec.log(f"{base}/arm_joints", rr.Scalars(state[STATE_PARTS["arm_joints"]].tolist()))
        if "depth" in obs:
            self.rec.log(f"{base}/depth", rr.DepthImage(obs["depth"][slot, 0].detach().cpu().numpy(),
                                                        meter=1.0))
        if "rgb" in obs:
            self.rec.log(f"{base}/rgb", rr.Image(obs["rgb"][slot].permute(1, 2, 0).cpu().numpy()))

    def close(self) -> None:
        if self.rec is not None:
            self.rec.flush()
            self.rec = None
