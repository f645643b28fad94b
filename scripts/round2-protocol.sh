#!/bin/bash
# Round 2 of the training protocol of issue 8 (docs/RESULTS.md, "Round 2"): one change per
# run against round 1's recipe, then each run's best/ through the paper and real suites.
# Runs two at a time, niced; a run whose directory exists is resumed, a finished one
# skipped. Output under runs/r2/ (the held-out reports: runs/r2/heldout, runs/r2/real).
cd "$(dirname "$0")/.."
set -u
cargo build --release --quiet
B=./target/release/dme
M='office,house,hospital:1-100000:size=100-500:resolution=0.05-0.1:realism=1'
COMMON="--maps $M --episodes 200 --updates-per-round 1 --ema 0.995 --eval-every 50 --quiet"
mkdir -p runs/r2
jobs_list=(
 "zinit-s1|dme-drl|--policy dme-drl --zero-map-init --seed 1"
 "cvec-s1|dme-drl|--policy dme-drl --critic-without-map --seed 1"
 "zr150-s1|dme-drl|--policy dme-drl --zero-map-init --max-rounds 150 --seed 1"
 "zr150-s2|dme-drl|--policy dme-drl --zero-map-init --max-rounds 150 --seed 2"
 "zr150-s3|dme-drl|--policy dme-drl --zero-map-init --max-rounds 150 --seed 3"
 "zw3-s1|dme-drl|--policy dme-drl --zero-map-init --w2 -3e-3 --seed 1"
 "no-cnn-s2|dme-drl|--policy dme-drl --ablation no-cnn --seed 2"
 "no-cnn-s3|dme-drl|--policy dme-drl --ablation no-cnn --seed 3"
 "no-cnn-p2-s1|dme-drl|--policy dme-drl --ablation no-cnn --nf-prior 2 --seed 1"
 "no-cnn-p4-s1|dme-drl|--policy dme-drl --ablation no-cnn --nf-prior 4 --seed 1"
 "no-cnn-r150-s1|dme-drl|--policy dme-drl --ablation no-cnn --max-rounds 150 --seed 1"
 "no-cnn-r150-s2|dme-drl|--policy dme-drl --ablation no-cnn --max-rounds 150 --seed 2"
 "no-cnn-r150-s3|dme-drl|--policy dme-drl --ablation no-cnn --max-rounds 150 --seed 3"
 "no-cnn-w3e-3-s1|dme-drl|--policy dme-drl --ablation no-cnn --w2 -3e-3 --seed 1"
 "no-cnn-w3e-3-s2|dme-drl|--policy dme-drl --ablation no-cnn --w2 -3e-3 --seed 2"
 "no-cnn-w3e-3-s3|dme-drl|--policy dme-drl --ablation no-cnn --w2 -3e-3 --seed 3"
 "no-cnn-w1e-2-s1|dme-drl|--policy dme-drl --ablation no-cnn --w2 -1e-2 --seed 1"
 "ncw3-r150-s1|dme-drl|--policy dme-drl --ablation no-cnn --max-rounds 150 --w2 -3e-3 --seed 1"
 "ncw3-r150-s2|dme-drl|--policy dme-drl --ablation no-cnn --max-rounds 150 --w2 -3e-3 --seed 2"
 "ncw3-r150-s3|dme-drl|--policy dme-drl --ablation no-cnn --max-rounds 150 --w2 -3e-3 --seed 3"
 "maddpg-r150-s1|maddpg|--policy maddpg --max-rounds 150 --seed 1"
 "maddpg-r150-s2|maddpg|--policy maddpg --max-rounds 150 --seed 2"
 "maddpg-r150-s3|maddpg|--policy maddpg --max-rounds 150 --seed 3"
)
run() {
  local name=${1%%|*} rest=${1#*|}
  local policy=${rest%%|*} args=${rest#*|}
  if ! grep -q '"episodes_done": 200' runs/r2/$name/progress.json 2>/dev/null; then
    if [ -d runs/r2/$name ]; then
      nice -n 10 $B train --resume runs/r2/$name > runs/r2/$name.log 2>&1
    else
      nice -n 10 $B train $args $COMMON --out runs/r2/$name > runs/r2/$name.log 2>&1
    fi
  fi
  [ -f runs/r2/heldout/$name/report.md ] || $B eval --suite paper --policies nf,$policy \
    --comm-policies nf --checkpoint-$policy runs/r2/$name/best --out runs/r2/heldout/$name \
    > runs/r2/heldout-$name.log 2>&1
  [ -f runs/r2/real/$name/report.md ] || $B eval --suite real --policies nf,$policy \
    --checkpoint-$policy runs/r2/$name/best --out runs/r2/real/$name > runs/r2/real-$name.log 2>&1
  echo "$(date +%T) done $name" >> runs/r2/queue.log
}
i=0
for j in "${jobs_list[@]}"; do
  run "$j" &
  i=$((i+1))
  if [ $((i % 2)) -eq 0 ]; then wait -n; i=1; fi
done
wait
