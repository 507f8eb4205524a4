#!/usr/bin/python3
"""Benchmark of raysift's Python package on the same rays as the command
line: `raysift trace`'s Mrays/s against Python's Scene.intersect_records
(zero copy) and Scene.intersect (origin and direction arrays), and against
Open3D's RaycastingScene.cast_rays (Embree inside) with the same thread
count, with the agreement of shared/spec/ray-files.md ("Comparing two hit
files") between raysift's hits and Open3D's.

    PYTHONPATH=build/release/python python/bench/bench_python.py \
        --raysift build/release/raysift --threads 1,2 --repeat 5 SCENE...

Prints one JSON object per (scene, workload, threads) and a Markdown table.
Open3D (Debian's python3-open3d) is optional: without it its columns are empty.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import raysift

try:
    import open3d as o3d
except ImportError:  # optional
    o3d = None


def read_rays(path):
    """A version-1 .rays file as (N, 8) float32 records."""
    header = np.fromfile(path, dtype=np.uint8, count=16)
    if bytes(header[:4]) != b"RAYS" or int(header[4:8].view(np.uint32)[0]) != 1:
        sys.exit(f"{path}: not a version-1 .rays file")
    return np.fromfile(path, dtype=np.float32, offset=16).reshape(-1, 8)


def median_seconds(fn, repeat):
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def cli_mrays(cli, scene, rays_path, accel, threads, repeat):
    out = subprocess.run([cli, "trace", scene, rays_path, "--accel", accel, "--threads", str(threads),
                          "--repeat", str(repeat)], check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])["mrays_s"]


def agreement(t_a, prim_a, t_b, prim_b):
    """The share of rays on which two tracers agree (shared/spec/ray-files.md)."""
    hit_a, hit_b = np.isfinite(t_a), np.isfinite(t_b)
    close = np.abs(t_a.astype(np.float64) - t_b) <= 1e-4 * np.maximum(1.0, np.abs(t_b.astype(np.float64)))
    agree = (~hit_a & ~hit_b) | (hit_a & hit_b & ((prim_a == prim_b) | close))
    return float(agree.mean())


def bench_scene(args, path, workdir):
    subprocess.run([args.raysift, "rays", path, "--res", args.res, "-o", workdir], check=True,
                   capture_output=True)
    scene = raysift.Scene.from_file(path).build(args.accel)
    embree = raysift.Scene(scene.vertices, scene.faces).build("embree") if "embree" in raysift.structures() else None
    o3d_scene = None
    if o3d is not None:
        o3d_scene = o3d.t.geometry.RaycastingScene()
        o3d_scene.add_triangles(o3d.core.Tensor(scene.vertices), o3d.core.Tensor(scene.faces))
    rows = []
    for workload in args.workloads.split(","):
        rays_path = os.path.join(workdir, workload + ".rays")
        records = read_rays(rays_path)
        origins, directions = np.ascontiguousarray(records[:, 0:3]), np.ascontiguousarray(records[:, 4:7])
        o3d_rays = o3d.core.Tensor(np.hstack([origins, directions])) if o3d_scene else None
        n = len(records)
        for threads in args.threads:
            row = {"scene": os.path.basename(path), "triangles": len(scene), "workload": workload, "rays": n,
                   "threads": threads, "accel": args.accel}
            row["cli_mrays_s"] = cli_mrays(args.raysift, path, rays_path, args.accel, threads, args.repeat)
            row["py_records_mrays_s"] = n / median_seconds(lambda: scene.intersect_records(records, threads=threads),
                                                           args.repeat) / 1e6
            row["py_arrays_mrays_s"] = n / median_seconds(lambda: scene.intersect(origins, directions, threads=threads),
                                                          args.repeat) / 1e6
            if embree is not None:
                row["py_embree_mrays_s"] = n / median_seconds(
                    lambda: embree.intersect(origins, directions, threads=threads), args.repeat) / 1e6
            if o3d_scene is not None:
                row["open3d_mrays_s"] = n / median_seconds(lambda: o3d_scene.cast_rays(o3d_rays, nthreads=threads),
                                                           args.repeat) / 1e6
                ours = scene.intersect(origins, directions)
                theirs = o3d_scene.cast_rays(o3d_rays, nthreads=threads)
                t_o3d = theirs["t_hit"].numpy()
                prim_o3d = theirs["primitive_ids"].numpy()
                row["agreement_open3d"] = agreement(ours.t, ours.prim, t_o3d, prim_o3d)
                row["hits_raysift"] = int(np.isfinite(ours.t).sum())
                row["hits_open3d"] = int(np.isfinite(t_o3d).sum())
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


def table(rows):
    def rate(r, key):
        return f"{r[key]:.2f}" if key in r else "-"

    def ratio(r, a, b):
        return f"{r[a] / r[b]:.2f}x" if a in r and b in r else "-"

    lines = ["| scene | workload | rays | threads | CLI trace | Python records | Python arrays | Python embree |"
             " Open3D cast_rays | records / CLI | arrays / embree | arrays / Open3D | hits raysift / Open3D |"
             " agreement with Open3D |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append("| " + " | ".join([
            r["scene"], r["workload"], str(r["rays"]), str(r["threads"]), rate(r, "cli_mrays_s"),
            rate(r, "py_records_mrays_s"), rate(r, "py_arrays_mrays_s"), rate(r, "py_embree_mrays_s"),
            rate(r, "open3d_mrays_s"), ratio(r, "py_records_mrays_s", "cli_mrays_s"),
            ratio(r, "py_arrays_mrays_s", "py_embree_mrays_s"), ratio(r, "py_arrays_mrays_s", "open3d_mrays_s"),
            f"{r['hits_raysift']} / {r['hits_open3d']}" if "hits_open3d" in r else "-",
            f"{100 * r['agreement_open3d']:.2f} %" if "agreement_open3d" in r else "-"]) + " |")
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenes", nargs="+", help="mesh files or builtin:NAME")
    parser.add_argument("--raysift", default="build/release/raysift", help="the command line binary")
    parser.add_argument("--accel", default="bvh8")
    parser.add_argument("--threads", default="1,2", type=lambda s: [int(x) for x in s.split(",")])
    parser.add_argument("--repeat", default=5, type=int)
    parser.add_argument("--res", default="640x480")
    parser.add_argument("--workloads", default="primary,diffuse")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as workdir:
        for path in args.scenes:
            rows += bench_scene(args, path, workdir)
    print(table(rows))


if __name__ == "__main__":
    main()
