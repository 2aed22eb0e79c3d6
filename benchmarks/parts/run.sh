#!/bin/bash
# session-11 reruns of the falsification benchmark (parts merged into falsification_results.json)
cd /work/main && . .venv/bin/activate
P=benchmarks/parts
LOOP="pa1-hold-off-retriggered pa1-tap-take-back pa1-lever-frozen-in-auto pa1-grace-growing"
nice -n 10 python benchmarks/falsification.py --targets pa1-small-init-unfaulted --anytime --part $P/control.json
nice -n 10 python benchmarks/falsification.py --targets $LOOP --methods usv-verify --anytime --hit-n 128 64 --part $P/loop_usv.json
echo STAGE2-DONE
