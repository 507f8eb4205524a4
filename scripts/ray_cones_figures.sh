#!/bin/sh
# The ray cones figures of docs/bundles.md (Akenine-Moller et al., "Texture
# Level of Detail Strategies for Real-Time Ray Tracing", Ray Tracing Gems,
# 2019): a checkered plane at grazing angles rendered at 1 spp with bilinear
# lookups and with ray cones, a 256 spp bilinear reference, and each one's
# RMSE against it (8-bit sRGB pixels). Optional, not run by CI.
# Usage: scripts/ray_cones_figures.sh [RAYSIFT] [OUTDIR]
set -eu
RAYSIFT=${1:-build/native/raysift}
OUT=${2:-docs/img}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

python3 - "$WORK" <<'EOF'
import sys
d = sys.argv[1]
# A 200 x 200 plane, the texture repeated 200 times across it.
open(f"{d}/plane.obj", "w").write("""mtllib plane.mtl
v -100 0 -100
v 100 0 -100
v 100 0 100
v -100 0 100
vt 0 0
vt 200 0
vt 200 200
vt 0 200
vn 0 1 0
usemtl checks
f 1/1/1 3/3/1 2/2/1
f 1/1/1 4/4/1 3/3/1
""")
open(f"{d}/plane.mtl", "w").write("newmtl checks\nKd 1 1 1\nmap_Kd checks.ppm\n")
n, square = 64, 8
rows = bytearray()
for j in range(n):
    for i in range(n):
        rows += bytes([230, 230, 230]) if (i // square + j // square) % 2 else bytes([30, 30, 90])
open(f"{d}/checks.ppm", "wb").write(b"P6\n%d %d\n255\n" % (n, n) + rows)
EOF

CAMERA="0,1,-60/0,0.8,0/0,1,0/35"
render() {  # name spp filter
    start=$(date +%s.%N)
    "$RAYSIFT" render "$WORK/plane.obj" --integrator path --max-depth 1 --spp "$2" --texture-filter "$3" \
        --camera "$CAMERA" --res 320x180 --light directional:0.3,-1,0.4:3,3,3 --threads 1 -o "$WORK/$1.png" >/dev/null
    end=$(date +%s.%N)
    echo "$1: $(echo "$end - $start" | bc) s"
}
render reference 256 bilinear
render bilinear 1 bilinear
render cones 1 cones
render cones-256 256 cones

python3 - "$WORK" <<'EOF'
import sys, zlib, struct, math
def read_png(path):  # 8-bit RGB or RGBA, not interlaced
    data = open(path, "rb").read()
    pos, chunks, w = 8, b"", 0
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            channels = {2: 3, 6: 4}[colour]
        elif kind == b"IDAT":
            chunks += body
        pos += 12 + length
    raw, stride, out, prev = zlib.decompress(chunks), w * channels, [], bytearray(w * channels)
    for y in range(h):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for x in range(stride):
            a = line[x - channels] if x >= channels else 0
            b, c = prev[x], prev[x - channels] if x >= channels else 0
            if f == 1: line[x] = (line[x] + a) & 255
            elif f == 2: line[x] = (line[x] + b) & 255
            elif f == 3: line[x] = (line[x] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        out.append([line[x] for x in range(stride) if x % channels < 3])
        prev = line
    return out
ref = read_png(sys.argv[1] + "/reference.png")
for name in ("bilinear", "cones", "cones-256"):
    img = read_png(f"{sys.argv[1]}/{name}.png")
    se = sum((a - b) ** 2 for ra, rb in zip(img, ref) for a, b in zip(ra, rb))
    print(f"{name}: RMSE {math.sqrt(se / (len(ref) * len(ref[0]))):.2f} (8-bit levels) against the 256 spp bilinear reference")
EOF
cp "$WORK/reference.png" "$OUT/ray-cones-reference.png"
cp "$WORK/bilinear.png" "$OUT/ray-cones-bilinear.png"
cp "$WORK/cones.png" "$OUT/ray-cones-cones.png"
