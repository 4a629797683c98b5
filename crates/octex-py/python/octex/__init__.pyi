"""Type stubs of the octex package (see the docstrings of the native module for details)."""

import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

_Path = Union[str, "os.PathLike[str]"]
_Vec3 = Tuple[float, float, float]
_ArrayLike = npt.ArrayLike
_ChannelDefault = Union[float, Sequence[float]]
_Channels = Union[
    Dict[str, Union[str, Tuple[str], Tuple[str, _ChannelDefault]]],
    Sequence[str],
]

class Error(Exception):
    """Base class of every error octex raises."""

class FormatError(Error):
    """A malformed ``.otx`` file."""

    path: str
    offset: int

class MeshError(Error):
    """A malformed mesh file (``line`` is 0 for binary formats)."""

    path: str
    line: int

class ImageError(Error):
    """An image that could not be read or written."""

    path: str

class ParameterError(Error):
    """An argument out of range or inconsistent."""

class LimitError(Error):
    """A configured limit was reached."""

class UnsupportedError(Error):
    """A feature or file variant this build does not support."""

class MeshMismatchError(Error):
    """The octex was made for another mesh; ``expected`` and ``found`` are fingerprints."""

    expected: str
    found: str

class IoError(Error, OSError):
    """An operating-system I/O error on ``filename``."""

class OutOfMemoryError(LimitError, MemoryError):
    """Past the memory budget (``needed`` and ``budget`` in bytes), or out of memory (``budget`` None)."""

    needed: int
    budget: Optional[int]

def set_max_memory(nbytes: Optional[int]) -> None:
    """Set the memory budget in bytes for the process (default 2 GiB); ``None``: no budget."""

def max_memory() -> int:
    """The memory budget in bytes."""

class Mesh:
    """A triangle mesh in its reference pose."""

    def __init__(
        self,
        positions: _ArrayLike,
        triangles: _ArrayLike,
        uvs: Optional[_ArrayLike] = None,
        normals: Optional[_ArrayLike] = None,
    ) -> None: ...
    @staticmethod
    def load(path: _Path) -> "Mesh":
        """Load a mesh file (obj, ply, stl, off, gltf, glb) or ``"builtin:NAME"``."""
    @staticmethod
    def builtin(name: str) -> "Mesh":
        """A built-in model by name."""
    @staticmethod
    def builtins() -> List[Tuple[str, str]]:
        """The built-in models as (name, description)."""
    @property
    def positions(self) -> npt.NDArray[np.float32]:
        """(V, 3) read-only."""
    @property
    def triangles(self) -> npt.NDArray[np.uint32]:
        """(T, 3) read-only."""
    @property
    def normals(self) -> npt.NDArray[np.float32]:
        """(V, 3) read-only."""
    @property
    def uvs(self) -> Optional[npt.NDArray[np.float32]]:
        """(V, 2) or None."""
    @property
    def bounds(self) -> npt.NDArray[np.float32]:
        """(2, 3): min and max."""
    @property
    def name(self) -> str: ...
    @property
    def fingerprint(self) -> str: ...
    @property
    def has_texture(self) -> bool: ...
    @property
    def warnings(self) -> List[str]: ...
    def __len__(self) -> int: ...

class Camera:
    """A perspective camera (the camera object of paint scripts)."""

    def __init__(
        self,
        eye: _Vec3,
        target: Optional[_Vec3] = None,
        up: Optional[_Vec3] = None,
        fov_y: Optional[float] = None,
        width: Optional[int] = None,
        height: Optional[int] = None,
        near: Optional[float] = None,
    ) -> None: ...
    @staticmethod
    def frame(mesh: Mesh, width: int = 1024, height: int = 768) -> "Camera":
        """The camera ``octex render`` frames a model with."""
    @property
    def eye(self) -> _Vec3: ...
    @property
    def target(self) -> _Vec3: ...
    @property
    def up(self) -> _Vec3: ...
    @property
    def fov_y(self) -> float: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def near(self) -> float: ...
    def to_json(self) -> str: ...

