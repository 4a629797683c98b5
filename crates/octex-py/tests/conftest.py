"""Shared fixtures: the `octex` command to compare with, the shared models, and helpers."""

import json
import os
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

import octex

# A script in the form `octex paint --script` reads: two views, a soft stroke with pressure,
# a second colour, an erase from another side.
SCRIPT = {
    "views": [
        {
            "camera": {"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0], "fov_y": 40, "width": 320, "height": 240},
            "strokes": [
                {"channel": "diffuse", "color": [1, 0, 0], "radius": 6, "hardness": 0.8, "opacity": 1.0,
                 "spacing": 0.25, "mode": "paint", "points": [[120, 100], [160, 120, 0.5], [200, 150]]},
                {"color": [0, 0, 1], "radius": 4, "points": [[160, 160]]},
            ],
        },
        {
            "camera": {"eye": [3, 0, 0], "width": 320, "height": 240},
            "strokes": [{"mode": "erase", "radius": 5, "points": [[150, 120], [170, 125]]}],
        },
    ],
    "settings": {"max_depth": 14, "max_nodes": 20000000, "frozen": False, "normal_threshold_deg": 90},
}


def octex_bin() -> str:
    b = os.environ.get("OCTEX_BIN")
    if not b:
        pytest.fail("OCTEX_BIN is not set: run the suite with crates/octex-py/tests/run.sh")
    return b


def cli(*args, check=True) -> subprocess.CompletedProcess:
    """Runs the `octex` command; with check, it must succeed."""
    p = subprocess.run([octex_bin(), *map(str, args)], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"octex {' '.join(map(str, args))} failed: {p.stderr}")
    return p


def cli_error(*args) -> str:
    """The message of a failing `octex` command (its one `error: ` line, without the prefix)."""
    p = cli(*args, check=False)
    assert p.returncode == 2, p
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    return lines[0][len("error: "):]


@pytest.fixture(scope="session")
def models() -> Path:
    return Path(os.environ.get("OCTEX_MODELS", Path(__file__).resolve().parents[3] / ".." / "shared" / "models"))


@pytest.fixture(scope="session")
def sphere() -> "octex.Mesh":
    return octex.Mesh.builtin("sphere")


@pytest.fixture()
def painted(sphere, tmp_path):
    """A sphere octex painted with SCRIPT by the CLI, and its path."""
    script = tmp_path / "s.json"
    script.write_text(json.dumps(SCRIPT))
    otx = tmp_path / "painted.otx"
    cli("paint", "builtin:sphere", otx, "--script", script)
    return octex.Octex.load(otx, sphere), otx


def spiral(n: int, radius: float = 1.0) -> np.ndarray:
    """Points spread over a sphere (a golden-angle spiral): not chosen by any tree."""
    i = np.arange(n, dtype=np.float64) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    a = i * 2.399963229728653
    return (radius * np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)).astype(np.float32)


def read_png(path) -> np.ndarray:
    """Decodes an 8-bit, non-interlaced RGB or RGBA PNG (what `octex render` writes)."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, w = 8, b"", None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, color, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert depth == 8 and color in (2, 6) and interlace == 0
            ch = 3 if color == 2 else 4
        elif kind == b"IDAT":
            idat += body
    raw = zlib.decompress(idat)
    stride = w * ch
    out = np.zeros((h, stride), dtype=np.int32)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = np.frombuffer(raw, np.uint8, stride, y * (stride + 1) + 1).astype(np.int32)
        cur = np.zeros(stride, dtype=np.int32)
        for x in range(stride):
            a = cur[x - ch] if x >= ch else 0
            b = prev[x]
            c = prev[x - ch] if x >= ch else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[x] = (line[x] + p) & 0xFF
        out[y] = cur
        prev = cur
    return out.reshape(h, w, ch).astype(np.uint8)
