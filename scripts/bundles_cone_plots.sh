#!/bin/sh
# The cone tracer's plots of docs/bundles.md: coverage and soft-shadow RMSE
# against CPU time per pixel, cones (bundle/cone, Amanatides 1984) next to
# supersampling with N rays through embree, one line per scene and size,
# from the JSON of bench/cone_bench.cpp (--benchmark_out=FILE
# --benchmark_out_format=json with --benchmark_repetitions=3). Optional
# (gnuplot), not run by CI.
# Usage: scripts/bundles_cone_plots.sh STUDY.json [OUTDIR]
set -eu
JSON=$1
OUT=${2:-docs/img}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

python3 - "$JSON" "$WORK" <<'EOF'
import json, sys, collections
runs = json.load(open(sys.argv[1]))["benchmarks"]
series = collections.defaultdict(list)  # (kind, case, method) -> [(us per item, rmse)]
for r in runs:
    if r.get("aggregate_name") != "median":
        continue
    parts = r["run_name"].split("/")
    bench, case = parts[0], parts[1] + " " + parts[2]
    if bench in ("BM_ConeCoverage", "BM_ConeShadow"):
        method = "cones"
    elif parts[3] == "embree":
        method = "rays"
    else:
        continue
    kind = "coverage" if bench in ("BM_ConeCoverage", "BM_RayCoverage") else "shadows"
    series[(kind, case, method)].append((1e6 / r["items_per_second"], r["rmse"]))
for kind in ("coverage", "shadows"):
    with open(f"{sys.argv[2]}/{kind}.dat", "w") as f:
        for (k, case, method), points in sorted(series.items()):
            if k != kind:
                continue
            f.write(f'"{case}, {method}"\n')
            for t, e in sorted(points):
                f.write(f"{t} {max(e, 1e-5)}\n")
            f.write("\n\n")
EOF

for kind in coverage shadows; do
    blocks=$(grep -c '^"' "$WORK/$kind.dat")
    gnuplot <<EOF
set terminal pngcairo size 900,600 font ",10"
set output "$OUT/bundles-cone-$kind.png"
set logscale xy
set grid
set key outside right
set xlabel "CPU time per pixel (us, one thread)"
set ylabel "RMSE against 32x32 stratified rays"
set title "$kind: cones (filled, min-max depth 0-3, 1-3, 2-4, 3-5) and N = 4, 16, 64 rays through embree (open)"
plot for [i=0:$((blocks - 1))] "$WORK/$kind.dat" index i using 1:2 with linespoints \
    pt (i % 2 ? 6 : 7) lc (i / 2 + 1) title columnheader(1)
EOF
done
