#!/usr/bin/env bash
# Sets one build's cross20d update time against another's by interleaved runs (see
# speed-ab.sh for why interleaved).
# Usage: scripts/speed-ab20.sh NEW_LWL OLD_LWL [PAIRS, default 15] [EXTRA_OLD_FLAGS]
# Both binaries run the reference's settings (issue 2) on a 100,000-point cross20d stream,
# seed 2, pinned to CPU 1, without `--latency`; the order within a pair alternates.
# EXTRA_OLD_FLAGS go to the old build only: commit `75d9695` (the latency table's build)
# needs `--set reference_steps=true` to run today's default rules. Prints the medians of
# both builds' mean update times and the median of the per-pair ratios NEW/OLD.
set -euo pipefail
new=${1:?NEW_LWL}
old=${2:?OLD_LWL}
pairs=${3:-15}
old_extra=${4:-}
ref="--set init_d=0.25 --set init_alpha=250 --set w_gen=0.2 --set diag_only=false
  --set meta=true --set meta_rate=250 --set w_prune=0.7"
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for i in $(seq 1 "$pairs"); do
  if ((i % 2)); then order="new old"; else order="old new"; fi
  for which in $order; do
    if [ "$which" = new ]; then bin=$new; extra=""; else bin=$old; extra=$old_extra; fi
    # shellcheck disable=SC2086 # the flags are words on purpose
    taskset -c 1 "$bin" eval --algo lwpr --dataset cross20d --stream 100000 --seed 2 $ref \
      $extra --json |
      python3 -c "import json,sys; print('$which $i', json.load(sys.stdin)['update_us'])" >>"$out"
  done
done
python3 - "$out" <<'PY'
import statistics as st, sys
runs = {}
for line in open(sys.argv[1]):
    which, i, us = line.split()
    runs[(which, i)] = float(us)
pairs = sorted({i for _, i in runs}, key=int)
new = [runs[("new", i)] for i in pairs]
old = [runs[("old", i)] for i in pairs]
print(f"cross20d: {len(pairs)} pairs; mean update µs new {st.median(new):.2f}, "
      f"old {st.median(old):.2f}; median ratio new/old {st.median(a / b for a, b in zip(new, old)):.3f}")
PY
