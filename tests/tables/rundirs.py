"""Fixture run directories in the format of docs/run_directory.md, written by hand."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List, Optional

import yaml

DIFFS = ("all", "easy", "hard")


def eval_results(train: Dict[str, float], eval_: Optional[Dict[str, float]] = None) -> dict:
    """{"train": {"all": {"success": x, ...}}, "eval": ...} from {difficulty: success}."""
    out = {}
    for split, cells in (("train", train), ("eval", eval_ if eval_ is not None else train)):
        out[split] = {d: {"success": v, "picked": v, "opened": 0.0, "placed": v, "episodes": 10}
                      for d, v in cells.items()}
    return out


def make_run(root: Path, sweep: str, variant: str, seed: int, results: Optional[dict] = None,
             status: Optional[str] = "completed", error: Optional[str] = None, task: str = "rearrange",
             aux: List[str] = ("pick", "place"), metrics: Optional[List[dict]] = None,
             variant_expr: Optional[str] = None, distill_coef: float = 0.1,
             policy: Optional[str] = "stochastic", difficulty: Optional[str] = None) -> Path:
    """policy: the protocol eval.json's results are under (None: a file from before both
    protocols were kept, which names none and holds the action mean)."""
    run_dir = root / sweep / variant / f"seed{seed}"
    (run_dir / ".hydra").mkdir(parents=True)
    config = {
        "task": {"name": task, "env_id": "FetchRearrange-v0", **({"difficulty": difficulty} if difficulty else {})},
        "aux": {"name": "x", "tasks": [{"name": a, "env_id": f"Fetch{a}-v0"} for a in aux]},
        "method": {"name": "auxdistill", "distill_coef": distill_coef},
        "seed": seed, "sweep": sweep, "variant": variant_expr or variant,
    }
    (run_dir / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config))
    if status is not None:
        (run_dir / "status.json").write_text(json.dumps({"status": status, "error": error, "steps": 100}))
    if results is not None:
        head = {"step": 100, "checkpoint": "checkpoints/last.pt"}
        if policy is not None:
            head["policy"] = policy
        (run_dir / "eval.json").write_text(json.dumps({**head, "results": results}))
    if metrics is not None:
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(m) + "\n" for m in metrics))
    return run_dir


def curve(task: str, values: List[float], aux: Dict[str, List[float]] = None, every: int = 50) -> List[dict]:
    rows = []
    for i, v in enumerate(values):
        row = {"step": (i + 1) * every, "update": i, f"train/success/{task}": v, "losses/policy": 0.1}
        for name, vals in (aux or {}).items():
            row[f"train/success/{name}"] = vals[i]
        rows.append(row)
    return rows
