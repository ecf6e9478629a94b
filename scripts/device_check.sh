#!/usr/bin/env bash
# The GPU check, run ON a lent NVIDIA machine (no network there) from the repository root, with
# .devbundle/ (python3 scripts/build_device_bundle.py, run here first) and .gl/ (Vulkan/EGL
# loaders, see the device notes) carried along. Installs nothing from the network. Budget: under
# 8 minutes. Output also lands in $OUT when that is set; results/bench/gpu.json is rewritten after
# every row, so a timeout keeps the rows measured. The short table comes last.
#
# physx_cuda needs PhysX's GPU library, which SAPIEN downloads on first use (tasks/physx_gpu.py);
# carry it as .physx/libPhysXGpu_64.so where you have it. With it: the GPU-marked tests, then the
# benchmark at 6 tasks x 171 = 1,026 physx_cuda sub-scenes with 128x128 depth. Without it (the
# probe below says why): the tests that need only CUDA (those marked physx_cuda are deselected;
# the probe's line says why), and the benchmark with physx_cpu workers on the machine's cores and the learner on
# the GPU (depth rows render on the GPU), the update phases at 1,026 envs of 128x128 depth included.
# Memory: the updates run in passes of 128 envs (ppo.micro_batch_envs) because a 513-env
# minibatch of 32 steps of 128x128 depth keeps ~42 GB of activations (2.6 MiB per image for the
# smoke ResNet, measured on CPU).
set -uo pipefail
out="${OUT:-/tmp/device_check}"; mkdir -p "$out"
rm -f results/bench/gpu.json  # a warm machine keeps the last run's rows
if [ -d .gl ]; then for f in .gl/*.deb; do dpkg -x "$f" /; done; ldconfig; fi
mkdir -p /tmp/site && tar -xJf .devbundle/site.tar.xz -C /tmp/site || { echo "bundle unpack failed"; exit 1; }
export PYTHONPATH="/tmp/site:$PWD" PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$out/gpu.txt"
render=ok
if ! python3 scripts/check_render.py; then
    export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
    # still no renderer: measure without depth rather than lose every row after the first depth one
    python3 scripts/check_render.py || render=none
fi
echo "rendering: $render"
if [ -f .physx/libPhysXGpu_64.so ]; then
    dir=$(python3 -c 'from tasks.physx_gpu import library_dir; print(library_dir())')
    mkdir -p "$dir" && cp .physx/libPhysXGpu_64.so "$dir/"
fi
if timeout -k 5 40 python3 -c 'from tasks.physx_gpu import require_physx_gpu; require_physx_gpu(20)' \
        > "$out/physx_gpu.txt" 2>&1; then
    physx="physx_cuda"; marks="gpu"
else
    physx="physx_cpu (no PhysX GPU library: $(tail -1 "$out/physx_gpu.txt" | cut -c1-160))"
    marks="gpu and not physx_cuda"  # the probe's answer stands: pytest does not ask again
fi
echo "simulation: $physx"
timeout -k 10 150 python3 -m pytest -q -rs -m "$marks" -p no:cacheprovider tests 2>&1 | tee "$out/gpu_tests.log" | tail -15
depth128="'obs=depth','obs.camera_size=128','ppo.micro_batch_envs=128'"
depth_steps=40
case1026=depth_128_1026_envs
if [ "$render" = none ]; then depth128="'obs=state'"; depth_steps=0; case1026=state_1026_envs; fi
if [ "$physx" = "physx_cuda" ]; then
    # the update case "smoke" runs at the training overrides' 1,026 envs (depth_64 would too)
    timeout -k 10 240 python3 -m auxdistill.bench.app sim=gpu name=gpu env_steps=30 depth_steps=$depth_steps \
        camera_size=128 gpu_batch=256 "tasks=[FetchRearrange-v0]" \
        "train_overrides=['scale=smoke','scale.envs_per_task=171',$depth128,'ppo.rollout_steps=32']" \
        '~update_cases.cpu_state' '~update_cases.depth_64' train_rounds=3 update_repeats=3 \
        rebuild_repeats=2 2>&1 | tee "$out/bench.log" | tail -25
else
    timeout -k 10 240 python3 -m auxdistill.bench.app sim=cpu sim.num_workers=14 sim.device=cuda name=gpu \
        env_steps=300 depth_steps=$depth_steps camera_size=128 rebuild_repeats=0 \
        "train_overrides=['scale=smoke','scale.envs_per_task=14','ppo.rollout_steps=32']" \
        '~update_cases.cpu_state' '~update_cases.depth_64' \
        "+update_cases.$case1026=['scale.envs_per_task=171',$depth128]" \
        train_rounds=3 update_repeats=2 2>&1 | tee "$out/bench.log" | tail -25
fi
cp results/bench/gpu.json "$out/" 2>/dev/null || true
# PhysX's GPU buffers (GPUMemoryConfig in tasks/world/env.py) say so on overflow, then drop contacts
# or pairs: count its warnings, so a too-small buffer at 1,026 sub-scenes is not missed.
physx_warnings=$(cat "$out/gpu_tests.log" "$out/bench.log" 2>/dev/null | grep -ciE "overflow|needs to increase")
# The short table last, also after a timeout (the JSON holds every row measured so far).
echo "== $(cat "$out/gpu.txt" 2>/dev/null); simulation: $physx; GPU tests (-m '$marks'): $(tail -1 "$out/gpu_tests.log" 2>/dev/null)"
echo "PhysX buffer warnings (overflow / needs to increase) in the logs: $physx_warnings"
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
