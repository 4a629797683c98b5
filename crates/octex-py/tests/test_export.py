"""export: the files of `octex export`, from the same library call."""

import json

import pytest

import octex
from conftest import cli, cli_error


def test_export_gives_the_cli_files(painted, tmp_path):
    t, otx = painted
    # Same file name in two folders: images inside a GLB are named after the file's stem.
    (tmp_path / "py").mkdir()
    (tmp_path / "cli").mkdir()
    py_glb, cli_glb = tmp_path / "py" / "out.glb", tmp_path / "cli" / "out.glb"
    report = octex.export(octex.Mesh.builtin("sphere"), t, py_glb, size=256, padding=4)
    out = cli("export", "builtin:sphere", otx, "-o", cli_glb, "--size", "256", "--padding", "4", "--json")
    want = json.loads(out.stdout)
    assert py_glb.read_bytes() == cli_glb.read_bytes()
    assert report["kind"] == "glb" and report["image_size"] == [256, 256]
    for key in ("uv", "uv_layout", "charts", "texture_sets", "texels", "triangles", "vertices", "channels"):
        assert report[key] == want[key], key
    assert report["files"][0]["bytes"] == py_glb.stat().st_size


def test_export_obj_folder_and_vertex_colours(painted, tmp_path):
    t, _ = painted
    sphere = octex.Mesh.builtin("sphere")
    r = octex.export(sphere, t, tmp_path / "folder", size=64, padding=2)
    assert r["kind"] == "obj"
    names = sorted(p.name for p in (tmp_path / "folder").iterdir())
    assert any(n.endswith(".obj") for n in names) and any(n.endswith(".mtl") for n in names)
    assert any(n.endswith(".png") for n in names)
    r = octex.export(sphere, t, tmp_path / "vc.ply")
    assert r["kind"] == "ply" and r["vertices"] == len(sphere.positions)
    assert (tmp_path / "vc.ply").read_bytes().startswith(b"ply")


def test_export_errors_are_the_clis(painted, tmp_path):
    t, otx = painted
    sphere = octex.Mesh.builtin("sphere")
    with pytest.raises(octex.ParameterError) as e:
        octex.export(sphere, t, tmp_path / "x.glb", channels=["nope"])
    assert str(e.value) in cli_error("export", "builtin:sphere", otx, "-o", tmp_path / "y.glb", "--channels", "nope")
    with pytest.raises(octex.ParameterError, match="size"):
        octex.export(sphere, t, tmp_path / "x.glb", size=16385)
    with pytest.raises(octex.ParameterError, match="uv"):
        octex.export(sphere, t, tmp_path / "x.glb", uv="sideways")
    with pytest.raises(octex.MeshMismatchError):
        octex.export(octex.Mesh.builtin("wing"), t, tmp_path / "x.glb")
    out = tmp_path / "out"
    out.mkdir()
    (out / "file").write_text("")
    with pytest.raises(octex.IoError):
        octex.export(sphere, t, out / "file" / "under.glb", size=64, padding=2)
    # Nothing half-written is left behind, by any of the failed exports.
    assert sorted(p.name for p in out.iterdir()) == ["file"]
    assert not (tmp_path / "x.glb").exists() and not (tmp_path / "y.glb").exists()
