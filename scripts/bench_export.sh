#!/usr/bin/env bash
# Benchmark of `octex export` (issue 11): a 4096x4096 atlas of a mesh of over a million
# triangles (the bunny, its edges split by `octex export --subdivide-to`), painted with the
# paint engine, exported to GLB RUNS times (default 3). Prints each run's JSON timings and
# the minimum wall time, the peak resident memory and the bake pass's texels per second.
# The machine is shared: take the minimum, and say what else was running.
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS="${RUNS:-3}"
EDGE="${EDGE:-0.0025}"
cargo build --release -q -p octex-cli
bin=target/release/octex
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
model=../shared/models/bunny.off
$bin new "$model" -o "$dir/flat.otx" >/dev/null
$bin export "$model" "$dir/flat.otx" -o "$dir/big.ply" --subdivide-to "$EDGE" --json \
  | python3 -c 'import json,sys; r=json.load(sys.stdin); print("mesh:", r["triangles"], "triangles,", r["vertices"], "vertices")'
# Strokes in six colours over the front and the back (soft and hard).
python3 - "$dir/paint.json" <<'EOF'
import json, sys
views = []
for eye in ([0.3, 0.5, 2.6], [-0.3, 0.5, -2.6]):
    strokes = []
    for k in range(14):
        y = 150 + 22 * k
        strokes.append({"color": [[0.9, 0.1, 0.1], [0.1, 0.6, 0.2], [0.1, 0.2, 0.9], [0.9, 0.8, 0.1], [0.5, 0.1, 0.6], [0.1, 0.7, 0.8]][k % 6],
                        "radius": 6 + 3 * (k % 5), "hardness": [0.3, 0.6, 0.9][k % 3],
                        "points": [[220, y], [400, y + 30], [580, y - 10]]})
    views.append({"camera": {"eye": eye, "target": [0.0, 0.0, 0.0], "fov_y": 40, "width": 800, "height": 600}, "strokes": strokes})
json.dump({"views": views, "settings": {"max_depth": 16}}, open(sys.argv[1], "w"))
EOF
$bin paint "$dir/big.ply" "$dir/big.otx" --script "$dir/paint.json"
$bin info "$dir/big.otx" | head -3
best=""
peak=0
for i in $(seq "$RUNS"); do
  /usr/bin/time -f "%e %M" -o "$dir/time" $bin export "$dir/big.ply" "$dir/big.otx" -o "$dir/big.glb" \
    --size 4096 --uv auto --json > "$dir/run.json"
  read -r wall rss < "$dir/time"
  python3 -c 'import json,sys; r=json.load(open(sys.argv[1])); s=r["seconds"]; print("run: wall %ss, peak %d MiB; charts %.2fs texels %.2fs dilate %.2fs write %.2fs; %d texels, %.2f M lookups/s, %d charts" % (sys.argv[2], int(sys.argv[3])//1024, s["charts"], s["texels"], s["dilate"], s["write"], r["texels"], r["texels_per_second"]/1e6, r["charts"]))' "$dir/run.json" "$wall" "$rss"
  if [ -z "$best" ] || python3 -c "import sys; sys.exit(0 if float('$wall') < float('$best') else 1)"; then best=$wall; fi
  if [ "$rss" -gt "$peak" ]; then peak=$rss; fi
done
echo "min wall ${best}s over $RUNS runs; peak RSS $((peak / 1024)) MiB (targets: 10 s, 2048 MiB)"
