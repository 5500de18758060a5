#!/usr/bin/env python3
"""Baseline for `cargo bench -p waymark-maps --bench maps`: scipy's exact EDT and
scikit-image's skeletonize on the very same grids.

Install:   pip install scipy scikit-image
Grids:     cargo run --release -p waymark-maps --example dump_synth -- /tmp/waymark-grids
Run:       python3 scripts/bench_baseline.py /tmp/waymark-grids [--repeat 5]

For every ROS map (NAME.yaml + NAME.pgm, trinary) in the folder it prints the median
milliseconds of
  edt        scipy.ndimage.distance_transform_edt of the free mask, padded with one ring
             of obstacle cells (our clearance_map's rule: the outside is an obstacle);
  skel_walk  skimage.morphology.skeletonize of the walkable mask (free and clearance
             >= 0.25 m), the same set our skeletonize thins;
  skel_free  skimage.morphology.skeletonize of the raw free mask (more work);
  total      edt + skel_walk, to compare with our path_graph (EDT + skeleton + graph).
"""
import argparse
import pathlib
import statistics
import time

import numpy as np
from scipy import ndimage
from skimage.morphology import skeletonize

MIN_CLEARANCE_M = 0.25


def load_ros_map(yaml_path):
    meta = {}
    for line in yaml_path.read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            meta[k.strip()] = v.strip()
    data = (yaml_path.parent / meta["image"]).read_bytes()
    # Binary PGM (P5) with a maxval of 255, as written by our save_map.
    fields, pos = [], 0
    while len(fields) < 4:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        fields.append(data[pos:end])
        pos = end
    assert fields[0] == b"P5", "only binary PGM"
    w, h, maxval = int(fields[1]), int(fields[2]), int(fields[3])
    img = np.frombuffer(data[pos + 1:pos + 1 + w * h], dtype=np.uint8).reshape(h, w)
    p = (maxval - img.astype(np.float64)) / maxval
    if meta.get("negate", "0") not in ("0", "false"):
        p = 1.0 - p
    free = p < float(meta.get("free_thresh", "0.196"))
    return free[::-1].copy(), float(meta["resolution"])  # row 0 at the bottom


def median_ms(f, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = f()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("folder")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"{'grid':<15} {'cells':>10} {'edt':>9} {'skel_walk':>10} {'skel_free':>10} {'total':>9}  (median ms)")
    for yaml_path in sorted(pathlib.Path(args.folder).glob("*.yaml")):
        free, res = load_ros_map(yaml_path)
        rep = args.repeat if free.size < 4_000_000 else max(1, args.repeat // 2)

        def edt():
            padded = np.pad(free, 1, constant_values=False)
            return ndimage.distance_transform_edt(padded)[1:-1, 1:-1]

        t_edt, dist = median_ms(edt, rep)
        walk = free & (dist * res >= MIN_CLEARANCE_M - 1e-6)
        t_walk, _ = median_ms(lambda: skeletonize(walk), rep)
        t_free, _ = median_ms(lambda: skeletonize(free), max(1, rep // 2))
        print(f"{yaml_path.stem:<15} {free.size:>10} {t_edt:>9.1f} {t_walk:>10.1f} {t_free:>10.1f} {t_edt + t_walk:>9.1f}", flush=True)


if __name__ == "__main__":
    main()
