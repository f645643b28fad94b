#!/bin/bash
# One round of the training protocol of issue 8 (docs/RESULTS.md, "Round 2" and after):
# `scripts/protocol.sh r3` trains every run listed in scripts/rounds/r3.jobs, two at a time,
# niced, then puts each run's best/ through `dme eval --suite paper` and `--suite real`.
# A job line is `name|policy|train flags` (200 episodes unless the flags give --episodes); a run whose directory exists is resumed, a
# finished one skipped, so rerunning the script continues where it stopped.
# Output under runs/ROUND/ (the held-out reports: runs/ROUND/heldout, runs/ROUND/real).
cd "$(dirname "$0")/.."
set -u
round=${1:?usage: scripts/protocol.sh ROUND (a file scripts/rounds/ROUND.jobs)}
jobs_file=scripts/rounds/$round.jobs
[ -f "$jobs_file" ] || { echo "no job list $jobs_file" >&2; exit 2; }
cargo build --release --workspace --quiet || exit 1
B=./target/release/dme
M='office,house,hospital:1-100000:size=100-500:resolution=0.05-0.1:realism=1'
# Every run trains 200 episodes on $M unless its flags say otherwise (`--episodes N`,
# `--maps DIST`).
COMMON="--updates-per-round 1 --ema 0.995 --eval-every 50 --quiet"
R=runs/$round
mkdir -p "$R"
run() {
  local name=${1%%|*} rest=${1#*|}
  local policy=${rest%%|*} args=${rest#*|}
  local episodes=200
  if [[ $args =~ --episodes\ ([0-9]+) ]]; then
    episodes=${BASH_REMATCH[1]}
  else
    args="$args --episodes $episodes"
  fi
  [[ $args =~ --maps\  ]] || args="$args --maps $M"
  if ! grep -q "\"episodes_done\": $episodes" "$R/$name/progress.json" 2>/dev/null; then
    if [ -d "$R/$name" ]; then
      nice -n 10 $B train --resume "$R/$name" > "$R/$name.log" 2>&1
    else
      # shellcheck disable=SC2086 # the flags are meant to split
      nice -n 10 $B train $args $COMMON --out "$R/$name" > "$R/$name.log" 2>&1
    fi
  fi
  [ -f "$R/heldout/$name/report.md" ] || nice -n 5 $B eval --suite paper --policies "nf,$policy" \
    --comm-policies nf "--checkpoint-$policy" "$R/$name/best" --out "$R/heldout/$name" \
    > "$R/heldout-$name.log" 2>&1
  [ -f "$R/real/$name/report.md" ] || nice -n 5 $B eval --suite real --policies "nf,$policy" \
    "--checkpoint-$policy" "$R/$name/best" --out "$R/real/$name" > "$R/real-$name.log" 2>&1
  echo "$(date +%T) done $name" >> "$R/queue.log"
}
i=0
while IFS= read -r j; do
  case $j in ''|'#'*) continue ;; esac
  run "$j" < /dev/null &
  i=$((i+1))
  if [ $((i % 2)) -eq 0 ]; then wait -n; i=1; fi
done < "$jobs_file"
wait
echo "$(date +%T) all done" >> "$R/queue.log"
