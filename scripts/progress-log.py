#!/usr/bin/env python3
"""Log the progress of every run under a runs folder, for replaying ETAs.

Polls RUNS/*/progress.json once a second and appends one JSON line per
changed file to OUT: {"t": seconds since the epoch, "run_dir": path,
"progress": the file's content}. Stops when no run has changed for
--idle seconds (default 120) or at Ctrl-C.

    python3 scripts/progress-log.py runs/demo progress-log.jsonl

Replay the log with the ETA model of this build:

    cargo run --release -p granular-queue --example eta_replay -- progress-log.jsonl
"""

import argparse
import json
import pathlib
import time


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs")
    ap.add_argument("out")
    ap.add_argument("--idle", type=float, default=120.0)
    args = ap.parse_args()
    runs = pathlib.Path(args.runs)
    seen = {}
    last_change = time.time()
    with open(args.out, "a") as out:
        while time.time() - last_change < args.idle:
            for p in sorted(runs.glob("*/progress.json")):
                try:
                    text = p.read_text()
                    doc = json.loads(text)
                except (OSError, ValueError):
                    continue
                if seen.get(p) == text:
                    continue
                seen[p] = text
                last_change = time.time()
                out.write(json.dumps({"t": time.time(), "run_dir": str(p.parent.resolve()), "progress": doc}) + "\n")
                out.flush()
            time.sleep(1.0)


if __name__ == "__main__":
    main()
