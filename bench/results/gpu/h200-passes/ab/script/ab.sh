#!/usr/bin/env bash
# Interleaved A/B of the step: this tree (new) against .gpu/ab_old's files (old), ROUNDS times.
set -u
export PYTHONPATH=/tmp/site PYTHONUNBUFFERED=1
FILES="warp_paper/model.py warp_paper/simulation/simulator.py warp_paper/simulation/modes.py warp_paper/solvers/amg/solver.py"
mkdir -p /tmp/ab_new
for f in $FILES; do mkdir -p /tmp/ab_new/$(dirname $f); cp $f /tmp/ab_new/$f; done
for r in $(seq 1 ${ROUNDS:-2}); do
  for v in new old; do
    src=/tmp/ab_new; [ $v = old ] && src=.gpu/ab_old
    for f in $FILES; do cp $src/$f $f; done
    timeout ${LIMIT:-150} python3 bench/bench_step.py --results "$OUT/$v$r" --device ${DEVICE:-cuda} --solver warp-amg --grids ${GRIDS:-317,708} ${STEPS:+--steps $STEPS} --no-peers 2>&1 | grep -E "^\| [0-9]" | cut -c1-60
  done
done
for f in $FILES; do cp /tmp/ab_new/$f $f; done
