#!/usr/bin/env bash
# Experiment 15's rounds on the GPU machine's 16 CPU cores (after gpu_wheels.sh's two calls):
# N shard processes side by side (JAX on CPU, as on the development machine), each stopped
# after T seconds; finished rounds are whole folders (staged), so a stopped round is simply
# not there. The rounds come back as $OUT/bench15.tgz (unpack into experiments/results/
# clutter_benchmark/ and run the script with --report).
#   bash experiments/gpu_bench15.sh          SET=unseen-test FIRST=8 N=14 T=540 by default
#   SENSOR=d435 LAYOUTS="pile" TAG=t ...       the sensor, layouts and --tag of every round
set -uo pipefail
# CoACD (a default dependency: without it unseen parts collide as one convex hull each, and the
# rounds are not the benchmark's) and any carried convex decompositions
for w in .gpu2/extra/*.whl; do [ -f "$w" ] && python3 -c "import zipfile,sys; zipfile.ZipFile(sys.argv[1]).extractall('/tmp/gpusite')" "$w"; done
mkdir -p /tmp/jaxzms_cache/convex && cp -r .gpu2/extra/convex/. /tmp/jaxzms_cache/convex/ 2>/dev/null
export JAXZMS_CACHE=/tmp/jaxzms_cache
PYTHONPATH=/tmp/gpusite python3 -c "import coacd" || { echo "gpu_bench15: coacd does not import"; exit 1; }
export PYTHONPATH=/tmp/gpusite:$PWD/src PYTHONUNBUFFERED=1 JAX_PLATFORMS=cpu
SET=${SET:-unseen-test}; FIRST=${FIRST:-8}; N=${N:-14}; T=${T:-540}; ROUNDS=${ROUNDS:-40}
SENSOR=${SENSOR:-ideal}; LAYOUTS=${LAYOUTS:-pile packed}; TAG=${TAG:-}
name=$SET; [ "$SENSOR" != ideal ] && name="${name}_$SENSOR"; [ -n "$TAG" ] && name="${name}_$TAG"
out=${OUT:-/tmp/out}; mkdir -p "$out"
for k in $(seq 0 $((N - 1))); do
  timeout "$T" python3 experiments/15_clutter_benchmark.py --set "$SET" --rounds "$ROUNDS" --first-seed "$FIRST" \
    --shard "$k/$N" --sensor "$SENSOR" --layouts $LAYOUTS ${TAG:+--tag "$TAG"} > "/tmp/b15_$k.log" 2>&1 &
done
wait
grep -h "cleared, success\|Error\|error" /tmp/b15_*.log | sort | uniq -c | tail -80
tar -C experiments/results/clutter_benchmark -czf "$out/bench15.tgz" "$name"
nproc; uptime
