#!/usr/bin/env bash
# GPU session, part 3: scatter (default) against the gather option on the same card, node ordering, CUDA tests of both.
export PYTHONPATH=/tmp/site:$PWD
OUT=${OUT:-out}; mkdir -p "$OUT"
nvidia-smi --query-gpu=name --format=csv,noheader
timeout 120 python -m pytest tests/test_integrator.py -q -p no:cacheprovider -k "gather or accumulate" 2>&1 | tail -1
for acc in scatter gather; do
  timeout 200 python benchmarks/bench_cloth.py --device cuda --sizes 256 1024 --no-newton --repeats 5 --substeps 200 \
    --accumulate $acc --json "$OUT/acc_$acc.json" > "$OUT/acc_$acc.log" 2>&1
  echo "== $acc"; grep -E "^ +(256|1024|2048) +[0-9,]+ warpnet" "$OUT/acc_$acc.log"
done
timeout 60 python benchmarks/bench_cloth.py --device cuda --beam --accumulate gather --repeats 3 2>&1 | grep -E "beam|box|chain"
if [ -f benchmarks/bench_ordering.py ]; then
  timeout 120 python benchmarks/bench_ordering.py --device cuda:0 --n 1024 --substeps 200 > "$OUT/ordering.log" 2>&1
  grep -v -E "^Module|^Warp|CUDA Toolkit|Devices:|\"cpu\"|\"cuda|Kernel cache|/root/.cache" "$OUT/ordering.log" | tail -12
fi
