#!/bin/bash
# Cross-run checkpoint selection (docs/RESULTS.md, "Round 5"): scores each run's best/ on
# `dme eval --suite validation` (generated validation maps only, the same episodes for
# every candidate) and prints the distance each saves against nf, paired over the
# suite's episodes. The shipped checkpoint of a policy is the candidate with the largest
# saving. nf's rows are computed once (runs/select/nf) and copied into each candidate's
# directory, so a candidate costs only its own episodes.
#   scripts/select.sh POLICY RUN_DIR...      e.g. scripts/select.sh dme-drl runs/r4/tn150w3-s*
cd "$(dirname "$0")/.."
set -eu
policy=${1:?usage: scripts/select.sh POLICY RUN_DIR...}
shift
B=${DME:-./target/release/dme}
S=runs/select
mkdir -p "$S"
[ -f "$S/nf/report.md" ] || $B eval --suite validation --policies nf --out "$S/nf" > "$S/nf.log" 2>&1
for dir in "$@"; do
  name=$(echo "${dir%/}" | tr / -)
  out=$S/$name
  if [ ! -f "$out/report.md" ]; then
    mkdir -p "$out"
    [ -f "$out/episodes.csv" ] || cp "$S/nf/episodes.csv" "$out/episodes.csv"
    $B eval --suite validation --policies "nf,$policy" "--checkpoint-$policy" "$dir/best" \
      --out "$out" > "$out.log" 2>&1 || { echo "$dir: dme eval failed, see $out.log" >&2; continue; }
  fi
done
python3 - "$policy" "$S" "$@" <<'PY'
import json, sys
policy, root, dirs = sys.argv[1], sys.argv[2], sys.argv[3:]
print(f"| run | saved vs nf, paired over the validation suite | maps won |")
print("|---|---|---|")
for d in dirs:
    name = d.rstrip("/").replace("/", "-")
    try:
        r = json.load(open(f"{root}/{name}/eval.json"))["results"]["distance"]
    except OSError:
        continue
    i = r["policies"].index(policy)
    all_ = r["vs_nf_all"][i]
    s, base = all_["saved"], all_["base_mean"]
    wins = dict(r["ranking"]["wins"]).get(policy, 0)
    print(f"| {d} | {100 * s['mean'] / base:.1f} ± {100 * s['ci95'] / base:.1f} % | {wins} of {len(r['map_ids'])} |")
PY
