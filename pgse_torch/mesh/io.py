"""Meshes as given: the :class:`Mesh` type, reading files, and accepting what callers pass.

``vertices (N, 3) float64`` and ``faces (F, 3) int64`` on the caller's vertex ids, which every
result of the package refers to.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import numpy as np
import torch

from ..errors import MeshError

__all__ = ["Mesh", "load_mesh", "as_mesh"]


@dataclass
class Mesh:
    """A triangle mesh as loaded: ``vertices (N, 3) float64``, ``faces (F, 3) int64``.

    ``name`` is the file it came from (or any label) and is used in error messages.
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "<mesh>"

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=np.float64)
        self.faces = np.asarray(self.faces)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise MeshError(self.name, f"vertices must be (N, 3), got {tuple(self.vertices.shape)}")
        if self.faces.size == 0:
            self.faces = self.faces.reshape(0, 3)
        if self.faces.ndim != 2 or self.faces.shape[1] != 3:
            raise MeshError(self.name, f"faces must be (F, 3) triangles, got {tuple(self.faces.shape)}")
        if not np.issubdtype(self.faces.dtype, np.integer):
            if self.faces.size and not np.all(np.isfinite(self.faces)):
                raise MeshError(self.name, "face indices are not finite")
            if self.faces.size and np.any(self.faces != np.round(self.faces)):
                raise MeshError(self.name, "face indices are not integers")
        self.faces = self.faces.astype(np.int64)

    @classmethod
    def from_trimesh(cls, tm, name: str | None = None) -> "Mesh":
        return cls(np.asarray(tm.vertices), np.asarray(tm.faces), name or "<trimesh>")

    def content_hash(self) -> str:
        """SHA-1 of the vertex and face arrays (a cache key independent of the file name)."""
        h = hashlib.sha1()
        h.update(np.ascontiguousarray(self.vertices, dtype=np.float64).tobytes())
        h.update(np.ascontiguousarray(self.faces, dtype=np.int64).tobytes())
        return h.hexdigest()

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    def __repr__(self) -> str:
        return f"Mesh(name={self.name!r}, vertices={self.vertices.shape[0]}, faces={self.faces.shape[0]})"


def load_mesh(path, name: str | None = None) -> Mesh:
    """Read a triangle mesh with trimesh (OFF, PLY, OBJ, STL, GLB, ...) without processing.

    A plain ASCII OFF file of triangles (the TOSCA and SCAPE format) is read by numpy's C parser
    instead (:func:`_read_triangle_off`, about 10x faster on large scans; the same arrays); any
    other file, or an OFF file it does not take, goes to trimesh.

    trimesh's default ``process=True`` merges vertices and would renumber them;
    labels are vertex ids, so the file's vertex order is kept here and cleaning
    happens in :func:`prepare_mesh` with a map back.

    Raises:
        MeshError: the file is missing, empty, not a mesh, or has no triangles.
    """
    path = os.fspath(path)
    name = name or path
    if not os.path.exists(path):
        raise MeshError(name, "file does not exist")
    if os.path.getsize(path) == 0:
        raise MeshError(name, "file is empty")
    fast = _read_triangle_off(path)
    if fast is not None:
        return Mesh(fast[0], fast[1], name)
    import trimesh  # here: importing it takes about half a second

    try:
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types on broken files
        raise MeshError(name, f"could not be read as a mesh ({type(exc).__name__}: {exc})") from None
    if isinstance(loaded, trimesh.Scene) or not hasattr(loaded, "faces"):
        raise MeshError(name, "file holds no triangle mesh")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces)
    if vertices.shape[0] == 0:
        raise MeshError(name, "mesh has no vertices")
    if faces.size == 0:
        raise MeshError(name, "mesh has no faces (a point cloud is not supported)")
    return Mesh(vertices, faces, name)


def _read_triangle_off(path: str):
    """``(vertices (N, 3) float64, faces (F, 3) int64)`` of an ASCII OFF file holding exactly its
    declared vertices (three coordinates each) and triangles, and nothing else; None for anything
    else (comments, colours, polygons, other counts, binary or unreadable text), which trimesh
    then reads (with its own errors). The numbers are parsed as trimesh parses them: the same
    arrays, bit for bit (checked on every TOSCA and SCAPE file)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
            if head[:3] != b"OFF" or head[3:4] not in (b"\n", b"\r", b" ", b"\t"):
                return None
            raw = head + fh.read()
        if b"#" in raw:
            return None
        lines = [line for line in raw.decode("ascii").splitlines() if line.strip()]
        header = lines[0].split()
        counts, body = (header[1:], lines[1:]) if len(header) > 1 else (lines[1].split(), lines[2:])
        nv, nf = int(counts[0]), int(counts[1])
        if nv <= 0 or nf <= 0 or len(body) != nv + nf:
            return None
        vertices = np.loadtxt(body[:nv], dtype=np.float64, ndmin=2)
        faces = np.loadtxt(body[nv:], dtype=np.int64, ndmin=2)
    except (OSError, ValueError, IndexError, UnicodeDecodeError):
        return None
    if vertices.shape != (nv, 3) or faces.shape != (nf, 4) or np.any(faces[:, 0] != 3):
        return None
    return vertices, np.ascontiguousarray(faces[:, 1:])


def as_mesh(obj, name: str | None = None) -> Mesh:
    """Accept a :class:`Mesh`, a path, a trimesh object or a ``(vertices, faces)`` pair."""
    if isinstance(obj, Mesh):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return load_mesh(obj, name)
    if hasattr(obj, "vertices") and hasattr(obj, "faces"):
        return Mesh(np.asarray(obj.vertices), np.asarray(obj.faces), name or getattr(obj, "name", None) or "<mesh>")
    if isinstance(obj, (tuple, list)) and len(obj) == 2:
        v, f = obj
        if isinstance(v, torch.Tensor):
            v, f = v.detach().cpu().numpy(), f.detach().cpu().numpy()
        return Mesh(v, f, name or "<mesh>")
    raise TypeError(f"expected a Mesh, a path, a trimesh or (vertices, faces), got {type(obj).__name__}")
