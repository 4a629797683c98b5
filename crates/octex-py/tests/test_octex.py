"""octex.Octex: new, channels, load, save, info; the files and dicts the CLI makes."""

import json

import numpy as np
import pytest

import octex
from conftest import cli, cli_error


def test_new_with_channels(sphere):
    t = octex.Octex.new(sphere, channels={"diffuse": ("rgb8", (1, 1, 1)), "roughness": ("f32", 0.5)})
    assert t.channels == [("diffuse", "rgb8"), ("roughness", "f32")]
    assert t.node_count == 1
    info = t.info()
    assert info["file"] is None and info["file_bytes"] is None
    assert info["channels"][1] == {"name": "roughness", "type": "f32", "default": [0.5, 0.0, 0.0, 0.0]}
    np.testing.assert_allclose(t.sample(np.array([[0, 0, 1]]), channel="roughness"), [[0.5]])
    spec = octex.Octex.new(sphere, channels=["base:rgba16f=0.25,0.5,1,0.5", "height:f32"])
    assert spec.channels == [("base", "rgba16f"), ("height", "f32")]
    np.testing.assert_allclose(spec.sample(np.array([[1, 0, 0]]), channel="base"), [[0.25, 0.5, 1, 0.5]])
    grey = octex.Octex.new(sphere, channels={"c": ("rgb8", 0.5), "d": "rgba8", "e": ("f32",)})
    assert [t for _, t in grey.channels] == ["rgb8", "rgba8", "f32"]
    np.testing.assert_allclose(grey.sample(np.array([[0, 1, 0]]), channel="c"), [[128 / 255] * 3])


@pytest.mark.parametrize(
    "channels, message",
    [
        ({"diffuse": ("rgb9", (1, 1, 1))}, "rgb9"),
        ({"diffuse": ("rgb8", (1, 1))}, "diffuse"),
        ({"diffuse": ("rgb8", (2, 0, 0))}, "diffuse"),
        ({"bad name": ("f32", 0)}, "bad name"),
        ({"x": ("f32", 1), "y": 3}, "channels"),
        ([], "at least one channel"),
    ],
)
def test_bad_channels(sphere, channels, message):
    with pytest.raises(octex.ParameterError) as e:
        octex.Octex.new(sphere, channels=channels)
    assert message in str(e.value)


def test_new_and_save_give_the_cli_file(sphere, tmp_path):
    a, b = tmp_path / "a.otx", tmp_path / "b.otx"
    cli("new", "builtin:sphere", "-o", a)
    t = octex.Octex.new(sphere)
    t.save(b)
    assert a.read_bytes() == b.read_bytes()
    assert t.file == str(b) or str(t.file) == str(b)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "no temporary file left"


def test_info_is_the_cli_json(painted):
    t, otx = painted
    ours, theirs = t.info(), json.loads(cli("info", otx, "--json").stdout)
    # Loaded with its mesh, the tree also knows which way each cell's surface faces (derived
    # from the mesh, not stored: `octex info` reads the file alone), which the memory figures
    # count: those may differ a little; everything else is the same.
    memory = ("memory_bytes", "memory", "packed_memory_bytes")
    assert {k: v for k, v in ours.items() if k not in memory} == {k: v for k, v in theirs.items() if k not in memory}
    for k in ("memory_bytes", "packed_memory_bytes"):
        assert abs(ours[k] - theirs[k]) <= 0.1 * theirs[k], (k, ours[k], theirs[k])
    assert ours["memory"].keys() == theirs["memory"].keys()
    assert t.info()["nodes"] == t.node_count > 1


def test_load_checks_the_mesh_and_force_rebinds(painted, tmp_path):
    t, otx = painted
    cyl = octex.Mesh.builtin("cylinder")
    with pytest.raises(octex.MeshMismatchError) as e:
        octex.Octex.load(otx, cyl)
    assert str(e.value) == cli_error("sample", otx, "builtin:cylinder", "--points", otx).removeprefix(f"{otx}: ")
    assert e.value.expected == t.mesh_fingerprint and e.value.found == cyl.fingerprint
    forced = octex.Octex.load(otx, cyl, force=True)
    assert forced.mesh_fingerprint == cyl.fingerprint and forced.node_count == t.node_count


def test_format_errors(sphere, painted, tmp_path):
    _, otx = painted
    data = otx.read_bytes()
    cut = tmp_path / "cut.otx"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(octex.FormatError) as e:
        octex.Octex.load(cut, sphere)
    assert str(e.value) == cli_error("info", cut)
    assert e.value.path == str(cut) and 0 <= e.value.offset <= len(data)
    bad = tmp_path / "bad.otx"
    bad.write_bytes(b"not an octex at all, really not")
    with pytest.raises(octex.FormatError, match="bad magic"):
        octex.Octex.load(bad, sphere)


def test_save_errors(sphere, tmp_path):
    t = octex.Octex.new(sphere)
    with pytest.raises(octex.IoError) as e:
        t.save(tmp_path / "no" / "such" / "dir" / "a.otx")
    assert isinstance(e.value, OSError) and e.value.errno is not None
    assert "a.otx" in str(e.value)
