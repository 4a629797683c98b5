"""Octex.sample: the numbers of `octex sample`, shapes, footprints, normals, errors, threads."""

import json
import threading

import numpy as np
import pytest

import octex
from conftest import cli, spiral


def cli_sample(otx, points, normals=None, footprint=0.0, tmp=None):
    rows = points if normals is None else np.hstack([points, normals])
    f = tmp / "points.txt"
    f.write_text("\n".join(" ".join(repr(float(x)) for x in r) for r in rows))
    out = cli("sample", otx, "builtin:sphere", "--points", f, "--footprint", repr(float(footprint))).stdout
    return json.loads(out)


@pytest.mark.parametrize("footprint", [0.0, 0.05, 0.3])
def test_sample_matches_the_cli(painted, tmp_path, footprint):
    t, otx = painted
    pts = spiral(2000)
    # With the normals given (the unit sphere's are its points): without, the CLI takes the
    # nearest triangle's (it has the model) and `sample` none, and coarse cells of curved or
    # thin parts keep a record per side.
    ours = t.sample(pts, normals=pts, footprint=footprint)
    assert ours.shape == (2000, 3) and ours.dtype == np.float32
    theirs = np.array([p["diffuse"] for p in cli_sample(otx, pts, normals=pts, footprint=footprint, tmp=tmp_path)])
    np.testing.assert_allclose(ours, theirs, atol=5e-7)  # the CLI prints 6 decimals
    # The paint is there at the finest level: red texels among the white.
    red = (ours[:, 0] > 0.9) & (ours[:, 1] < 0.1)
    assert (red.sum() > 0) == (footprint == 0.0) and (ours > 0.99).all(axis=1).sum() > 1000


def test_normals_and_per_point_footprints(painted, tmp_path):
    t, otx = painted
    pts = spiral(500)
    widths = np.linspace(0, 0.4, 500, dtype=np.float32)
    per_point = t.sample(pts, normals=pts, footprint=widths)
    for i in [0, 123, 499]:
        np.testing.assert_array_equal(per_point[i], t.sample(pts[i:i + 1], normals=pts[i:i + 1], footprint=float(widths[i]))[0])
    theirs = np.array([p["diffuse"] for p in cli_sample(otx, pts, normals=pts, tmp=tmp_path)])
    np.testing.assert_allclose(t.sample(pts, normals=pts), theirs, atol=5e-7)
    # float64 and lists are accepted (converted), and give the same numbers.
    np.testing.assert_array_equal(t.sample(pts.astype(np.float64).tolist()), t.sample(pts))


def test_scalar_and_rgba_channels_have_their_width(sphere):
    t = octex.Octex.new(sphere, channels={"bump": ("f32", 0.25), "c": ("rgba8", (0, 1, 0, 0.5))})
    assert t.sample(spiral(7), channel="bump").shape == (7, 1)
    np.testing.assert_allclose(t.sample(spiral(7), channel="c"), [[0, 1, 0, 128 / 255]] * 7)
    assert t.sample(np.zeros((0, 3), np.float32), channel="bump").shape == (0, 1)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(points=[[0, 0]]), "points: expected an array of shape (N, 3)"),
        (dict(points=[[0, 0, np.inf]]), "points[0]: not finite"),
        (dict(points=[[0, 0, 1]], channel="specular"), 'no channel "specular"'),
        (dict(points=[[0, 0, 1]], footprint=-1.0), "footprint: -1"),
        (dict(points=[[0, 0, 1]], footprint=[0.1, 0.2]), "footprint: 2 widths for 1 points"),
        (dict(points=[[0, 0, 1]], normals=[[0, 0, 1], [0, 1, 0]]), "normals: 2 for 1 points"),
    ],
)
def test_bad_lookups(sphere, kwargs, message):
    t = octex.Octex.new(sphere)
    with pytest.raises(octex.ParameterError) as e:
        t.sample(**kwargs)
    assert message in str(e.value)


def test_sample_from_many_threads_at_once(painted):
    t, _ = painted
    pts = spiral(200_000)
    expected = t.sample(pts, footprint=0.01)
    results, errors = {}, []
    start = threading.Barrier(8)

    def worker(k):
        try:
            start.wait()
            for _ in range(3):
                results[k] = t.sample(pts, footprint=0.01)
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(8)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    for k in range(8):
        np.testing.assert_array_equal(results[k], expected)


def test_painting_while_other_threads_sample(sphere):
    """Lookups during a paint see the tree before or after it, never a half-painted one."""
    t = octex.Octex.new(sphere)
    cam = octex.Camera(eye=(0, 0, 3), width=256, height=256)
    pts = spiral(20_000)
    before = t.sample(pts)
    stop, seen, errors = threading.Event(), [], []

    def reader():
        try:
            while not stop.is_set():
                seen.append(t.sample(pts))
        except Exception as e:  # noqa: BLE001
            errors.append(e)

    readers = [threading.Thread(target=reader) for _ in range(3)]
    for r in readers:
        r.start()
    t.paint(sphere, cam, [octex.Stroke(points=np.array([[128, 128], [160, 140]]), color=(0, 1, 0), radius=20)])
    after = t.sample(pts)
    stop.set()
    for r in readers:
        r.join()
    assert not errors and seen
    assert not np.array_equal(before, after)
    for s in seen:
        assert np.array_equal(s, before) or np.array_equal(s, after)


def test_heavy_calls_release_the_gil(sphere):
    """A Python thread keeps running while a render runs in Rust."""
    t = octex.Octex.new(sphere)
    cam = octex.Camera(eye=(0, 0, 3), width=640, height=480)
    ticks, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            ticks[0] += 1

    th = threading.Thread(target=spin)
    th.start()
    try:
        before = ticks[0]
        octex.render(sphere, t, cam, spp=16)
        during = ticks[0] - before
    finally:
        stop.set()
        th.join()
    assert during > 1000, during
