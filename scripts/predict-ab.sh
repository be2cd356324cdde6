#!/usr/bin/env bash
# Sets one build's cross2d prediction time against another's by interleaved runs (see
# speed-ab.sh for why interleaved), with the update times of the same runs, so that the
# old build's predict/update ratio carries its 12-15 update time over to its prediction.
# Usage: scripts/predict-ab.sh NEW_LWL OLD_LWL [PAIRS, default 21] | python3 scripts/predict-ab.py
# Prints one line per run: protocol, build, pair, test-set predict_us, latency predict mean
# and p50, fields, update_us, latency update mean.
set -euo pipefail
new=${1:?NEW_LWL}
old=${2:?OLD_LWL}
pairs=${3:-21}
ref="--set init_d=50 --set init_alpha=250 --set w_gen=0.2"
for i in $(seq 1 "$pairs"); do
  for proto in "500x20:--points 500 --epochs 20" "stream:--stream 100000"; do
    tag=${proto%%:*}
    if ((i % 2)); then order="new old"; else order="old new"; fi
    for which in $order; do
      if [ "$which" = new ]; then bin=$new; else bin=$old; fi
      # shellcheck disable=SC2086 # the flags are words on purpose
      taskset -c 1 "$bin" eval --algo lwpr --dataset cross2d ${proto#*:} --seed 1 $ref --latency 10000 --json |
        python3 -c "import json,sys; d=json.load(sys.stdin); l=d['latency']['predict_us']; print('$tag $which $i', d['predict_us'], l['mean'], l['p50'], d['n_rfs'][0], d['update_us'], d['latency']['update_us']['mean'])"
    done
  done
done
