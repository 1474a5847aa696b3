#!/usr/bin/env bash
# GPU session, part 1 (run on the device machine after warp is installed in /tmp/site): CUDA tests, spin-up
# throughput, drape 256^2 with and without self-contact, cloth grids up to 512^2 against Newton.
export PYTHONPATH=/tmp/site:$PWD
OUT=${OUT:-out}; mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
timeout 200 python -m pytest tests/test_forces.py tests/test_integrator.py tests/test_validation.py \
  tests/test_colliders.py tests/test_self_contact.py tests/test_wind.py -q -p no:cacheprovider > "$OUT/tests.log" 2>&1
tail -3 "$OUT/tests.log"
for nw in box chain; do
  timeout 60 python -c "from warpnet.cli import main; main(['run','--network','$nw','--device','cuda:0','--no-usd',
    '--no-plot','--out','/tmp/su_$nw','--no-progress'])" 2>&1 | grep -E "^(Y_min|float64|dt =)"
done
timeout 200 python benchmarks/bench_drape.py --device cuda:0 --resolution 256 --out "$OUT" > "$OUT/drape.log" 2>&1
grep '^{' "$OUT/drape.log" | cut -c1-600
timeout 240 python benchmarks/bench_cloth.py --device cuda --sizes 32 64 128 256 512 --repeats 5 --substeps 500 \
  --json "$OUT/gpu_a.json" > "$OUT/cloth_a.log" 2>&1
grep -v -E "^Module|^Warp|CUDA Toolkit|Devices:|\"cpu\"|\"cuda|Kernel cache|/root/.cache" "$OUT/cloth_a.log" | tail -45
