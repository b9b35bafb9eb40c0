#!/bin/sh
# Test 3 on the full dynamics: the three laws (FULL_GAINS, the compliant-plant option) over
# the 20 seeded random ICs of the ideal plant's compare, 5 s each, on a 2-process pool at
# nice 15 (the box's 2 cores are shared). metrics.json -> docs/full_dynamics/test3_full.json.
set -e
nice -n 15 timeout 9000 .venv/bin/tdacm experiment compare --plant full --workers 2 \
    --out runs/test3_full --log-level INFO 2> docs/full_dynamics/test3_full.log
cp runs/test3_full/metrics.json docs/full_dynamics/test3_full.json
