#!/usr/bin/env bash
# One GPU session's measurements, run on the device machine from the repo root after the wheels
# are installed (experiments/gpu_wheels.sh). Stages run in the order given, smallest first by
# default, each under its own `timeout`, each writing its output to $OUT/<stage>.log as it runs
# (tee: a stage that times out keeps what it printed), with a progress line every 30 s, and all
# of them within BUDGET seconds (a device call ends at 600 s: leave room for the wheels' step).
#
# Usage: bash experiments/gpu_session.sh [--quick] [stage ...]     (default: walk peers grad trials)
#   walk    the key number first: warp_sorted and each of its variants (warp_sorted_hashed, _dense,
#           _split, _lean; WALKS=comma-separated picks others) against Warp's HashGrid on the ZMS rows
#           (sphere and scene 1 M at rho 4 and 8 mm, scene 36,680 at 4 and 8 mm, 256 clouds x 40 k at
#           4 mm), with the builds, the walk kernel alone and the fixed cost of a Warp call
#   walkcb  a diagnostic: warp_sorted and warp_sorted2 on the 1 M and 36,680 rows with XLA's
#           command buffers (CUDA graphs) off, XLA_FLAGS=--xla_gpu_enable_command_buffer= (against
#           the walk stage's rows: what graph capture does to the Warp FFI calls)
#   peers   the same rows with every walk side by side (fused, warp, warp_sorted) and the XLA voxel
#           grid against torch; then the Warp voxel grid's rows
#   grad    bench_grad at 1 M points: the default walk's gradient, then warp_sorted's
#   trials  MJX grasp trials against C MuJoCo's rollout (bench_trials)
#   worlds  settled worlds, rendering, clouds (bench_worlds)
# --quick: the benchmarks' small sizes (a CPU check of this script: bash experiments/gpu_session.sh
# --quick walk peers). Limits: LIMIT_<stage>=seconds overrides a stage's; BUDGET (default 540) caps
# them all together; IMPLS (comma-separated) the walks of `peers`; OUT (default /tmp/out) is where
# the logs and tables go; PYTHON (default python3) the interpreter.
set -uo pipefail
export PYTHONPATH=/tmp/gpusite:$PWD/src:$PWD/experiments PYTHONUNBUFFERED=1
out=${OUT:-/tmp/out}
mkdir -p "$out"
py=${PYTHON:-python3}
quick=()
if [ "${1:-}" = "--quick" ]; then quick=(--quick); shift; fi
stages=("$@")
[ ${#stages[@]} -eq 0 ] && stages=(walk peers grad trials)
budget=${BUDGET:-540}
start=$SECONDS
{ nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>/dev/null || echo "no nvidia-smi (CPU)"; } \
  | tee "$out/gpu.txt"
echo "stages: ${stages[*]} (budget ${budget} s); logs in $out" | tee "$out/summary.txt"

declare -A limit=([walk]=300 [walkcb]=150 [peers]=300 [grad]=180 [trials]=300 [worlds]=300)

run() {  # run <stage> <seconds> <command...>: one command of a stage, appended to its log
  local stage=$1 secs=$2 t0=$SECONDS
  shift 2
  local left=$((budget - (SECONDS - start)))
  [ "$secs" -gt "$left" ] && secs=$left
  if [ "$secs" -lt 20 ]; then
    echo "== [$stage] skipped: ${left} s of the budget left" | tee -a "$out/$stage.log" "$out/summary.txt"
    return 0
  fi
  echo "== [$stage] $(date -u +%H:%M:%S) start, limit ${secs} s: $*" | tee -a "$out/$stage.log"
  ( while sleep 30; do echo "== [$stage] still running, $((SECONDS - t0)) s" | tee -a "$out/$stage.log"; done ) &
  local beat=$!
  timeout -k 10 "$secs" "$@" 2>&1 | tee -a "$out/$stage.log"
  local rc=${PIPESTATUS[0]}
  kill "$beat" 2>/dev/null
  wait "$beat" 2>/dev/null
  local what="rc $rc"
  [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ] && what="TIMED OUT at ${secs} s (what it printed is in $stage.log)"
  echo "== [$stage] $what after $((SECONDS - t0)) s" | tee -a "$out/$stage.log" "$out/summary.txt"
}

peers=experiments/bench_gpu_peers.py
for stage in "${stages[@]}"; do
  secs=${limit[$stage]:-300}
  var=LIMIT_$stage
  secs=${!var:-$secs}
  : > "$out/$stage.log"
  case $stage in
    walk)
      run walk "$secs" "$py" "$peers" ${quick[@]+"${quick[@]}"} --impls "${WALKS:-sorted_all}" --parts zms,batch \
        --out "$out" ;;
    walkcb)
      run walkcb "$secs" env XLA_FLAGS="${XLA_FLAGS:-} --xla_gpu_enable_command_buffer=" "$py" "$peers" \
        ${quick[@]+"${quick[@]}"} --impls warp_sorted,warp_sorted2 --parts zms --out "$out/walkcb" ;;
    peers)
      impls=()  # the benchmark's default: fused, warp, warp_sorted on a GPU (blocked for fused on a CPU)
      [ -n "${IMPLS:-}" ] && impls=(--impls "$IMPLS")
      run peers "$secs" env JAXZMS_VOXEL=xla "$py" "$peers" ${quick[@]+"${quick[@]}"} ${impls[@]+"${impls[@]}"} \
        --out "$out"
      run peers 120 env JAXZMS_VOXEL=warp "$py" "$peers" ${quick[@]+"${quick[@]}"} --parts voxel --out "$out" ;;
    grad)
      sizes=(--sizes 1000000 --repeats 5)
      [ ${#quick[@]} -gt 0 ] && sizes=(--sizes 20000 --repeats 2)
      run grad "$((secs / 2))" "$py" experiments/bench_grad.py "${sizes[@]}" --no-first-call
      run grad "$((secs / 2))" env JAXZMS_WALK=warp_sorted "$py" experiments/bench_grad.py "${sizes[@]}" \
        --no-first-call ;;
    trials)
      run trials "$secs" "$py" experiments/bench_trials.py --grasps 8 --trials-per-grasp 512 --out "$out" ;;
    worlds)
      run worlds "$secs" "$py" experiments/bench_worlds.py ${quick[@]+"${quick[@]}"} --settle mujoco --out "$out" ;;
    *)
      echo "== unknown stage $stage (walk walkcb peers grad trials worlds)" | tee -a "$out/summary.txt" ;;
  esac
done
echo "== done after $((SECONDS - start)) s" | tee -a "$out/summary.txt"
