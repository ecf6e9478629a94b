"""Run-directory outputs (docs/run_directory.md): metrics.jsonl, git.json, and the
rerun-sdk recording with scalar curves and evaluation episodes."""
from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path
from typing import Dict, Optional

import torch


def _atomic_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2))
    os.replace(tmp, path)


def write_git(run_dir: Path) -> None:
    repo = Path(__file__).resolve().parents[1]

    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True,
                                  timeout=20).stdout
        except Exception:
            return None

    commit = (git("rev-parse", "HEAD") or "").strip() or None
    diff = git("diff", "HEAD") or ""
    dirty = bool((git("status", "--porcelain", "--untracked-files=no") or "").strip())
    _atomic_json(Path(run_dir) / "git.json", {"commit": commit, "dirty": dirty, "diff": diff})


class MetricsLog:
    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / "metrics.jsonl"

    def truncate_after(self, update: int) -> None:
        """On resume: drop lines of updates after the checkpoint (they will be redone)."""
        if not self.path.exists():
            return
        keep = []
        for line in self.path.read_text().splitlines():
            try:
                if json.loads(line).get("update", 0) <= update:
                    keep.append(line)
            except json.JSONDecodeError:
                pass  # a line cut by a kill
        tmp = self.path.with_name(self.path.name + ".tmp")  # a kill mid-write keeps the old log
        tmp.write_text("".join(k + "\n" for k in keep))
        os.replace(tmp, self.path)

    def write(self, row: Dict) -> None:
        clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
        with open(self.path, "a") as f:
            f.write(json.dumps(clean) + "\n")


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
        self.rec.log(f"{base}/object", rr.Points3D([state[0:3].tolist()], colors=[[255, 128, 0]]))
        self.rec.log(f"{base}/goal", rr.Points3D([state[3:6].tolist()], colors=[[0, 200, 0]]))
        self.rec.log(f"{base}/arm_joints", rr.Scalars(state[10:17].tolist()))
        if "depth" in obs:
            self.rec.log(f"{base}/depth", rr.DepthImage(obs["depth"][slot, 0].detach().cpu().numpy(),
                                                        meter=1.0))
        if "rgb" in obs:
            self.rec.log(f"{base}/rgb", rr.Image(obs["rgb"][slot].permute(1, 2, 0).cpu().numpy()))

    def close(self) -> None:
        if self.rec is not None:
            self.rec.flush()
            self.rec = None
