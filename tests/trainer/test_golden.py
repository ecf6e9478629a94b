"""Bit-identical training: tiny deterministic runs hashed part by part (final parameters, PopArt
statistics, optimizer state, metrics rows without time/ keys, checkpoint keys and values,
eval.json, status.json) against tests/trainer/golden_hashes.json, so a refactor that moves any
number fails here, naming the part that moved.

The numbers' hashes hold for one CPU capability, torch build and one thread, so they are kept per
platform ("<torch version>/<CPU capability>"); a platform with none recorded skips. The resolved
config stored in the checkpoint holds no computed number: its hash is one for every platform, so
a new config key is re-recorded anywhere without touching the other platforms' numbers. After a
deliberate change of behaviour (or on a new platform) rewrite this platform's hashes with
AUXDISTILL_WRITE_GOLDEN=1 and say why in the commit."""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from auxdistill.checkpoint import load_checkpoint
from tests.marks import this_platform
from tests.trainer.conftest import make_runner, pool_cfg, tiny_cfg

GOLDEN = Path(__file__).with_name("golden_hashes.json")
# The process-wide numpy and python RNGs are not seeded by a run, so their saved states depend on
# what ran before in the same process.
UNSEEDED = {"numpy_rng", "python_rng"}

CASES = {
    "toy_auxdistill": ["scale.total_steps=384", "scale.eval_every=2"],
    "toy_rl_curriculum": ["method=rl_curriculum", "scale.total_steps=480"],
}
# Slower: the visual encoder and int16 depth storage; the CPU worker pool of tasks/testing.py.
SLOW_CASES = {"toy_auxdistill_depth": ["scale.total_steps=288", "obs=depth", "obs.camera_size=16",
                                       "scale.eval_every=2"]}


def _digest(obj) -> str:
    h = hashlib.sha256()

    def feed(x):
        if isinstance(x, torch.Tensor):
            x = x.detach().cpu().contiguous()
            h.update(f"T{x.dtype}{tuple(x.shape)}".encode())
            h.update(x.reshape(-1).view(torch.uint8).numpy().tobytes() if x.numel() else b"")
        elif isinstance(x, np.ndarray):
            h.update(f"N{x.dtype}{x.shape}".encode() + x.tobytes())
        elif isinstance(x, dict):
            h.update(b"{")
            for k in x:  # in order: metrics.jsonl and eval.json keep their keys' order
                h.update(repr(k).encode())
                feed(x[k])
            h.update(b"}")
        elif isinstance(x, (list, tuple)):
            h.update(b"[")
            for v in x:
                feed(v)
            h.update(b"]")
        else:
            h.update(repr(x).encode())

    feed(obj)
    return h.hexdigest()[:16]


def _hashes(run_dir: Path, runner) -> dict:
    ck = load_checkpoint(run_dir)
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    rows = [{k: v for k, v in row.items() if not k.startswith("time/")} for row in rows]
    ev = json.loads((run_dir / "eval.json").read_text())
    ev.pop("checkpoint")  # a path under the test's temporary folder
    head = runner.model.value_head
    return {
        "params": _digest(runner.model.state_dict()),
        "popart": _digest({"mu": head.mu, "nu": head.nu, "count": head.count}),
        "metrics_rows": _digest(rows),
        "checkpoint_keys": _digest(sorted(ck)),
        "checkpoint_values": _digest({k: v for k, v in ck.items() if k not in UNSEEDED | {"config"}}),
        "eval_json": _digest(ev),
        "status_json": _digest(json.loads((run_dir / "status.json").read_text())),
    }, _digest(ck["config"])


@pytest.mark.parametrize("case", sorted(CASES) + [pytest.param(c, marks=pytest.mark.slow)
                                                  for c in (*SLOW_CASES, "worker_pool")])
def test_a_tiny_training_is_bit_identical_to_its_golden_hashes(tmp_path, case):
    platform = "/".join(this_platform())
    stored = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
    writing = os.environ.get("AUXDISTILL_WRITE_GOLDEN") == "1"
    if not writing and case not in stored.get(platform, {}):
        pytest.skip(f"no golden hashes of {case} for {platform} (recorded for "
                    f"{sorted(k for k in stored if k != 'config')}): record them here to compare")
    cfg = pool_cfg() if case == "worker_pool" else tiny_cfg({**CASES, **SLOW_CASES}[case])
    runner = make_runner(cfg, tmp_path / case)
    runner.run()
    got, config = _hashes(tmp_path / case, runner)
    if writing:
        stored.setdefault(platform, {})[case] = got
        stored.setdefault("config", {})[case] = config
        GOLDEN.write_text(json.dumps(stored, indent=1, sort_keys=True) + "\n")
    assert stored["config"].get(case) == config, f"{case}: the checkpoint's stored config moved"
    golden = stored[platform][case]
    # Every part recorded for this platform is compared. A part that a deliberate change moved is
    # re-recorded where the change was made and dropped for the platforms that could not re-record
    # it (AVX2 lacks metrics_rows and checkpoint_values since the opened stage was logged).
    moved = {k: (golden[k], v) for k, v in got.items() if k in golden and golden[k] != v}
    assert not moved, f"{case}: these parts moved (golden, now): {moved}"
