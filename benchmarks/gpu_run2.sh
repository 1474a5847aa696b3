#!/usr/bin/env bash
# GPU session, part 2: cloth 1024^2 against Newton, 2048^2 warpnet alone, per-launch profile, beams, prototypes.
export PYTHONPATH=/tmp/site:$PWD
OUT=${OUT:-out}; mkdir -p "$OUT"
timeout 300 python benchmarks/bench_cloth.py --device cuda --sizes 1024 --repeats 5 --substeps 500 \
  --json "$OUT/gpu_b.json" > "$OUT/cloth_b.log" 2>&1
timeout 120 python benchmarks/bench_cloth.py --device cuda --sizes 2048 --no-newton --repeats 3 --substeps 200 \
  --json "$OUT/gpu_c.json" > "$OUT/cloth_c.log" 2>&1
timeout 60 python benchmarks/bench_cloth.py --device cuda --beam > "$OUT/beam.log" 2>&1
timeout 60 python benchmarks/proto_kernels.py --device cuda --sizes 1024 2048 > "$OUT/proto.log" 2>&1
for f in cloth_b cloth_c beam proto; do
  echo "== $f"; grep -v -E "^Module|^Warp|CUDA Toolkit|Devices:|\"cpu\"|\"cuda|Kernel cache|/root/.cache" "$OUT/$f.log" | tail -25
done
