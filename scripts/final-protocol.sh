#!/bin/bash
# The final training protocol of issue 8 (docs/RESULTS.md, "Training protocol"): three seeds
# per learned policy and three ablations, two runs at a time, niced; rerun to resume what
# is missing. Then the sweep (actor learning rate, updates per round) at seed 1.
cd "$(dirname "$0")/.."
set -u
cargo build --release --quiet
mkdir -p runs/final
M='office,house,hospital:1-100000:size=100-500:resolution=0.05-0.1:realism=1'
COMMON="--maps $M --episodes 200 --updates-per-round 1 --ema 0.995 --eval-every 50 --quiet"
jobs_list=(
 "dme-drl-s1|--policy dme-drl --seed 1"
 "maddpg-s1|--policy maddpg --seed 1"
 "dme-drl-s2|--policy dme-drl --seed 2"
 "maddpg-s2|--policy maddpg --seed 2"
 "dme-drl-s3|--policy dme-drl --seed 3"
 "maddpg-s3|--policy maddpg --seed 3"
 "no-gru-s1|--policy dme-drl --ablation no-gru --seed 1"
 "no-cnn-s1|--policy dme-drl --ablation no-cnn --seed 1"
 "no-mates-s1|--policy dme-drl --ablation no-mates --seed 1"
)
run() {
  local name=${1%%|*} args=${1#*|}
  if [ -f runs/final/$name/best/actor.safetensors ] && grep -q '"episodes_done": 200' runs/final/$name/progress.json 2>/dev/null; then return; fi
  if [ -d runs/final/$name ]; then
    nice -n 10 ./target/release/dme train --resume runs/final/$name > runs/final/$name.log 2>&1
  else
    nice -n 10 ./target/release/dme train $args $COMMON --out runs/final/$name > runs/final/$name.log 2>&1
  fi
  echo "$(date +%T) done $name rc=$?" >> runs/final/queue.log
}
i=0
for j in "${jobs_list[@]}"; do
  run "$j" &
  i=$((i+1))
  if [ $((i % 2)) -eq 0 ]; then wait -n; i=1; fi
done
wait
echo "$(date +%T) all done" >> runs/final/queue.log
COMMON_SWEEP="--maps $M --episodes 200 --ema 0.995 --eval-every 50 --quiet --policy dme-drl --seed 1"
nice -n 10 ./target/release/dme train $COMMON_SWEEP --updates-per-round 1 --lr-actor 1e-4 --out runs/final/sweep-lr1e4-s1 > runs/final/sweep-lr1e4-s1.log 2>&1 &
nice -n 10 ./target/release/dme train $COMMON_SWEEP --updates-per-round 2 --out runs/final/sweep-upr2-s1 > runs/final/sweep-upr2-s1.log 2>&1 &
wait
