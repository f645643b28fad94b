#!/usr/bin/env python3
"""What logging to Rerun costs an episode: the same episodes without logging, recorded to a
file (--rerun-save) and streamed live to a Rerun server (--rerun-connect, a headless
`rerun --serve-grpc`), in interleaved rounds so the machine's load hits every condition
alike. Reports the median episode time (the world server's `timing.wall_time_s`) and the
whole command's time per condition, and their ratios to the unlogged run of the same rounds.

Usage: scripts/rerun_overhead.py [--dme target/release/dme] [--rounds 3] [--episodes 10]
       [--map SPEC] [--robots 3] [--policy nf] [--map-every 10]
Needs a dme built with `--features rerun` and the `rerun` executable (pip install
rerun-sdk==0.36.3) for the live condition.
"""

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time


def run(dme, args, extra, out):
    cmd = [dme, "explore", "--json", "--out", out] + args + extra
    t0 = time.monotonic()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.monotonic() - t0
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{p.stderr}")
    results = [json.loads(line) for line in p.stdout.splitlines() if line.strip()]
    return [r["timing"]["wall_time_s"] for r in results], [r["ticks"] for r in results], wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dme", default="target/release/dme")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--map", default=None)
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--policy", default="nf")
    ap.add_argument("--map-every", type=int, default=10)
    a = ap.parse_args()
    base = ["--episodes", str(a.episodes), "--robots", str(a.robots), "--policy", a.policy]
    if a.map:
        base += ["--map", a.map]
    tmp = tempfile.mkdtemp(prefix="dme-rerun-overhead-")
    port = 20000 + os.getpid() % 20000
    rerun = shutil.which("rerun")
    server = None
    if rerun:
        server = subprocess.Popen(
            [rerun, "--serve-grpc", "--port", str(port), "--save", os.path.join(tmp, "live.rrd")],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        time.sleep(2)
    every = ["--rerun-map-every", str(a.map_every)]
    conditions = [("none", []),
                  ("--rerun-save", ["--rerun-save", os.path.join(tmp, "rec.rrd")] + every)]
    if server:
        conditions.append(("--rerun-connect (live)", ["--rerun-connect", f"127.0.0.1:{port}"] + every))
    episode = {name: [] for name, _ in conditions}
    command = {name: [] for name, _ in conditions}
    ticks = {}
    try:
        for r in range(a.rounds):
            for name, extra in conditions:
                out = os.path.join(tmp, f"out-{r}-{len(episode[name])}")
                ep, tk, wall = run(a.dme, base, extra, out)
                shutil.rmtree(out, ignore_errors=True)
                episode[name] += ep
                command[name].append(wall)
                ticks.setdefault(name, tk)
                if tk != ticks["none"]:
                    sys.exit(f"{name}: ticks {tk} differ from the unlogged run's {ticks['none']}")
    finally:
        if server:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait()
        shutil.rmtree(tmp, ignore_errors=True)
    e0 = statistics.median(episode["none"])
    c0 = statistics.median(command["none"])
    print(f"{a.rounds} rounds x {a.episodes} episodes, {a.robots} robots, {a.policy}, "
          f"map {a.map or 'default'}, belief maps every {a.map_every} ticks; "
          f"mean ticks per episode {statistics.mean(ticks['none']):.0f}")
    print(f"{'condition':26} {'episode ms (median)':>20} {'x none':>7} {'command s (median)':>19} {'x none':>7}")
    for name, _ in conditions:
        e = statistics.median(episode[name])
        c = statistics.median(command[name])
        print(f"{name:26} {1e3 * e:20.1f} {e / e0:7.2f} {c:19.2f} {c / c0:7.2f}")


if __name__ == "__main__":
    main()
