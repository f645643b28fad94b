#!/usr/bin/env bash
# Dependency-direction rules (ARCHITECTURE.md): shared depends on no workspace crate and
# not on candle; viz (Rerun logging) only on shared; sim-server and robot-agent never depend on each other; the trainer uses
# robot-agent for the actor and observation encoding; the launcher's subcommand modules
# (src/cmd/*) import nothing from each other (what they share lives in src/*.rs).
set -euo pipefail
cd "$(dirname "$0")/.."
fail=0
tree() { cargo tree -e normal --prefix none -p "$1" 2>/dev/null | awk '{print $1}' | sort -u; }
shared_deps=$(tree shared)
for bad in sim-server robot-agent trainer candle-core candle-nn; do
  if grep -qx "$bad" <<<"$shared_deps"; then echo "shared must not depend on $bad"; fail=1; fi
done
viz_deps=$(tree viz)
for bad in sim-server robot-agent trainer candle-core candle-nn; do
  if grep -qx "$bad" <<<"$viz_deps"; then echo "viz must not depend on $bad"; fail=1; fi
done
grep -qx robot-agent <<<"$(tree sim-server)" && { echo "sim-server must not depend on robot-agent"; fail=1; }
grep -qx sim-server <<<"$(tree robot-agent)" && { echo "robot-agent must not depend on sim-server"; fail=1; }
grep -qx sim-server <<<"$(tree trainer)" && { echo "trainer must not depend on sim-server"; fail=1; }
# A command's own top-level file (src/cmd/X.rs or src/cmd/X/mod.rs) reaches a sibling with
# super::Y, a file one level down with super::super::Y; any file with crate::cmd::Y.
commands=$(find src/cmd -mindepth 1 -maxdepth 1 ! -name mod.rs -printf '%f\n' | sed 's/\.rs$//' | sort -u)
for cmd in $commands; do
  for file in $(find "src/cmd/$cmd" "src/cmd/$cmd.rs" -name '*.rs' 2>/dev/null); do
    case $file in
      "src/cmd/$cmd.rs" | "src/cmd/$cmd/mod.rs") up="super::" ;;
      "src/cmd/$cmd"/*/*) up="super::super::super::" ;;
      *) up="super::super::" ;;
    esac
    for other in $commands; do
      [ "$other" = "$cmd" ] && continue
      if hits=$(grep -nE "crate::cmd::$other\b|(^|[^:])$up$other\b" "$file"); then
        echo "$file must not import src/cmd/$other (share it at launcher level):"; echo "$hits"; fail=1
      fi
    done
  done
done
exit $fail
