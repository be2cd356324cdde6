#!/usr/bin/env bash
# Reproduces the LWPR figures reported on issue 2 (accuracy, fields, speed). Long: run on
# a quiet machine. Usage: [SEEDS="6 7 8 9 10"] scripts/lwpr-figures.sh [section...]
# (sections: cross, arm, latency; SEEDS, default 1-5, are the seeds of the "ref" rows).
# LWL=path runs that binary instead of building this checkout (to set two builds' rows
# side by side).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${LWL:-}" ]; then
  cargo build --release -q -p lwl-cli
  LWL=./target/release/lwl
fi
D=../shared/data
summary() { python3 -c "
import json,sys
r=json.load(sys.stdin)
print(' '.join(sys.argv[1:]), '| nMSE', round(r['nmse_mean'],4), [round(v,3) for v in r['nmse']] if len(r['nmse'])>1 else '', '| fields', r['n_rfs'], '| proj', round(r['mean_projections'],2), '| us/update', round(r['update_us'],2), '| us/predict', round(r['predict_us'],2))
" "$@"; }
REF2="--set init_d=50 --set init_alpha=250 --set w_gen=0.2"
# The default rules are the reference library's (`steps=reference`); the other two rule sets:
GS="--set steps=guarded"
BS="--set steps=bounded"
OURS2="--set init_d=50 --set init_alpha=250 --set w_gen=0.3 --set init_lambda=0.99 --set kernel=bisquare"
REF10="--set init_d=0.25 --set init_alpha=250 --set w_gen=0.2 --set diag_only=false --set meta=true --set meta_rate=250 --set w_prune=0.7"
OURS10="--set init_d=50 --set init_alpha=250 --set w_gen=0.2 --set diag_only=false --set meta=true --set w_prune=0.7"
OURS20="--set init_d=20 --set init_alpha=250 --set w_gen=0.2 --set diag_only=false --set meta=true --set w_prune=0.7 --set penalty=1e-7"
ARM="--train $D/arm7_train.csv --test $D/arm7_test.csv --targets tau1,tau2,tau3,tau4,tau5,tau6,tau7 --normalize"
ARMSET="--set init_d=0.5 --set init_alpha=1000"
SEEDS=${SEEDS:-1 2 3 4 5}
sections=${*:-cross arm latency}
for section in $sections; do
  case $section in
    cross)
      for rules in "" "$GS" "$BS"; do
        name="ref${rules:+ + ${rules#--set }}"
        for s in $SEEDS; do $LWL eval --algo lwpr --dataset cross2d --points 500 --epochs 20 --seed $s $REF2 $rules --json | summary "cross2d 500x20 $name seed $s"; done
        for s in $SEEDS; do $LWL eval --algo lwpr --dataset cross2d --stream 100000 --seed $s $REF2 $rules --json | summary "cross2d stream $name seed $s"; done
        for s in $SEEDS; do $LWL eval --algo lwpr --dataset cross10d --stream 100000 --seed $s $REF10 $rules --json | summary "cross10d $name seed $s"; done
        for s in $SEEDS; do $LWL eval --algo lwpr --dataset cross20d --stream 100000 --seed $s $REF10 $rules --json | summary "cross20d $name seed $s"; done
      done
      for rules in "" "$GS" "$BS"; do
        name="ours${rules:+ + ${rules#--set }}"
        for s in 1 2 3 4 5; do $LWL eval --algo lwpr --dataset cross2d --points 500 --epochs 20 --seed $s $OURS2 $rules --json | summary "cross2d 500x20 $name seed $s"; done
        for s in 1 2 3 4 5; do $LWL eval --algo lwpr --dataset cross2d --stream 100000 --seed $s $OURS2 $rules --json | summary "cross2d stream $name seed $s"; done
        for s in 1 2 3; do $LWL eval --algo lwpr --dataset cross10d --stream 100000 --seed $s $OURS10 $rules --json | summary "cross10d $name seed $s"; done
        for s in 1 2 3; do $LWL eval --algo lwpr --dataset cross20d --stream 100000 --seed $s $OURS20 $rules --json | summary "cross20d $name seed $s"; done
      done
      ;;
    arm)
      for rules in "$GS" "$BS" ""; do
        name="${rules:+${rules#--set }}"; name="${name:-steps=reference}"
        $LWL eval --algo lwpr $ARM --epochs 1 --seed 1 $ARMSET $rules --json | summary "arm7 21-D shuffle 1 epoch, $name"
        $LWL eval --algo lwpr $ARM --epochs 1 --order temporal --seed 1 $ARMSET $rules --json | summary "arm7 21-D temporal 1 epoch, $name"
        $LWL eval --algo lwpr $ARM --epochs 5 --seed 1 $ARMSET $rules --json | summary "arm7 21-D shuffle 5 epochs, $name"
        $LWL eval --algo lwpr $ARM --epochs 5 --order temporal --seed 1 $ARMSET $rules --json | summary "arm7 21-D temporal 5 epochs, $name"
      done
      $LWL eval --algo lwpr $ARM --epochs 5 --irrelevant 29 --seed 1 --set init_d=0.1 --set init_alpha=1000 $GS --json | summary "arm7 50-D shuffle 5 epochs, init_d 0.1, guarded"
      $LWL eval --algo lwpr $ARM --epochs 5 --irrelevant 29 --seed 1 --set init_d=0.1 --set init_alpha=1000 $BS --json | summary "arm7 50-D shuffle 5 epochs, init_d 0.1, bounded"
      $LWL eval --algo lwpr $ARM --epochs 5 --seed 1 --set init_d=0.2 --set init_alpha=10 $BS --json | summary "arm7 21-D shuffle 5 epochs, init_d 0.2, init_alpha 10, bounded"
      # The reference library's own best settings (init_d 0.2, init_alpha 1), each rule set.
      for rules in "" "$GS" "$BS"; do
        name="${rules:+${rules#--set }}"; name="${name:-steps=reference}"
        $LWL eval --algo lwpr $ARM --epochs 1 --seed 1 --set init_d=0.2 --set init_alpha=1 $rules --json | summary "arm7 21-D shuffle 1 epoch, library settings, $name"
        $LWL eval --algo lwpr $ARM --epochs 1 --order temporal --seed 1 --set init_d=0.2 --set init_alpha=1 $rules --json | summary "arm7 21-D temporal 1 epoch, library settings, $name"
      done
      $LWL eval --algo lwpr $ARM --epochs 5 --seed 1 --set init_d=0.2 --set init_alpha=1 --json | summary "arm7 21-D shuffle 5 epochs, library settings, steps=reference"
      ;;
    latency)
      $LWL eval --algo lwpr --dataset cross20d --stream 100000 --seed 1 $OURS20 --latency 10000 --json | python3 -c "import json,sys; r=json.load(sys.stdin); print('cross20d latency (µs):', json.dumps(r['latency']))"
      $LWL eval --algo lwpr --dataset cross20d --stream 100000 --seed 1 $REF10 --latency 10000 --json | python3 -c "import json,sys; r=json.load(sys.stdin); print('cross20d ref settings latency (µs):', json.dumps(r['latency']))"
      ;;
  esac
done
