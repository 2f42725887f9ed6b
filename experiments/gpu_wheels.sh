#!/usr/bin/env bash
# The GPU machine's missing packages in two device calls instead of four (run from the repo root):
# warp-lang without its CPU compiler (warp-clang.so; a GPU compiles through NVRTC) or its
# examples, mujoco + mujoco-mjx, both unpacked and xz-compressed, and the small pure wheels, cut
# into parts of PART bytes in .gpu2/cK/ (ignored by git). Then, back to back on one warm machine:
#   call 1: bash .gpu2/c1/step.sh                     carry [".gpu2/c1"]
#   call 2: bash .gpu2/c2/step.sh && BUDGET=500 bash experiments/gpu_session.sh walk peers
#                                                     carry [".gpu2/c2"]
#   later calls on the same warm machine: bash experiments/gpu_session.sh grad trials (or worlds)
# step.sh unpacks everything into /tmp/gpusite once the last part has arrived.
set -euo pipefail
cd "$(git rev-parse --show-toplevel)"
PART=${PART:-52000000}
grep -qx '/.gpu2/' .git/info/exclude 2>/dev/null || echo '/.gpu2/' >> .git/info/exclude
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
plat=(--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 --platform manylinux_2_17_x86_64
      --platform manylinux2014_x86_64)
get() { python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
          "${plat[@]}" -d "$1" "${@:2}" 2>&1 | grep -v '^WARNING' || true; }
get "$work/big" warp-lang==1.18.0 mujoco==3.17.0 mujoco-mjx==3.17.0
get "$work/small" tyro docstring-parser typeguard trimesh plyfile absl-py etils coacd
mkdir -p "$work/warp" "$work/mujoco" "$work/pack/small"
(cd "$work/warp" && unzip -q "$work"/big/warp_lang-*.whl && rm -rf warp/bin/warp-clang.so warp/examples warp/tests)
(cd "$work/mujoco" && for w in "$work"/big/mujoco-*.whl "$work"/big/mujoco_mjx-*.whl; do unzip -q -o "$w"; done)
tar -C "$work/warp" -cf - . | xz -6 -T0 > "$work/pack/warp_nocpu.tar.xz"
tar -C "$work/mujoco" -cf - . | xz -6 -T0 > "$work/pack/mujoco_site.tar.xz"
cp "$work"/small/*.whl "$work/pack/small/"
rm -rf .gpu2 && mkdir -p .gpu2
tar -C "$work/pack" -cf - . | split -b "$PART" -d -a 3 - "$work/p2_"
n=$(ls "$work"/p2_* | wc -l)
k=0
for p in "$work"/p2_*; do
  k=$((k + 1)); mkdir -p .gpu2/c$k; mv "$p" .gpu2/c$k/
  cat > .gpu2/c$k/step.sh <<EOF
#!/usr/bin/env bash
# part $k of $n of the GPU packages; the last one unpacks them into /tmp/gpusite
set -e
here=\$(cd "\$(dirname "\$0")" && pwd)
mkdir -p /tmp/gp2 && cp "\$here"/p2_* /tmp/gp2/
if [ "\$(ls /tmp/gp2 | wc -l)" -lt $n ]; then echo "gpu2: \$(ls /tmp/gp2 | wc -l) of $n parts"; exit 0; fi
if [ ! -f /tmp/gpusite/.done2 ]; then
  rm -rf /tmp/gpx && mkdir -p /tmp/gpx /tmp/gpusite && cat /tmp/gp2/p2_* | tar -C /tmp/gpx -xf -
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/gpusite /tmp/gpx/small/*.whl
  tar -C /tmp/gpusite -xJf /tmp/gpx/mujoco_site.tar.xz && tar -C /tmp/gpusite -xJf /tmp/gpx/warp_nocpu.tar.xz
  touch /tmp/gpusite/.done2
fi
echo "gpu2: installed in /tmp/gpusite"
EOF
  chmod +x .gpu2/c$k/step.sh
done
du -sh .gpu2/c*
