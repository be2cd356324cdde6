#!/usr/bin/env bash
# Sets one build's cross2d update time against another's by interleaved runs, so that the
# host's drift (±40 % within minutes on this project's VM) cancels out of the ratio.
# Usage: scripts/speed-ab.sh NEW_LWL OLD_LWL [PAIRS, default 21] [predict]
# Both binaries run the reference's settings (issue 2) on cross2d, 500 points × 20 epochs
# and a 100,000-point stream, seed 1, `--latency 10000`, pinned to CPU 1; the order within
# a pair alternates. Each build runs its own default rule set: commit `75d9695`, which
# measured the README's `--latency` table, defaulted to `steps=guarded`, the rules of that
# table's cross2d rows, so its times are the table's at the day's host speed. Prints, per
# protocol, the medians of both builds' mean update times
# and of the per-pair ratios NEW/OLD of the mean and of the p50 of 10,000 timed updates.
# The old build must accept the same `lwl eval` flags (any build since `--latency` did).
# With `predict`, the same runs' predictions as well: per protocol and figure (the test-set
# mean `predict_us`, the mean and p50 of 10,000 timed calls), both builds' medians, the
# median pair ratio, and the estimate at the 12-15 host speed: the old build's 12-15 update
# time (1.01 µs on 500×20, 1.25 on the stream) × its predict/update ratio in the same runs
# × the pair ratio, against the reference's 0.9 and 1.0 µs per prediction.
set -euo pipefail
new=${1:?NEW_LWL}
old=${2:?OLD_LWL}
pairs=${3:-21}
mode=${4:-}
ref="--set init_d=50 --set init_alpha=250 --set w_gen=0.2"
out=$(mktemp)
trap 'rm -f "$out"' EXIT
for i in $(seq 1 "$pairs"); do
  for proto in "500x20:--points 500 --epochs 20" "stream:--stream 100000"; do
    tag=${proto%%:*}
    if ((i % 2)); then order="new old"; else order="old new"; fi
    for which in $order; do
      if [ "$which" = new ]; then bin=$new; else bin=$old; fi
      # shellcheck disable=SC2086 # the flags are words on purpose
      taskset -c 1 "$bin" eval --algo lwpr --dataset cross2d ${proto#*:} --seed 1 $ref \
        --latency 10000 --json |
        python3 -c "import json,sys; d=json.load(sys.stdin); l=d['latency']; print('$tag $which $i', d['update_us'], l['update_us']['p50'], d['predict_us'], l['predict_us']['mean'], l['predict_us']['p50'])" >>"$out"
    done
  done
done
python3 - "$out" "$mode" <<'EOF'
import statistics as st, sys
rows = [l.split() for l in open(sys.argv[1])]
for tag in ("500x20", "stream"):
    runs = {(r[1], r[2]): tuple(map(float, r[3:])) for r in rows if r[0] == tag}
    pairs = sorted({r[2] for r in rows if r[0] == tag}, key=int)
    new = [runs[("new", i)] for i in pairs]
    old = [runs[("old", i)] for i in pairs]
    mean_ratio = st.median(a[0] / b[0] for a, b in zip(new, old))
    p50_ratio = st.median(a[1] / b[1] for a, b in zip(new, old))
    print(f"{tag}: {len(pairs)} pairs; mean update µs new {st.median(a[0] for a in new):.3f}, "
          f"old {st.median(b[0] for b in old):.3f}; median ratio new/old: mean {mean_ratio:.3f}, "
          f"p50 {p50_ratio:.3f}")
    if sys.argv[2] != "predict":
        continue
    upd_1215, ref_us = {"500x20": (1.01, 0.9), "stream": (1.25, 1.0)}[tag]
    for j, name in ((2, "test-set mean"), (3, "latency mean"), (4, "latency p50")):
        ratio = st.median(a[j] / b[j] for a, b in zip(new, old))
        old_per_update = st.median(b[j] / b[0] for b in old)
        est = upd_1215 * old_per_update * ratio
        new_us = st.median(a[j] for a in new)
        print(f"  predict {name}: new {new_us:.3f}, old {st.median(b[j] for b in old):.3f} µs; "
              f"ratio {ratio:.3f}; at the 12-15 host speed {est:.3f} µs = {ref_us / est:.2f}x "
              f"the reference; direct {ref_us / new_us:.2f}x")
EOF
