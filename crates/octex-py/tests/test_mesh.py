"""octex.Mesh: loading, built-ins, arrays, read-only views, errors."""

import errno

import numpy as np
import pytest

import octex


def test_builtins_are_the_cli_models():
    from conftest import cli

    names = [n for n, _ in octex.Mesh.builtins()]
    listed = [line.split()[0].removeprefix("builtin:") for line in cli("models").stdout.splitlines()]
    assert names == listed
    m = octex.Mesh.builtin("square")
    assert m.name == "square" and len(m) == 2
    assert m.positions.dtype == np.float32 and m.positions.shape == (4, 3)
    assert m.triangles.dtype == np.uint32 and m.triangles.tolist() == [[0, 1, 2], [0, 2, 3]]
    np.testing.assert_array_equal(m.bounds, [[0, 0, 0], [1, 1, 0]])
    assert m.uvs.shape == (4, 2)
    assert octex.Mesh.load("builtin:square").fingerprint == m.fingerprint


def test_loaded_files_match_the_cli_fingerprint(models, tmp_path):
    from conftest import cli

    m = octex.Mesh.load(models / "bunny.off")
    assert len(m) == 75408 and m.positions.shape == (37706, 3)
    out = tmp_path / "b.otx"
    cli("new", models / "bunny.off", "-o", out)
    info = octex.Octex.load(out, m).info()
    assert info["mesh_fingerprint"] == m.fingerprint
    spider = octex.Mesh.load(str(models / "spider" / "spider.obj"))
    assert spider.has_texture and spider.uvs is not None


def test_views_are_read_only_and_shared():
    m = octex.Mesh.builtin("sphere")
    p = m.positions
    assert p is m.positions or np.shares_memory(p, m.positions)
    with pytest.raises(ValueError):
        p[0, 0] = 5.0
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-5)


def test_mesh_from_arrays_equals_the_same_mesh_loaded():
    sq = octex.Mesh.builtin("square")
    m = octex.Mesh(sq.positions.astype(np.float64), sq.triangles.astype(np.int64), uvs=sq.uvs)
    assert m.fingerprint == sq.fingerprint
    np.testing.assert_allclose(m.normals, [[0, 0, 1]] * 4)
    tex = octex.Octex.new(m)
    assert tex.mesh_fingerprint == sq.fingerprint


@pytest.mark.parametrize(
    "args, message",
    [
        (([[0, 0, 0], [1, 0, 0]], [[0, 1]]), "triangles: expected an array of shape (N, 3)"),
        (([0, 0, 0], [[0, 1, 2]]), "positions: expected an array of shape (N, 3)"),
        (([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]]), "refers to a missing vertex"),
        (([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, -2]]), "triangles: indices must not be negative"),
        (([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2.5]]), "triangles: expected integers"),
        (([[0, 0, 0], [1, 0, 0], [0, np.nan, 0]], [[0, 1, 2]]), "vertex 2 has a non-finite coordinate"),
        (([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.zeros((0, 3), np.uint32)), "no triangles"),
    ],
)
def test_bad_arrays_name_the_problem(args, message):
    with pytest.raises((octex.ParameterError, octex.MeshError), match=None) as e:
        octex.Mesh(*args)
    assert message in str(e.value)


def test_bad_uvs_and_normals():
    p = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    with pytest.raises(octex.ParameterError, match="uvs: 1 rows for 3 positions"):
        octex.Mesh(p, [[0, 1, 2]], uvs=[[0, 0]])
    with pytest.raises(octex.ParameterError, match=r"normals: expected an array of shape \(N, 3\)"):
        octex.Mesh(p, [[0, 1, 2]], normals=[[0, 0]])


def test_file_errors_are_typed_and_carry_the_cli_message(models, tmp_path):
    from conftest import cli_error

    bad = models / "invalid" / "malformed.obj"
    with pytest.raises(octex.MeshError) as e:
        octex.Mesh.load(bad)
    assert str(e.value) == cli_error("new", bad, "-o", tmp_path / "x.otx")
    assert e.value.path == str(bad) and e.value.line >= 0
    with pytest.raises(octex.IoError) as e:
        octex.Mesh.load(tmp_path / "missing.off")
    assert isinstance(e.value, OSError) and isinstance(e.value, octex.Error)
    assert e.value.errno == errno.ENOENT and e.value.filename == str(tmp_path / "missing.off")
    # The CLI prints the OS error's cause once more after it (issue 10, item 8); the message
    # itself is the same.
    theirs = cli_error("new", tmp_path / "missing.off", "-o", tmp_path / "x.otx")
    assert theirs == str(e.value) or theirs.startswith(str(e.value) + ": "), theirs
    (tmp_path / "a.xyz").write_text("0 0 0\n")
    with pytest.raises(octex.UnsupportedError, match="unknown mesh file extension"):
        octex.Mesh.load(tmp_path / "a.xyz")
    with pytest.raises(octex.ParameterError, match="unknown built-in model"):
        octex.Mesh.builtin("nope")
