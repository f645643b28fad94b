#!/usr/bin/env bash
# Dependency-direction rules (ARCHITECTURE.md): shared depends on no workspace crate and
# not on candle; sim-server and robot-agent never depend on each other; the trainer uses
# robot-agent for the actor and observation encoding.
set -euo pipefail
cd "$(dirname "$0")/.."
fail=0
tree() { cargo tree -e normal --prefix none -p "$1" 2>/dev/null | awk '{print $1}' | sort -u; }
shared_deps=$(tree shared)
for bad in sim-server robot-agent trainer candle-core candle-nn; do
  if grep -qx "$bad" <<<"$shared_deps"; then echo "shared must not depend on $bad"; fail=1; fi
done
grep -qx robot-agent <<<"$(tree sim-server)" && { echo "sim-server must not depend on robot-agent"; fail=1; }
grep -qx sim-server <<<"$(tree robot-agent)" && { echo "robot-agent must not depend on sim-server"; fail=1; }
grep -qx sim-server <<<"$(tree trainer)" && { echo "trainer must not depend on sim-server"; fail=1; }
exit $fail
