#!/usr/bin/env bash
# Builds the C API (shared and static) and examples/c/raycast.c with `cc`, paints a sphere
# with `octex paint`, ray-casts it from C through both libraries, and checks every value the
# C program looked up against `octex sample` on the same points.
#
# OCTEX_BIN: the `octex` binary (default: target/debug/octex, built here).
set -euo pipefail
cd "$(dirname "$0")/../.."
out=target/c-example
rm -rf "$out" && mkdir -p "$out"
cargo build --quiet -p octex-capi
if [ -z "${OCTEX_BIN:-}" ]; then
  cargo build --quiet -p octex-cli
  OCTEX_BIN=target/debug/octex
fi
CFLAGS="-std=c99 -Wall -Wextra -Werror -pedantic -O2"
# Shared: the header and one -l flag.
cc $CFLAGS examples/c/raycast.c -Iinclude -Ltarget/debug -loctex_c -lm -o "$out/raycast"
# Static: the archive and the system libraries Rust's standard library needs.
cc $CFLAGS examples/c/raycast.c -Iinclude target/debug/liboctex_c.a -lpthread -ldl -lm -o "$out/raycast-static"

"$OCTEX_BIN" paint builtin:sphere "$out/sphere.otx" --script examples/c/strokes.json >/dev/null
footprint=$(LD_LIBRARY_PATH=target/debug "$out/raycast" "$out/sphere.otx" builtin:sphere "$out/sphere.ppm" 96 \
  "$out/points.txt" "$out/values.txt" | sed -n 's/^footprint //p')
"$out/raycast-static" "$out/sphere.otx" builtin:sphere "$out/static.ppm" 96
cmp "$out/sphere.ppm" "$out/static.ppm"
"$OCTEX_BIN" sample "$out/sphere.otx" builtin:sphere --points "$out/points.txt" --footprint "$footprint" >"$out/cli.json"
# A bad file is a code and a message, exit 2.
if LD_LIBRARY_PATH=target/debug "$out/raycast" examples/c/strokes.json - "$out/x.ppm" 2>"$out/err.txt"; then
  echo "raycast accepted a non-octex file" >&2; exit 1
fi
grep -q "^error: examples/c/strokes.json: byte 0: .*(code 2)$" "$out/err.txt"

python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
cli = json.load(open(f"{out}/cli.json"))
c = [list(map(float, line.split())) for line in open(f"{out}/values.txt")]
assert len(cli) == len(c) > 5000, (len(cli), len(c))
worst = max(abs(a - b) for p, v in zip(cli, c) for a, b in zip(p["diffuse"], v))
assert worst <= 1e-6, worst  # the CLI prints 6 decimals
red = sum(1 for v in c if v[0] > 0.8 and v[1] < 0.2)
blue = sum(1 for v in c if v[2] > 0.8 and v[0] < 0.2)
white = sum(1 for v in c if min(v) > 0.99)
assert red > 50 and blue > 10 and white > len(c) // 2, (red, blue, white)
data = open(f"{out}/sphere.ppm", "rb").read()
assert data.startswith(b"P6\n96 96\n255\n") and len(data) == len(b"P6\n96 96\n255\n") + 96 * 96 * 3
print(f"C example: {len(c)} lookups equal octex sample (max difference {worst:.1e}); {red} red, {blue} blue, {white} white")
PY
