#!/usr/bin/env bash
# One batched session on the GPU machine (see shared/gpu/README.md): install this checkout
# without dependencies, run the CUDA half of the test suite, the throughput benchmark and a
# quick Brazilian run. Logs and records go to $OUT. Usage: bash benchmarks/gpu_session.sh [budget_s]
set -u
export PYTHONUNBUFFERED=1 MPLBACKEND=Agg
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
budget=${1:-300}
start=$(date +%s)
left() { echo $(( budget - ($(date +%s) - start) )); }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
python3 -m pip install -q --no-index --no-deps --no-build-isolation -e . > "$OUT/pip.log" 2>&1 || echo "pip failed" >> "$OUT/pip.log"
python3 -c "import gouge_warp.kernels, warp as wp; wp.init(); print(wp.get_cuda_devices())" >> "$OUT/pip.log" 2>&1
# tests: only the CUDA parametrisation (this Warp build has no CPU compiler)
GOUGE_WARP_TEST_DEVICES=cuda:0 timeout $(( $(left) / 3 )) python3 -m pytest -q -p no:cacheprovider -k "cuda" \
  tests/test_engine.py tests/test_contact_analytics.py tests/test_bonds.py > "$OUT/tests.log" 2>&1
echo "tests rc=$?" >> "$OUT/tests.log"
timeout $(( $(left) * 2 / 3 )) python3 benchmarks/throughput.py --device cuda --n 1000 16000 64000 256000 --periodic no \
  --steps 2000 > "$OUT/throughput.log" 2>&1
echo "throughput rc=$?" >> "$OUT/throughput.log"
cp benchmarks/results/throughput.json "$OUT/throughput.json" 2>/dev/null
timeout $(( $(left) - 10 )) gouge-warp run brazilian --device cuda --out "$OUT/brazilian_quick" --quiet \
  > "$OUT/brazilian.log" 2>&1
echo "brazilian rc=$?" >> "$OUT/brazilian.log"
cp "$OUT/brazilian_quick/summary.json" "$OUT/brazilian_summary.json" 2>/dev/null
rm -rf "$OUT/brazilian_quick"
