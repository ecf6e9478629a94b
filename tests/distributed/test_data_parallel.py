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


def torchrun(script: Path, *args: str, nproc: int = 2, timeout: int = 300) -> str:
    cmd = [sys.executable, "-m", "torch.distributed.run", f"--nproc_per_node={nproc}",
           "--master_addr=127.0.0.1", f"--master_port={free_port()}", str(script), *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc.stdout + proc.stderr


@pytest.mark.slow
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
        assert r["agree"] == [True, False]
        assert r["refused"] == "ranks report different metric keys; cannot aggregate"


def test_gpu_runs_use_nccl_for_cuda_tensors_and_gloo_for_cpu_ones():
    # NCCL alone serves CUDA tensors only; the metric sums and agreement checks are CPU tensors.
    from auxdistill.distributed import default_backend

    assert default_backend(cuda=True) == "cpu:gloo,cuda:nccl"
    assert default_backend(cuda=False) == "gloo"


@pytest.mark.slow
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
    written = sorted(str(f.relative_to(tmp_path / "rank1")) for f in (tmp_path / "rank1").rglob("*.*"))
    assert written == ["checkpoints/last.rank1.pt"], "rank 1 writes only its own part of the checkpoint"


@pytest.mark.slow
def test_data_parallel_resume_continues_every_rank_identically(tmp_path):
    """A 2-rank run stopped after update 2 and resumed (each rank from its own rollout state and
    RNGs) ends exactly where the uninterrupted run ends, on both ranks, episode windows included."""
    import json
    import shutil

    torchrun(HERE / "resume_worker.py", str(tmp_path), "full")
    torchrun(HERE / "resume_worker.py", str(tmp_path), "crash")
    assert (tmp_path / "interrupted" / "checkpoints" / "last.rank1.pt").is_file()
    shutil.copytree(tmp_path / "interrupted", tmp_path / "lost_rank1")
    (tmp_path / "lost_rank1" / "checkpoints" / "last.rank1.pt").unlink()
    torchrun(HERE / "resume_worker.py", str(tmp_path), "resume")
    for rank in (0, 1):
        full, crash, resumed = (torch.load(tmp_path / f"{m}{rank}.pt")
                                for m in ("full", "crash", "resumeinterrupted"))
        assert (crash["update"], resumed["update"], full["update"]) == (2, 4, 4)
        for a, b in zip(full["params"], resumed["params"]):
            torch.testing.assert_close(a, b, rtol=0, atol=0)
        assert resumed["windows"] == full["windows"]  # counted once, by the rank that saw them
    # Only rank 0 rewrites the shared metrics log on resume, and it holds each update once.
    assert [(tmp_path / f"truncatedinterrupted{rank}").exists() for rank in (0, 1)] == [True, False]
    rows = (tmp_path / "interrupted" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(row)["update"] for row in rows] == [1, 2, 3, 4]
    assert torch.load(tmp_path / "full0.pt")["windows"] != torch.load(tmp_path / "full1.pt")["windows"]
    # Without rank 1's part (e.g. a crash between the ranks' saves) rank 1 starts fresh episodes,
    # with a note, and the ranks still end with identical parameters.
    note = torchrun(HERE / "resume_worker.py", str(tmp_path), "resume", "lost_rank1")
    assert "rank 1: " in note and "resumes from fresh episodes" in note
    r0, r1 = (torch.load(tmp_path / f"resumelost_rank1{rank}.pt") for rank in (0, 1))
    assert r0["update"] == r1["update"] == 4
    for a, b in zip(r0["params"], r1["params"]):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.slow
def test_a_nan_on_one_rank_stops_every_rank(tmp_path):
    torchrun(HERE / "nan_worker.py", str(tmp_path), timeout=120)  # a hang would time out
    own, other = (tmp_path / "stop1.txt").read_text(), (tmp_path / "stop0.txt").read_text()
    assert own.startswith("update 1: value targets are NaN/inf at update 2 (non-finite rewards)"), own
    assert other.startswith("update 1: another rank hit a NaN/inf loss or value target at update 2"), other


@pytest.mark.slow
def test_each_rank_gets_its_own_gpu():
    from dataclasses import replace

    from auxdistill.config.schema import TrainConfig
    from auxdistill.distributed import SINGLE_PROCESS, DistributedContext, rank_device
    from auxdistill.train import config_for_rank

    rank3 = DistributedContext(rank=3, world_size=4, local_rank=3)
    assert rank_device("cuda", rank3) == "cuda:3"
    assert rank_device("cuda:0", rank3) == "cuda:0"  # an explicit GPU is kept
    assert rank_device("cpu", rank3) == "cpu"
    assert rank_device("cuda", SINGLE_PROCESS) == "cuda"
    cfg = TrainConfig()
    cfg = replace(cfg, sim=replace(cfg.sim, backend="physx_cuda", device="cuda"))
    ranked = config_for_rank(cfg, rank3)  # what auxdistill-train runs under torchrun
    assert ranked.sim.device == "cuda:3" and ranked.sim.backend == "physx_cuda"
    assert replace(ranked, sim=cfg.sim) == cfg  # nothing else changes
