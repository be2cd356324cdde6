#!/usr/bin/env bash
# Reproduces the real-time tables of docs/realtime.md: `lwl bench realtime` (median of 3 runs
# per configuration) and `lwl bench growth`. Run on a quiet machine.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p lwl-cli
LWL=./target/release/lwl
echo "| config | update Hz | lookup Hz | update p50 / p99 / p99.9 / max µs | lookup p50 / p99 / p99.9 / max µs | fields per output | mean neighbours |"
echo "|---|---|---|---|---|---|---|"
for rt in 0 50; do
for cores in 1 2; do
  for nb in "" "--no-neighbours"; do
    runs=()
    for _ in 1 2 3; do runs+=("$($LWL bench realtime --cores $cores $nb --rt-priority $rt --seconds 5 --json)"); done
    printf '%s\n' "${runs[@]}" | python3 -c "
import json, statistics, sys
rs = [json.loads(l) for l in sys.stdin if l.strip()]
med = lambda f: statistics.median(f(r) for r in rs)
pct = lambda k: ' / '.join((f'{v:.1f}' if p == 'p50_us' else f'{v:.0f}') for p in ('p50_us', 'p99_us', 'p999_us', 'max_us') for v in [med(lambda r: r[k][p])])
name = f\"{rs[0]['cores']} core{'s' if rs[0]['cores'] > 1 else ''}, {'lists' if rs[0]['neighbours'] else 'exhaustive'}{', FIFO' if rs[0]['rt_priority'] else ''}\"
fields = '-'.join(str(f) for f in (min(rs[0]['fields']), max(rs[0]['fields'])))
nbs = f\"{med(lambda r: r['mean_neighbours']):.0f}\" if rs[0]['neighbours'] else '–'
print(f\"| {name} | {med(lambda r: r['update_hz']):.0f} | {med(lambda r: r['lookup_hz']):.0f} | {pct('update')} | {pct('lookup')} | {fields} | {nbs} |\")
"
  done
done
done
$LWL bench growth --dataset arm7 --points 20000 --checkpoints 4 --calls 300
$LWL bench growth --dataset cross20d --points 20000 --checkpoints 4 --calls 300
