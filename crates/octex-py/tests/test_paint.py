"""Painting from Python: the file of `octex paint` with the same strokes, checked input."""

import json

import numpy as np
import pytest

import octex
from conftest import SCRIPT, cli, cli_error


def strokes_of(view):
    out = []
    for s in view["strokes"]:
        kw = {k: v for k, v in s.items() if k != "points"}
        out.append(octex.Stroke(points=np.array(s["points"] if all(len(p) == len(s["points"][0]) for p in s["points"])
                                                 else [p + [1.0] if len(p) == 2 else p for p in s["points"]]), **kw))
    return out


def test_python_strokes_give_the_cli_file(sphere, tmp_path):
    script = tmp_path / "s.json"
    script.write_text(json.dumps(SCRIPT))
    cli_otx, py_otx = tmp_path / "cli.otx", tmp_path / "py.otx"
    cli("paint", "builtin:sphere", cli_otx, "--script", script)

    t = octex.Octex.new(sphere)
    total = 0
    for view in SCRIPT["views"]:
        cam = octex.Camera(**view["camera"])
        r = t.paint(sphere, cam, strokes_of(view), **SCRIPT["settings"])
        assert r.strokes == len(view["strokes"]) and r.nodes == t.node_count
        total += r.nodes_added
    assert total > 0
    t.save(py_otx)
    assert py_otx.read_bytes() == cli_otx.read_bytes()


def test_paint_script_gives_the_cli_file(sphere, tmp_path):
    script = tmp_path / "s.json"
    script.write_text(json.dumps(SCRIPT))
    cli_otx, py_otx = tmp_path / "cli.otx", tmp_path / "py.otx"
    out = cli("paint", "builtin:sphere", cli_otx, "--script", script).stdout
    t = octex.Octex.new(sphere)
    r = t.paint_script(sphere, script)
    t.save(py_otx)
    assert py_otx.read_bytes() == cli_otx.read_bytes()
    assert f"+{r.nodes_added} nodes, -{r.nodes_removed} pruned, {r.nodes} nodes now" in out
    assert r.strokes == 3 and r.pixels_painted > 0 and not r.limit_hit


def test_strokes_keep_the_script_defaults_and_fields():
    s = octex.Stroke(points=[[1, 2], [3, 4]])
    d = json.loads(s.to_json())
    assert (s.channel, s.mode) == ("diffuse", "paint")
    assert (s.radius, s.hardness, s.opacity, s.spacing) == pytest.approx((12.0, 0.8, 1.0, 0.25))
    assert s.color == (1.0, 0.0, 0.0) and d["points"] == [[1.0, 2.0], [3.0, 4.0]]
    assert octex.Stroke(points=[[1, 2, 0.5]], color=0.5, channel="bump").color == 0.5
    np.testing.assert_allclose(octex.Stroke(points=[[1, 2, 0.5]]).points, [[1, 2, 0.5]])
    c = octex.Camera(eye=(0, 0, 3))
    assert (c.width, c.height, c.fov_y, c.target, c.up) == (1024, 768, 40.0, (0, 0, 0), (0, 1, 0))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(points=[[1, 2]], radius=-3), "radius: must be"),
        (dict(points=[[1, 2]], mode="smear"), "smear"),
        (dict(points=[[1, 2, 7]]), "points[0]: pressure"),
        (dict(points=[[1]]), "points: expected an array of shape (N, 2) or (N, 3)"),
        (dict(points=np.zeros((0, 2))), "points: a stroke needs at least one point"),
        (dict(points=[[1, 2]], color="red"), "color"),
    ],
)
def test_bad_strokes_name_the_field(kwargs, message):
    with pytest.raises(octex.ParameterError) as e:
        octex.Stroke(**kwargs)
    assert message in str(e.value)


def test_bad_cameras_name_the_field():
    with pytest.raises(octex.ParameterError, match="camera.fov_y"):
        octex.Camera(eye=(0, 0, 3), fov_y=400)
    with pytest.raises(octex.ParameterError, match="camera.target: must differ from eye"):
        octex.Camera(eye=(0, 0, 0))


def test_bad_paint_changes_nothing(sphere, tmp_path):
    t = octex.Octex.new(sphere)
    cam = octex.Camera(eye=(0, 0, 3), width=128, height=128)
    with pytest.raises(octex.ParameterError, match='channel: the octex has no channel "specular"'):
        t.paint(sphere, cam, [octex.Stroke(points=[[64, 64]]), octex.Stroke(points=[[64, 64]], channel="specular")])
    with pytest.raises(octex.ParameterError, match="a scalar channel takes one number|colour channel"):
        t.paint(sphere, cam, [octex.Stroke(points=[[64, 64]], color=0.5)])
    with pytest.raises(octex.ParameterError, match="max_depth"):
        t.paint(sphere, cam, [octex.Stroke(points=[[64, 64]])], max_depth=40)
    with pytest.raises(octex.MeshMismatchError):
        t.paint(octex.Mesh.builtin("cylinder"), cam, [octex.Stroke(points=[[64, 64]])])
    assert t.node_count == 1


def test_bad_scripts_carry_the_cli_message(sphere, tmp_path):
    script = tmp_path / "bad.json"
    script.write_text(json.dumps(SCRIPT).replace('"radius": 6', '"radius": "six"'))
    t = octex.Octex.new(sphere)
    with pytest.raises(octex.ParameterError) as e:
        t.paint_script(sphere, script)
    assert str(e.value) == cli_error("paint", "builtin:sphere", tmp_path / "o.otx", "--script", script)
    assert "views[0].strokes[0].radius" in str(e.value) and str(script) in str(e.value)
    script.write_text(json.dumps(SCRIPT).replace('"diffuse"', '"specular"'))
    with pytest.raises(octex.ParameterError) as e:
        t.paint_script(sphere, script)
    assert str(e.value) == cli_error("paint", "builtin:sphere", tmp_path / "o.otx", "--script", script)
    with pytest.raises(octex.IoError):
        t.paint_script(sphere, tmp_path / "missing.json")
    assert t.node_count == 1
