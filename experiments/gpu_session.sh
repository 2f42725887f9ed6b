#!/usr/bin/env bash
# One GPU session's measurements (run on the device machine after the wheels are installed):
# the kernels against their GPU peers with the old walks (Pallas fused walk, XLA voxel grid) and
# the new (Warp), then MJX grasp trials against C MuJoCo's rollout. Results land in $OUT.
set -uo pipefail
export PYTHONPATH=/tmp/gpusite:$PWD/src:$PWD/experiments PYTHONUNBUFFERED=1
out=${OUT:-/tmp/out}
mkdir -p "$out"
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | tee "$out/gpu.txt"
what=${1:-peers trials}
for w in $what; do
  case $w in
    peers)
      JAXZMS_WALK=fused JAXZMS_VOXEL=xla python3 experiments/bench_gpu_peers.py --out "$out" 2>&1 | tail -20
      JAXZMS_WALK=warp JAXZMS_VOXEL=warp python3 experiments/bench_gpu_peers.py --out "$out" 2>&1 | tail -20 ;;
    trials)
      python3 experiments/bench_trials.py --grasps 8 --trials-per-grasp 512 --out "$out" 2>&1 | tail -12 ;;
    worlds)
      python3 experiments/bench_worlds.py --settle mujoco --out "$out" 2>&1 | tail -20 ;;
  esac
done