class Stroke:
    """A brush dragged along screen points (a paint script's stroke)."""

    def __init__(
        self,
        points: _ArrayLike,
        color: Optional[Union[float, Sequence[float]]] = None,
        radius: Optional[float] = None,
        hardness: Optional[float] = None,
        opacity: Optional[float] = None,
        channel: Optional[str] = None,
        mode: Optional[str] = None,
        spacing: Optional[float] = None,
    ) -> None: ...
    @property
    def points(self) -> npt.NDArray[np.float32]:
        """(N, 3): x, y, pressure."""
    @property
    def color(self) -> Union[float, Tuple[float, ...]]: ...
    @property
    def channel(self) -> str: ...
    @property
    def radius(self) -> float: ...
    @property
    def hardness(self) -> float: ...
    @property
    def opacity(self) -> float: ...
    @property
    def spacing(self) -> float: ...
    @property
    def mode(self) -> str: ...
    def to_json(self) -> str: ...

class PaintReport:
    """What a paint call did."""

    strokes: int
    nodes_added: int
    nodes_removed: int
    nodes: int
    pixels_painted: int
    limit_hit: bool
    depth_limited: bool
    frozen_blocked: bool
    seconds: float

class Octex:
    """An octree texture."""

    @staticmethod
    def new(mesh: Mesh, channels: Optional[_Channels] = None) -> "Octex":
        """A one-node octex, every channel at its default (default: white ``diffuse``)."""
    @staticmethod
    def load(path: _Path, mesh: Mesh, force: bool = False) -> "Octex":
        """Read an ``.otx`` made for ``mesh``."""
    def save(self, path: _Path) -> None:
        """Write atomically."""
    def info(self) -> Dict[str, Any]:
        """The dict ``octex info --json`` prints."""
    @property
    def channels(self) -> List[Tuple[str, str]]: ...
    @property
    def node_count(self) -> int: ...
    @property
    def mesh_fingerprint(self) -> str: ...
    @property
    def file(self) -> Optional[str]: ...
    def paint(
        self,
        mesh: Mesh,
        camera: Camera,
        strokes: Sequence[Stroke],
        *,
        max_depth: Optional[int] = None,
        max_nodes: Optional[int] = None,
        frozen: Optional[bool] = None,
        normal_threshold_deg: Optional[float] = None,
        prune_epsilon: Optional[float] = None,
        prune_epsilon_per_depth: Optional[float] = None,
    ) -> PaintReport:
        """Paint strokes with the engine of ``octex paint``."""
    def paint_script(self, mesh: Mesh, path: _Path) -> PaintReport:
        """Apply a paint script file."""
    def sample(
        self,
        points: _ArrayLike,
        normals: Optional[_ArrayLike] = None,
        footprint: Optional[Union[float, _ArrayLike]] = None,
        channel: str = "diffuse",
    ) -> npt.NDArray[np.float32]:
        """Look up (N, 3) points; returns (N, C) float32."""

def render(
    mesh: Mesh, octex: Octex, camera: Optional[Camera] = None, spp: int = 4, filter: str = "smooth"
) -> npt.NDArray[np.uint8]:
    """Render with ``octex render``'s renderer (``filter``: ``"smooth"`` or ``"box"``); returns (H, W, 4) uint8."""

def bake(
    mesh: Mesh,
    texture: Optional[_Path] = None,
    epsilon: float = 0.0,
    max_depth: Optional[int] = None,
    max_nodes: Optional[int] = None,
    exact_texels: bool = False,
    texel_tolerance: Optional[float] = 12.0,
) -> Octex:
    """Bake a UV-textured mesh into an octex, refined until the texels centred in each leaf
    spread at most ``texel_tolerance`` 1/255 steps (``None``: the paper's resolution-matched
    bake; ``exact_texels``: refine until every texel centre reads its own texel back)."""

def export(
    mesh: Mesh,
    octex: Octex,
    path: _Path,
    size: Optional[int] = None,
    padding: int = 8,
    uv: Optional[str] = None,
    channels: Optional[Sequence[str]] = None,
    format: str = "png",
    vertex_colors: bool = False,
    subdivide_to: Optional[float] = None,
    height_scale: Optional[float] = None,
    force: bool = False,
) -> Dict[str, Any]:
    """Export to glTF/GLB, an OBJ folder or a PLY as ``octex export``; returns its ``--json`` report."""
