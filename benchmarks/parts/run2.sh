#!/bin/bash
# the baselines on the four loop faults: one seed (numpy engine, ~0.1 s per simulation batched)
cd /work/main && . .venv/bin/activate
P=benchmarks/parts
LOOP="pa1-hold-off-retriggered pa1-tap-take-back pa1-lever-frozen-in-auto pa1-grace-growing"
nice -n 10 python benchmarks/falsification.py --targets $LOOP --methods uniform psy-taliro-uniform --seeds 1 --hit-n 0 0 --part $P/loop_base.json
echo RUN2-DONE
