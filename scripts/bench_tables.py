"""Times auxdistill-tables on a generated results tree of run directories (issue 20: a results
folder of 1,000 runs must tabulate in seconds).

    python scripts/bench_tables.py [--runs 1000] [--rows 150] [--keep DIR] [--tree DIR]

The tree holds the paper's four tables' variants at 3 seeds, with spare runs (re-runs under
results/runs/, failed and running jobs) up to --runs; each run has a full composed config, a
status.json, an eval.json with both protocols and a metrics.jsonl of --rows updates (about
200k CPU-scale steps). Prints the time of the scan alone, of the tables alone (figures=false) and
of the whole command (tables and figures), each as wall-clock and CPU seconds (on a shared machine the CPU time is the
comparable number). --tree times an existing tree (e.g. one kept with --keep) without
generating one."""
from __future__ import annotations

import io
import json
import random
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from omegaconf import OmegaConf  # noqa: E402

from auxdistill.cli import parse_command  # noqa: E402
from auxdistill.config.store import compose_config  # noqa: E402
from auxdistill.tables.cli import TablesConfig, run  # noqa: E402
from auxdistill.tables.collect import scan  # noqa: E402
from auxdistill.tables.plan import table_plan  # noqa: E402
from auxdistill.tables.layouts import TABLES  # noqa: E402

TASKS = ("rearrange", "pick", "place", "open_fridge", "open_cabinet", "pick_from_fridge")


def _cells(rng):
    return {s: {d: {"success": rng.random(), "picked": rng.random(), "opened": rng.random(),
                    "placed": rng.random(), "failed": rng.random(), "wrong_pick": 0.0, "episodes": 100}
                for d in ("all", "easy", "hard")} for s in ("train", "eval")}


def _metrics(rng, rows: int) -> str:
    out = io.StringIO()
    for u in range(rows):
        row = {"step": (u + 1) * 1536, "update": u + 1, "train/stage": 0}
        for t in TASKS:
            for k in ("success", "return", "picked", "failed", "wrong_pick"):
                row[f"train/{k}/{t}"] = rng.random()
            row[f"losses/value_mean/{t}"] = rng.random()
        row.update({f"losses/{k}": rng.random() for k in ("policy", "value", "entropy", "distill", "total")})
        row.update({"time/rollout_s": 1.0, "time/update_s": 1.0, "time/steps_per_s": 700.0, "train/lr": 3e-4})
        out.write(json.dumps(row) + "\n")
    return out.getvalue()


def make_tree(root: Path, runs: int, rows: int) -> int:
    rng = random.Random(0)
    base = OmegaConf.to_container(compose_config([]))
    jobs = [(spec.sweep, v, s) for spec in TABLES.values() for v in table_plan(spec).variants
            for s in (0, 1, 2)]
    made = 0
    while made < runs:
        sweep, variant, seed = jobs[made % len(jobs)]
        spare = made >= len(jobs)
        run_dir = (root / "runs" / sweep / variant / f"seed{seed}" / f"t{made}") if spare else root / sweep / variant / f"seed{seed}"
        (run_dir / ".hydra").mkdir(parents=True)
        cfg = dict(base, sweep=sweep, variant=variant, seed=seed)
        (run_dir / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(cfg)))
        status = "completed" if not spare or made % 3 else rng.choice(["failed", "running"])
        (run_dir / "status.json").write_text(json.dumps({"status": status, "error": None, "steps": 200_000}))
        if status == "completed":
            (run_dir / "eval.json").write_text(json.dumps({"step": 200_000, "checkpoint": "x", "policy": "stochastic",
                                                           "results": _cells(rng), "results_deterministic": _cells(rng)}))
        (run_dir / "metrics.jsonl").write_text(_metrics(rng, rows))
        made += 1
    return made


@dataclass
class BenchOptions:
    runs: int = 1000
    rows: int = 150
    keep: Optional[str] = None  # build the tree here and keep it
    tree: Optional[str] = None  # time this existing tree instead


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse_command(BenchOptions, argv, __doc__, "scripts/bench_tables.py")
    if isinstance(args, int):
        return args
    args.keep, args.tree = (Path(p) if p else None for p in (args.keep, args.tree))

    def timed(label, fn):
        w, c = time.perf_counter(), time.process_time()
        value = fn()
        print(f"{label}: {time.perf_counter() - w:.2f} s wall, {time.process_time() - c:.2f} s CPU")
        return value

    with tempfile.TemporaryDirectory() as tmp:
        root = args.tree or args.keep or Path(tmp) / "results"
        if args.tree is None:
            timed(f"generating {args.runs} run directories ({args.rows} metrics rows each)",
                      lambda: make_tree(root, args.runs, args.rows))
        found = timed("scan", lambda: scan(root))
        print(f"  {len(found.runs)} usable runs, {len(found.attempts)} without numbers, {found.files_read} files read")
        for label, figures in (("auxdistill-tables figures=false", False), ("auxdistill-tables", True)):
            written = timed(label, lambda: run(TablesConfig(results=str(root), figures=figures),
                                               out=io.StringIO(), err=io.StringIO()))
            print(f"  {len(written)} files written")
    return 0


if __name__ == "__main__":
    sys.exit(main())
