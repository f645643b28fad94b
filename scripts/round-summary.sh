#!/bin/bash
# Summarizes one round of the training protocol (scripts/protocol.sh ROUND): per run, the
# best validation score (geometric mean of distance / nf's over the validation episodes, as
# `dme train` selects: each distance at least 1 cell, and every episode of the policy must
# reach 95 %) and its episode, the last score, the
# trainer's wall time, and the paired savings against nf of its best/ checkpoint on the
# held-out suite (2 and 3 robots) and the real suite (all maps).
# Usage: scripts/round-summary.sh r4 [NAME_FILTER]
cd "$(dirname "$0")/.."
set -u
round=${1:?usage: scripts/round-summary.sh ROUND [FILTER]}
filter=${2:-}
R=runs/$round
printf '%-24s %-22s %-8s %-7s %-16s %-16s %-16s\n' run "best val (episode)" last "min" "held out 2" "held out 3" "real"
for dir in "$R"/*/; do
  name=$(basename "$dir")
  [ -f "$dir/eval.csv" ] || continue
  [[ -z $filter || $name == *$filter* ]] || continue
  scores=$(awk -F, 'NR > 1 {
      n[$1]++; if ($8 != 1) bad[$1] = 1;
      s[$1] += log(($5 > 1 ? $5 : 1) / ($9 > 1 ? $9 : 1))
    }
    END { for (e in n) if (!(e in bad)) printf "%d %.3f\n", e, exp(s[e] / n[e]) }' "$dir/eval.csv" | sort -n)
  best=$(echo "$scores" | sort -k2 -g | head -1)
  last=$(echo "$scores" | tail -1 | cut -d' ' -f2)
  wall=$(grep -o '"wall_s": [0-9.]*' "$dir/progress.json" 2>/dev/null | awk '{printf "%.0f", $2 / 60}')
  # The paired table's row (its cells end in %), last column: the learned policy.
  pick() { grep -E "^\| $1 \|.*%" "$2" 2>/dev/null | head -1 | awk -F'|' '{gsub(/^ +| +$/, "", $(NF-1)); print $(NF-1)}'; }
  h2=$(pick 2 "$R/heldout/$name/scaling.md")
  h3=$(pick 3 "$R/heldout/$name/scaling.md")
  real=$(grep -E '^\| All maps \|' "$R/real/$name/distance.md" 2>/dev/null | tail -1 | awk -F'|' '{gsub(/^ +| +$/, "", $(NF-1)); print $(NF-1)}')
  printf '%-24s %-22s %-8s %-7s %-16s %-16s %-16s\n' "$name" "${best#* } (${best%% *})" "${last:--}" "${wall:--}" "${h2:--}" "${h3:--}" "${real:--}"
done
