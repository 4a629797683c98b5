"""render and bake: the pixels of `octex render` and the files of `octex bake`."""

import doctest

import numpy as np
import pytest

import octex
from conftest import cli, cli_error, read_png


def test_render_gives_the_cli_pixels(painted, sphere, tmp_path):
    t, otx = painted
    cam = octex.Camera(eye=(0.5, 0.4, 3), width=160, height=120)
    (tmp_path / "cam.json").write_text(cam.to_json())
    img = octex.render(sphere, t, cam, spp=4)
    assert img.shape == (120, 160, 4) and img.dtype == np.uint8
    cli("render", "builtin:sphere", "--octex", otx, "--camera", tmp_path / "cam.json", "-o", tmp_path / "r.png")
    np.testing.assert_array_equal(img[..., :3], read_png(tmp_path / "r.png"))
    cli("render", "builtin:sphere", "--octex", otx, "--camera", tmp_path / "cam.json", "-o", tmp_path / "b.png", "--filter", "box")
    np.testing.assert_array_equal(octex.render(sphere, t, cam, spp=4, filter="box")[..., :3], read_png(tmp_path / "b.png"))
    with pytest.raises(octex.ParameterError):
        octex.render(sphere, t, cam, filter="nearest")
    # Alpha is coverage: opaque inside the silhouette, clear in the corners.
    assert img[60, 80, 3] == 255 and img[0, 0, 3] == 0
    # Painted red shows up.
    assert ((img[..., 0] > 150) & (img[..., 1] < 80)).sum() > 20


def test_render_without_camera_frames_like_the_cli(sphere, tmp_path):
    t = octex.Octex.new(sphere, channels={"diffuse": ("rgb8", (0.2, 0.6, 0.9))})
    t.save(tmp_path / "t.otx")
    img = octex.render(sphere, t, spp=1)
    assert img.shape == (768, 1024, 4)
    cam = octex.Camera.frame(sphere, 1024, 768)
    np.testing.assert_array_equal(img, octex.render(sphere, t, cam, spp=1))


def test_render_errors(sphere):
    t = octex.Octex.new(sphere)
    with pytest.raises(octex.ParameterError, match="spp 0"):
        octex.render(sphere, t, octex.Camera(eye=(0, 0, 3), width=8, height=8), spp=0)
    with pytest.raises(octex.MeshMismatchError):
        octex.render(octex.Mesh.builtin("wing"), t)


def test_bake_gives_the_cli_file(models, tmp_path):
    cube = models / "cube_uv.ply"
    image = models / "spider" / "wal69ar_small.jpg"
    cli("bake", cube, "-o", tmp_path / "cli.otx", "--texture", image)
    mesh = octex.Mesh.load(cube)
    t = octex.bake(mesh, texture=image)
    t.save(tmp_path / "py.otx")
    assert (tmp_path / "py.otx").read_bytes() == (tmp_path / "cli.otx").read_bytes()
    assert t.node_count > 100
    coarse = octex.bake(mesh, texture=image, epsilon=0.2, max_depth=5)
    assert coarse.info()["max_depth"] <= 5 and coarse.node_count < t.node_count
    cli("bake", cube, "-o", tmp_path / "cli-exact.otx", "--texture", image, "--exact-texels")
    exact = octex.bake(mesh, texture=image, exact_texels=True)
    exact.save(tmp_path / "py-exact.otx")
    assert (tmp_path / "py-exact.otx").read_bytes() == (tmp_path / "cli-exact.otx").read_bytes()
    assert exact.node_count > t.node_count


def test_bake_errors(models, tmp_path):
    with pytest.raises(octex.ParameterError) as e:
        octex.bake(octex.Mesh.load(models / "bunny.off"), texture=models / "spider" / "SpiderTex.jpg")
    assert "no texture coordinates" in str(e.value)
    (tmp_path / "x.png").write_bytes(b"not a png")
    with pytest.raises(octex.ImageError) as e:
        octex.bake(octex.Mesh.builtin("square"), texture=tmp_path / "x.png")
    assert str(e.value) == cli_error("bake", "builtin:square", "-o", tmp_path / "o.otx", "--texture", tmp_path / "x.png")


def test_exception_tree():
    for cls in [octex.FormatError, octex.MeshError, octex.ImageError, octex.ParameterError, octex.LimitError,
                octex.UnsupportedError, octex.MeshMismatchError, octex.IoError, octex.OutOfMemoryError]:
        assert issubclass(cls, octex.Error) and cls.__module__ == "octex" and cls.__doc__
    assert issubclass(octex.IoError, OSError) and issubclass(octex.Error, Exception)
    assert issubclass(octex.OutOfMemoryError, octex.LimitError) and issubclass(octex.OutOfMemoryError, MemoryError)


def test_memory_budget_errors_are_memory_errors(painted, sphere):
    """Past the memory budget: a MemoryError (an octex.OutOfMemoryError) with the CLI's message."""
    t, otx = painted
    assert octex.max_memory() == 2 << 30
    try:
        octex.set_max_memory(4 << 10)
        with pytest.raises(MemoryError) as e:
            octex.Octex.load(otx, sphere)
        assert isinstance(e.value, octex.OutOfMemoryError)
        assert e.value.budget == 4 << 10 and e.value.needed > e.value.budget
        assert str(e.value) == cli_error("--max-memory", "4K", "info", otx).removesuffix(" (see --max-memory)")
        cam = octex.Camera(eye=(0, 0, 3), width=512, height=512)
        with pytest.raises(MemoryError) as e:
            t.paint(sphere, cam, [octex.Stroke(points=np.array([[256, 256]]), radius=400, color=(1, 0, 0))])
        assert "per-pixel buffers" in str(e.value) and "over the memory budget of 4 KiB" in str(e.value)
    finally:
        octex.set_max_memory(2 << 30)
    assert octex.Octex.load(otx, sphere).node_count == t.node_count


def test_every_public_name_has_a_docstring_and_a_stub():
    import pathlib

    stub = (pathlib.Path(octex.__file__).parent / "__init__.pyi").read_text()
    assert (pathlib.Path(octex.__file__).parent / "py.typed").exists()
    for name in octex.__all__:
        obj = getattr(octex, name)
        if name != "__version__":
            assert obj.__doc__, name
            assert f"class {name}" in stub or f"def {name}" in stub, name
        if isinstance(obj, type):
            for attr, member in vars(obj).items():
                if not attr.startswith("_"):
                    assert member.__doc__, f"{name}.{attr}"
                    assert f"def {attr}" in stub or f"{attr}:" in stub, f"{name}.{attr} in the stubs"


def test_the_module_example_runs():
    failures, tried = doctest.testmod(octex, verbose=False)
    assert tried > 0 and failures == 0
