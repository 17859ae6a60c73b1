#!/usr/bin/env bash
# The soft-hand simulator's GPU runs recorded in docs/performance.md, in one command.
#
# Usage on the GPU machine, after staging (docs/simulation.md, "GPU runs"):
#   export PYTHONPATH=/tmp/site; bash benchmarks/bench_sim_gpu.sh "$OUT"
# Writes all.log (everything printed) and results.json + table.md for each run:
#   chosen/  8 mm fingers (108 nodes / 220 tets each) at 5 and 10 substeps x 10 iterations,
#            1/64/1024/4096 worlds, tile solve auto (tiled below 100,000 FEM nodes);
#   base/    the previous default mesh (5.3 mm: 288 nodes / 765 tets) at 5 substeps, 1 and 1024
#            worlds, on the same card.
# The tiled-vs-untiled comparison in docs/performance.md came from --tile-solve on off (each new
# model size then recompiles the tiled kernels, 30-75 s on an H200: budget for it).
set -uo pipefail
out=${1:?usage: bench_sim_gpu.sh OUT_DIR}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
cd "$(dirname "$0")/.."
b=(python3 benchmarks/bench_sim.py --device cuda:0)
{
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv
  python3 -c "import warp as wp; wp.init(); print('warp', wp.__version__, [str(d) for d in wp.get_devices()])"
  "${b[@]}" --cell 0.008 --substeps 5 10 --worlds 1 64 1024 4096 --steps 10 --repeats 3 --warmup 3 \
    --label "8 mm fingers" --out "$out/chosen"
  "${b[@]}" --cell 0.0053 --substeps 5 --worlds 1 1024 --steps 10 --repeats 3 --warmup 3 \
    --label "previous default mesh" --out "$out/base"
} 2>&1 | tee "$out/all.log"
