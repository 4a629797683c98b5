"""Python overhead, measured side by side with Rust and the CLI (issue 12's benchmarks).

    python3 crates/octex-py/bench/bench.py [ROUNDS]

Builds the release wheel into target/py-bench-venv, the release CLI and the Rust example
`bench_sample`, paints the bunny with the CLI, then, in interleaved rounds (the minimum of
each is reported, since the machine is shared):

1. 1M lookups at random surface points (area-weighted, random order) in one call:
   Python ``Octex.sample`` against the same ``PackedOctex::par_sample_into`` in Rust (and the
   C ``octex_sample`` on one thread);
2. a 1024x768, 4 spp render: Python ``octex.render`` against ``octex render --stats`` (its
   in-process render seconds, and the whole command's wall time including loading).
"""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
VENV = ROOT / "target" / "py-bench-venv"
WORK = ROOT / "target" / "py-bench"


def sh(*args, **kw):
    return subprocess.run([str(a) for a in args], check=True, cwd=ROOT, **kw)


def setup():
    WORK.mkdir(parents=True, exist_ok=True)
    if not (VENV / "bin" / "python").exists():
        sh(sys.executable, "-m", "venv", VENV)
        sh(VENV / "bin" / "pip", "install", "-q", "maturin>=1.7,<2", "numpy")
    sh(VENV / "bin" / "maturin", "build", "--quiet", "--release", "-m", "crates/octex-py/Cargo.toml", "-o", WORK / "wheels")
    wheel = sorted((WORK / "wheels").glob("octex-*.whl"))[-1]
    sh(VENV / "bin" / "pip", "install", "-q", "--force-reinstall", "--no-deps", wheel)
    # Two builds: with --example, cargo builds only the example, not the packages' binaries.
    sh("cargo", "build", "--quiet", "--release", "-p", "octex-cli")
    sh("cargo", "build", "--quiet", "--release", "-p", "octex-capi", "--example", "bench_sample")


def main():
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    if os.environ.get("OCTEX_BENCH_CHILD") != "1":
        setup()
        os.environ["OCTEX_BENCH_CHILD"] = "1"
        os.execv(str(VENV / "bin" / "python"), [str(VENV / "bin" / "python"), __file__, str(rounds)])

    import numpy as np

    import octex

    cli = ROOT / "target" / "release" / "octex"
    example = ROOT / "target" / "release" / "examples" / "bench_sample"
    model = ROOT / ".." / "shared" / "models" / "bunny.off"
    mesh = octex.Mesh.load(model)
    cam = octex.Camera.frame(mesh, 1024, 768)
    (WORK / "cam.json").write_text(cam.to_json())
    rng = np.random.default_rng(12)
    strokes = [
        {"color": rng.random(3).round(3).tolist(), "radius": float(r), "hardness": 0.6,
         "points": (rng.random((6, 2)) * [900, 650] + [60, 60]).round(1).tolist()}
        for r in [40, 25, 12, 6, 3, 3, 2]
    ]
    script = {"views": [{"camera": json.loads(cam.to_json()), "strokes": strokes}]}
    (WORK / "strokes.json").write_text(json.dumps(script))
    otx = WORK / "bunny.otx"
    if otx.exists():
        otx.unlink()
    sh(cli, "paint", model, otx, "--script", WORK / "strokes.json", stdout=subprocess.DEVNULL)
    tex = octex.Octex.load(otx, mesh)

    # 1M area-weighted random surface points, in random order.
    p, t = mesh.positions.astype(np.float64), mesh.triangles
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    tri = rng.choice(len(t), size=1_000_000, p=area / area.sum())
    u, v = rng.random(1_000_000), rng.random(1_000_000)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    pts = (a[tri] + u[:, None] * (b[tri] - a[tri]) + v[:, None] * (c[tri] - a[tri])).astype(np.float32)
    pts.tofile(WORK / "points.f32")

    py_s, rust_s, c_s, checks = [], [], [], []
    py_r, cli_r, cli_wall = [], [], []
    for _ in range(rounds):
        out = json.loads(subprocess.run([example, otx, WORK / "points.f32", "3"], check=True, capture_output=True, text=True).stdout)
        rust_s.append(out["rust_par_sample_s"])
        c_s.append(out["c_octex_sample_1thread_s"])
        best = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            vals = tex.sample(pts)
            best = min(best, time.perf_counter() - t0)
        py_s.append(best)
        checks.append(abs(float(vals.astype(np.float64).sum()) - out["checksum"]) < 1e-3 * max(1.0, out["checksum"]))

        t0 = time.perf_counter()
        octex.render(mesh, tex, cam, spp=4)
        py_r.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        st = subprocess.run([cli, "render", model, "--octex", otx, "--camera", WORK / "cam.json", "-o", WORK / "r.png", "--stats"],
                            check=True, capture_output=True, text=True).stdout
        cli_wall.append(time.perf_counter() - t0)
        cli_r.append(json.loads(st)["seconds"])

    info = tex.info()
    res = {
        "octex_nodes": info["nodes"],
        "points": len(pts),
        "threads": out["threads"],
        "sample_python_s": min(py_s),
        "sample_rust_s": min(rust_s),
        "sample_python_over_rust": min(py_s) / min(rust_s),
        "sample_c_api_1thread_s": min(c_s),
        "sample_values_agree": all(checks),
        "render_python_s": min(py_r),
        "render_cli_render_s": min(cli_r),
        "render_cli_wall_s": min(cli_wall),
        "render_python_over_cli_render": min(py_r) / min(cli_r),
        "rounds": rounds,
        "load_1min": os.getloadavg()[0],
    }
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
