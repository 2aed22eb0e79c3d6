#!/bin/bash
# after run.sh: usv-verify (nine arms, anytime) on the ten earlier targets, with hit rates
cd /work/main && . .venv/bin/activate
P=benchmarks/parts
while ! grep -q STAGE2-DONE $P/run.log && ! grep -q RUN2-DONE $P/run2.log; do sleep 20; done
OLD="paper-fig3-pa1 paper-fig3-pa2 paper-fig4-pa3 paper-fig4-pa4 pa1-thresholds-x0.35 pa3-lever-x0.3-small-init pa1-period-x16 pa4-period-x24 pa4-period-x40-lever-x0.3 pa1-thresholds-x0.5"
nice -n 10 python benchmarks/falsification.py --targets $OLD --methods usv-verify --anytime --part $P/usv_old.json
echo RUN3-DONE
