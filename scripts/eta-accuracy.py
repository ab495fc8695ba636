#!/usr/bin/env python3
"""How well the running runs' ETAs held (issue 30, item 2).

Reads a log of `campaign status NAME --json --watch` (one JSON object per
line, each with `now_ms`) taken while the runs ran, and prints per run its
wall time as seen in the log (first line running → first line done) and the
ETA's error at 25, 50 and 75 % of that time: (ETA − the time really left) /
the time really left, from the log line nearest that moment.

    python3 scripts/eta-accuracy.py eta-log.jsonl [--at 0.5] [--limit 0.30]

Exits 1 if any run's error at --at (default 0.5) is over --limit (0.30).
The log's resolution is its refresh (2 s): runs shorter than a minute are
marked as such, their errors are rough.
"""

import argparse
import json
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("log")
    ap.add_argument("--at", type=float, default=0.5)
    ap.add_argument("--limit", type=float, default=0.30)
    args = ap.parse_args()
    seen = {}  # run_key -> {"label", "samples": [(t, eta)], "start", "end"}
    with open(args.log) as f:
        for line in f:
            line = line.strip()
            if not line.startswith("{"):
                continue
            doc = json.loads(line)
            t = doc.get("now_ms")
            if t is None:
                sys.exit("the log has no now_ms: take it with this build's campaign status --json --watch")
            t /= 1000.0
            for c in doc["campaigns"]:
                for r in c["runs"]:
                    key = r["run_key"]
                    s = seen.setdefault(key, {
                        "label": f'{c["name"]} {r["domain"]} {r["shape"]} Ψ={r["psi"]} seed {r["seed"]}',
                        "samples": [], "start": None, "end": None,
                    })
                    if r["state"] == "running":
                        if s["start"] is None:
                            s["start"] = t
                        if r.get("eta_s") is not None:
                            s["samples"].append((t, r["eta_s"], r.get("phase"), r.get("fraction")))
                    elif r["state"] == "done" and s["start"] is not None and s["end"] is None:
                        s["end"] = t
    worst = 0.0
    print(f'{"run":<48} {"wall_s":>8} {"err@25%":>8} {"err@50%":>8} {"err@75%":>8}  phase at {args.at:.0%}')
    for s in seen.values():
        if s["start"] is None or s["end"] is None or not s["samples"]:
            continue
        wall = s["end"] - s["start"]
        errs = []
        phase_at = ""
        for q in (0.25, 0.5, 0.75, args.at):
            t = s["start"] + q * wall
            nearest = min(s["samples"], key=lambda x: abs(x[0] - t))
            left = s["end"] - nearest[0]
            errs.append((nearest[1] - left) / left if left > 0 else float("nan"))
            if q == args.at:
                phase_at = f"{nearest[2]} {100 * (nearest[3] or 0):.0f} %"
        worst = max(worst, abs(errs[3]))
        note = "  (short: rough)" if wall < 60 else ""
        print(f'{s["label"]:<48} {wall:>8.0f} {errs[0]:>+8.0%} {errs[1]:>+8.0%} {errs[2]:>+8.0%}  {phase_at}{note}')
    print(f"largest |error| at {args.at:.0%} of the wall time: {worst:.0%} (limit {args.limit:.0%})")
    sys.exit(1 if worst > args.limit else 0)


if __name__ == "__main__":
    main()
