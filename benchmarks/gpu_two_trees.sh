#!/usr/bin/env bash
# One device call that runs the reference runs from a pinned commit and, beside them, the CUDA
# tests of the working tree (two trees, two installs, one Warp):
#   call 1 (carry .gpu/a):            mkdir -p /tmp/wparts && cp .gpu/a/part_* /tmp/wparts/
#   call 2 (carry .gpu/b .gpu/clean.tar): COMMIT=<sha of clean.tar> bash benchmarks/gpu_two_trees.sh
# .gpu/clean.tar is `git archive <sha>` (git-ignored). The references use gpu_session.sh's refs
# mode from that tree (/tmp/clean, installed to /tmp/pkg); the working tree is installed to
# /tmp/pkg2 and tested from /tmp/tree2, so neither shadows the other. A later call on the same
# warm machine continues the references: cd /tmp/clean && bash benchmarks/gpu_session.sh resume.
set -u
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT" /tmp/clean
here=$PWD
tar -xf .gpu/clean.tar -C /tmp/clean && ln -sfn "$here/.gpu" /tmp/clean/.gpu
(cd /tmp/clean && GOUGE_WARP_COMMIT=${COMMIT:-unknown} REFS="${REFS:-oedometer shear}" REF_WALL=${REF_WALL:-520} \
  MAIN_END=${MAIN_END:-545} TESTS_T=${TESTS_T:-100} bash benchmarks/gpu_session.sh refs > "$OUT/refs.log" 2>&1) &
refs=$!
until [ -d /tmp/tree ] || ! kill -0 $refs 2>/dev/null; do sleep 5; done  # Warp set up, references starting
rm -rf /tmp/pkg2 /tmp/tree2 && mkdir -p /tmp/pkg2
cp -r gouge_warp /tmp/pkg2/gouge_warp && cp -r kernels /tmp/pkg2/gouge_warp/kernels && cp -r scenarios /tmp/pkg2/gouge_warp/scenarios
cp -r . /tmp/tree2 && rm -rf /tmp/tree2/gouge_warp /tmp/tree2/.gpu && ln -s /tmp/pkg2/gouge_warp /tmp/tree2/gouge_warp
cd /tmp/tree2
export PYTHONPATH=/tmp/pkg2:/tmp/gpusite PYTHONUNBUFFERED=1 MPLBACKEND=Agg
GOUGE_WARP_TEST_DEVICES=cuda timeout ${TESTS2_T:-240} python3 -m pytest -q -p no:cacheprovider -k cuda tests/ \
  > "$OUT/tests_worktree_cuda.log" 2>&1
echo "worktree CUDA tests rc=$?"; tail -n 8 "$OUT/tests_worktree_cuda.log"
timeout ${TP_T:-120} python3 benchmarks/throughput.py --device cuda --n 1000 16000 64000 --periodic no --steps 2000 \
  --precision float64 --no-save > "$OUT/throughput_worktree.log" 2>&1
echo "worktree throughput rc=$? (beside the reference runs: not an idle GPU)"; grep "N=" "$OUT/throughput_worktree.log"
wait $refs
tail -n 25 "$OUT/refs.log"
