#!/usr/bin/env python3
"""Guidance metrics of the three simulated walks of the README over many seeds.

    scripts/guidance-seeds.py CONFIG FIRST_SEED LAST_SEED [-v]

Runs `waymark demo --config CONFIG --seed N` for every seed on the demo building (its
default script, with the marker blackout), on Willow (reception -> kitchen) and on
tuw-warehouse008 (north-west bay -> south-east bay), two at a time, and prints per walk:
arrivals, walks with bumps, bumps, the mean movement prompts per 10 m, the mean "Stop."
per walk and the mean time of the arrival prompt. `-v` also lists the seeds that bumped
or did not arrive.

Needs the two bundles in plan-willow/ and plan-wh8/ of the current folder (the README's
`waymark plan` commands) and the binary in $WAYMARK_BIN (default
$CARGO_TARGET_DIR/release/waymark, else ~/.cache/waymark-target/release/waymark).
An empty CONFIG file is the guidance before calm guidance; `[guidance]\\ncalm = true` is
calm guidance. Calm guidance was tuned on seeds 1-40 (and 41-220 were looked into);
the README reports seeds 221-280.
"""
import os
import re
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor

TARGET = os.environ.get("CARGO_TARGET_DIR", os.path.expanduser("~/.cache/waymark-target"))
BIN = os.environ.get("WAYMARK_BIN", os.path.join(TARGET, "release", "waymark"))
WALKS = {
    "demo": [],
    "willow": ["--bundle", "plan-willow/willow.waymark.json", "--from", "Reception",
               "--say", "take me to the kitchen", "--say", "yes", "--blackout", "none"],
    "wh8": ["--bundle", "plan-wh8/tuw-warehouse008.waymark.json", "--from", "North west bay",
            "--say", "take me to the south east bay", "--say", "yes", "--blackout", "none"],
}
METRICS = re.compile(
    r"guidance: ([\d.]+) movement prompts per 10 m \((\d+) over ([\d.]+) m: (\d+) bear, "
    r"(\d+) stop\).*?(arrival at ([\d.]+) s|no arrival), (\d+) bump")


def walk(job, out_root, config):
    name, seed = job
    out = os.path.join(out_root, f"{name}-{seed}")
    r = subprocess.run([BIN, "demo", "--config", config, "--seed", str(seed), "--out", out]
                       + WALKS[name], capture_output=True, text=True)
    m = METRICS.search(r.stdout)
    if m is None:
        sys.exit(f"{name} seed {seed}: no metrics in the output:\n{r.stdout}\n{r.stderr}")
    arrival = float(m.group(7)) if m.group(7) else None
    return name, seed, "arrived at" in r.stdout, float(m.group(1)), int(m.group(5)), arrival, int(m.group(8))


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    config, first, last = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    jobs = [(n, s) for n in WALKS for s in range(first, last + 1)]
    with tempfile.TemporaryDirectory() as out_root, ThreadPoolExecutor(2) as ex:
        results = list(ex.map(lambda j: walk(j, out_root, config), jobs))
    for name in WALKS:
        rs = [r for r in results if r[0] == name]
        arrivals = [r[5] for r in rs if r[5] is not None]
        print(f"{name:7s} arrived {sum(r[2] for r in rs)}/{len(rs)}  "
              f"walks with bumps {sum(1 for r in rs if r[6] > 0)}  bumps {sum(r[6] for r in rs)}  "
              f"prompts/10m {statistics.mean(r[3] for r in rs):.1f} (max {max(r[3] for r in rs):.1f})  "
              f"stops {statistics.mean(r[4] for r in rs):.1f}  "
              f"arrival {statistics.mean(arrivals) if arrivals else float('nan'):.1f} s")
        if "-v" in sys.argv:
            print("   ", [(r[1], r[2], r[6]) for r in rs if not r[2] or r[6]])


if __name__ == "__main__":
    main()
