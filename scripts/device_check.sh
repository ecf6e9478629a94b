#!/usr/bin/env bash
# The GPU check, run ON a lent NVIDIA machine (no network there) from the repository root, with
# .devbundle/ (python3 scripts/build_device_bundle.py, run here first) and .gl/ (Vulkan/EGL
# loaders, see the device notes) carried along. Installs nothing from the network. Runs the
# GPU-marked tests, then the benchmark at 6 tasks x 171 = 1,026 physx_cuda sub-scenes with
# 128x128 depth, and prints the table last. Budget: under 8 minutes. Output also lands in $OUT
# when that is set; results/bench/gpu.json is rewritten after every row, so a timeout keeps the rows
# measured. Memory: the updates run in passes of 128 envs (ppo.micro_batch_envs) because a
# 513-env minibatch of 32 steps of 128x128 depth keeps ~42 GB of activations (2.6 MiB per image
# for the smoke ResNet, measured on CPU); the scale=cpu state update case (1,026 envs x 128 steps
# of depth under these overrides) is dropped.
set -uo pipefail
out="${OUT:-/tmp/device_check}"; mkdir -p "$out"
if [ -d .gl ]; then for f in .gl/*.deb; do dpkg -x "$f" /; done; ldconfig; fi
mkdir -p /tmp/site && tar -xJf .devbundle/site.tar.xz -C /tmp/site || { echo "bundle unpack failed"; exit 1; }
export PYTHONPATH="/tmp/site:$PWD" PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
python3 scripts/check_render.py || export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
timeout 210 python3 -m pytest -q -m gpu -p no:cacheprovider tests 2>&1 | tee "$out/gpu_tests.log" | tail -15
timeout 270 python3 -m auxdistill.bench.app sim=gpu name=gpu env_steps=30 depth_steps=30 camera_size=128 \
    gpu_batch=256 "tasks=[FetchRearrange-v0]" \
    "train_overrides=['scale=smoke','scale.envs_per_task=171','obs=depth','obs.camera_size=128','ppo.rollout_steps=32','ppo.micro_batch_envs=128']" \
    '~update_cases.cpu_state' train_rounds=3 update_repeats=3 2>&1 | tee "$out/bench.log" | tail -25
cp results/bench/gpu.json "$out/" 2>/dev/null || true
# The short table last, also after a timeout (the JSON holds every row measured so far).
echo "== $(cat "$out/gpu.txt" 2>/dev/null); GPU tests: $(tail -1 "$out/gpu_tests.log" 2>/dev/null)"
python3 -c '
import json, sys
from auxdistill.bench.app import format_table
try:
    r = json.load(open("results/bench/gpu.json"))
except (OSError, ValueError) as exc:
    sys.exit(f"no benchmark rows: {exc}")
print("benchmark " + ("complete" if r.get("complete") else "PARTIAL (stopped early)"))
print(format_table(r))
' | tee "$out/table.txt"
