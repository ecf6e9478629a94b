"""Data-parallel training over torch.distributed with the gloo backend on CPU (torchrun, 2 ranks)."""
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

HERE = Path(__file__).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def torchrun(script: Path, *args: str, nproc: int = 2, timeout: int = 300) -> None:
    cmd = [sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={nproc}",
           "--master_addr=127.0.0.1", f"--master_port={free_port()}", str(script), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]


def test_parameters_identical_and_metrics_weighted_across_ranks(tmp_path):
    torchrun(HERE / "dist_worker.py", str(tmp_path))
    r0 = torch.load(tmp_path / "rank0.pt")
    r1 = torch.load(tmp_path / "rank1.pt")
    # Different data on each rank, yet identical parameters after 5 averaged updates.
    assert r0["grad_of_rank_data"] != r1["grad_of_rank_data"]
    for a, b in zip(r0["params"], r1["params"]):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # success: rank0 0/1 over 1 episode, rank1 1/2 over 2 episodes -> 1/3 overall
    expected = {"success": 1 / 3, "rare": 1.0}
    for r in (r0, r1):
        assert r["metrics"] == pytest.approx(expected)


def test_runner_data_parallel_keeps_ranks_identical_and_logs_once(tmp_path):
    """Two ranks of the real Runner (toy env): different rollouts, identical parameters and PopArt
    statistics after every update, and one metrics log (rank 0) counting both ranks' steps."""
    import json

    torchrun(HERE / "runner_worker.py", str(tmp_path))
    r0 = torch.load(tmp_path / "params0.pt")
    r1 = torch.load(tmp_path / "params1.pt")
    assert r0["returns"] != r1["returns"]  # each rank stepped its own envs
    for a, b in zip(r0["params"], r1["params"]):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    torch.testing.assert_close(r0["popart_mu"], r1["popart_mu"], rtol=0, atol=0)
    assert r0["updates"] == r1["updates"] == 4  # 1536 steps / (2 ranks x 12 envs x 16 steps)
    rows = [json.loads(line) for line in (tmp_path / "rank0" / "metrics.jsonl").read_text().splitlines()]
    assert [r["update"] for r in rows] == [1, 2, 3, 4]
    assert rows[-1]["step"] == r0["env_steps"] == 1536
    assert (tmp_path / "rank0" / "checkpoints" / "last.pt").is_file()
    assert json.loads((tmp_path / "rank0" / "status.json").read_text())["status"] == "completed"
    assert not any((tmp_path / "rank1").rglob("*.*")), "rank 1 must not write run files"
