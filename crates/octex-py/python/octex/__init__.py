"""octex: octree textures for models with no UV parameterization.

Paint and render textures stored in 3D, in a sparse adaptive octree around a mesh's
reference pose (DeBry, Gibbs, Petty and Robins, SIGGRAPH 2002): no unwrapping, no seams,
detail only where it was painted. A thin layer over the Rust core that the ``octex``
command uses: the same engine, numbers, files and error messages.

>>> import numpy as np, octex
>>> mesh = octex.Mesh.builtin("sphere")
>>> tex = octex.Octex.new(mesh, channels={"diffuse": ("rgb8", (1, 1, 1))})
>>> cam = octex.Camera(eye=(0, 0, 3), width=256, height=256)
>>> report = tex.paint(mesh, cam, [octex.Stroke(points=np.array([[128, 128]]), color=(1, 0, 0))])
>>> tex.sample(np.array([[0, 0, 1]]), channel="diffuse").round(2).tolist()
[[1.0, 0.0, 0.0]]

Errors are ``octex.Error`` and its subclasses (``FormatError``, ``MeshError``,
``ImageError``, ``ParameterError``, ``LimitError``, ``UnsupportedError``,
``MeshMismatchError``, ``IoError``, which is also an ``OSError``, and ``OutOfMemoryError``, a
``LimitError`` that is also a ``MemoryError``), each with the message the CLI prints. Large
allocations stay within a memory budget (``set_max_memory``, 2 GiB by default).
"""

from ._octex import (
    Camera,
    Error,
    FormatError,
    ImageError,
    IoError,
    LimitError,
    Mesh,
    MeshError,
    MeshMismatchError,
    Octex,
    OutOfMemoryError,
    PaintReport,
    ParameterError,
    Stroke,
    UnsupportedError,
    __version__,
    bake,
    export,
    max_memory,
    render,
    set_max_memory,
)

__all__ = [
    "Camera",
    "Error",
    "FormatError",
    "ImageError",
    "IoError",
    "LimitError",
    "Mesh",
    "MeshError",
    "MeshMismatchError",
    "Octex",
    "OutOfMemoryError",
    "PaintReport",
    "ParameterError",
    "Stroke",
    "UnsupportedError",
    "__version__",
    "bake",
    "export",
    "max_memory",
    "render",
    "set_max_memory",
]
