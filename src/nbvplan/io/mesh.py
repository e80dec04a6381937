"""Meshes: load PLY/OBJ/STL/GLB into a validated Scene, write binary PLY, colour coverage.

Reading goes through trimesh (never its ray path) with ``process=False``, so that vertex indices
match the file. Writing PLY is our own: vertex coordinates as doubles, so that UTM-sized
coordinates (5e6 m) survive to the last bit, plus the per-face ``label`` that the simulator's
forests carry (:class:`nbvplan.scene.FaceLabel`).
"""

from __future__ import annotations

import io
import os
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from nbvplan.errors import InputError
from nbvplan.io.atomic import atomic_output
from nbvplan.scene import Scene

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".glb")
"""The mesh file types :func:`load_scene` reads."""

_PLY_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_PLY_VERTEX_PROPERTIES = frozenset({"x", "y", "z", "red", "green", "blue", "alpha"})

# Matplotlib's "jet" colormap as piecewise-linear (position, value) anchors per channel
# (matplotlib's _cm._jet_data), so that colouring needs no matplotlib import.
def load_scene(path: str | os.PathLike) -> Scene:
    """Read a mesh file into a validated :class:`~nbvplan.scene.Scene`.

    Parameters
    ----------
    path : a ``.ply``, ``.obj``, ``.stl`` or ``.glb`` file. A GLB with several meshes (or
        instances of one) is baked into one mesh in the file's root frame; point clouds and
        lines in it are ignored. A PLY's integer per-face property ``label``, where present,
        becomes ``Scene.face_labels``.

    Returns
    -------
    Scene with ``vertices_m`` (N, 3) float64 in the file's frame and units (metres expected).

    Raises
    ------
    InputError
        One line naming the file and the field (``suffix``, ``file``, ``mesh``, ``vertices``,
        ``faces``, ``face_labels``) for anything that is not a usable triangle mesh.
    """
    source = str(path)
    suffix = Path(path).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        what = f"unknown mesh type {suffix!r}" if suffix else "no suffix"
        raise InputError(source, "suffix", f"{what}; use one of {', '.join(MESH_SUFFIXES)}")
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(source, "file", f"cannot read ({exc.strerror or exc})") from None
    if not data:
        raise InputError(source, "file", "is empty")
    file_type = suffix[1:]
    if file_type in ("obj", "stl"):
        data = _as_text_if_needed(data, file_type, source)
    vertices, faces, labels = _read_with_trimesh(data, file_type, source)
    return Scene.from_arrays(vertices, faces, labels, source=source)


def write_ply(path: str | os.PathLike, vertices_m, faces, *, face_labels=None,
              vertex_colors=None, vertex_scalars: Mapping[str, object] | None = None) -> None:
    """Write a triangle mesh as a binary little-endian PLY, atomically.

    Parameters
    ----------
    vertices_m : (N, 3) float, metres; written as double ``x, y, z``
    faces : (F, 3) int, indices into the vertices; written as ``list uchar int vertex_indices``
    face_labels : (F,) int in 0..255 (FaceLabel values), optional; written as uchar ``label``
    vertex_colors : (N, 3) or (N, 4) uint8 RGB(A), optional; written as uchar
        ``red, green, blue`` (and ``alpha`` when given)
    vertex_scalars : name -> (N,) float, optional, e.g. ``{"camera_count": counts}``; each
        written as a float32 vertex property of that name (finite within float32)

    Raises
    ------
    InputError
        Naming the path and the argument for wrong shapes or values, or when the file cannot be
        written.
    """
    source = str(path)
    vertices = _float_array(vertices_m, source, "vertices_m")
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise InputError(source, "vertices_m", f"expected shape (N, 3), got {vertices.shape}")
    if not np.isfinite(vertices).all():
        raise InputError(source, "vertices_m", "contains NaN or infinite coordinates")
    n_vertices = len(vertices)
    if n_vertices > np.iinfo(np.int32).max:
        raise InputError(source, "vertices_m", "too many vertices for int32 face indices")
    face_array = _integer_array(faces, source, "faces")
    if face_array.ndim != 2 or face_array.shape[1] != 3:
        raise InputError(source, "faces", f"expected shape (F, 3), got {face_array.shape}")
    if face_array.size and (face_array.min() < 0 or face_array.max() >= n_vertices):
        raise InputError(source, "faces", f"indices must lie in 0..{n_vertices - 1}")

    vertex_fields: list[tuple[str, str]] = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    vertex_columns: dict[str, np.ndarray] = {"x": vertices[:, 0], "y": vertices[:, 1],
                                             "z": vertices[:, 2]}
    if vertex_colors is not None:
        colors = _integer_array(vertex_colors, source, "vertex_colors")
        if colors.ndim != 2 or colors.shape[0] != n_vertices or colors.shape[1] not in (3, 4):
            raise InputError(source, "vertex_colors",
                             f"expected shape ({n_vertices}, 3) or ({n_vertices}, 4), "
                             f"got {colors.shape}")
        if colors.size and (colors.min() < 0 or colors.max() > 255):
            raise InputError(source, "vertex_colors", "values must lie in 0..255")
        for channel, name in enumerate(("red", "green", "blue", "alpha")[:colors.shape[1]]):
            vertex_fields.append((name, "u1"))
            vertex_columns[name] = colors[:, channel]
    for name, values in (vertex_scalars or {}).items():
        where = f"vertex_scalars.{name}"
        if not isinstance(name, str) or not _PLY_NAME.match(name) or name in vertex_columns \
                or name in _PLY_VERTEX_PROPERTIES:
            raise InputError(source, where, "needs a new name of letters, digits and _")
        column = _float_array(values, source, where)
        if column.shape != (n_vertices,):
            raise InputError(source, where, f"expected shape ({n_vertices},), got {column.shape}")
        with np.errstate(over="ignore", invalid="ignore"):
            column = column.astype("<f4")
        if not np.isfinite(column).all():
            raise InputError(source, where, "contains values that are not finite in float32")
        vertex_fields.append((name, "<f4"))
        vertex_columns[name] = column

    face_fields = [("count", "u1"), ("vertex_indices", "<i4", (3,))]
    labels = None
    if face_labels is not None:
        labels = _integer_array(face_labels, source, "face_labels")
        if labels.shape != (len(face_array),):
            raise InputError(source, "face_labels",
                             f"expected shape ({len(face_array)},), got {labels.shape}")
        if labels.size and (labels.min() < 0 or labels.max() > 255):
            raise InputError(source, "face_labels", "values must lie in 0..255")
        face_fields.append(("label", "u1"))

    vertex_table = np.empty(n_vertices, dtype=vertex_fields)
    for name, column in vertex_columns.items():
        vertex_table[name] = column
    face_table = np.empty(len(face_array), dtype=face_fields)
    face_table["count"] = 3
    face_table["vertex_indices"] = face_array
    if labels is not None:
        face_table["label"] = labels

    ply_types = {"<f8": "double", "<f4": "float", "u1": "uchar"}
    header = ["ply", "format binary_little_endian 1.0", "comment written by nbvplan",
              f"element vertex {n_vertices}"]
    header += [f"property {ply_types[kind]} {name}" for name, kind in vertex_fields]
    header += [f"element face {len(face_array)}", "property list uchar int vertex_indices"]
    if labels is not None:
        header.append("property uchar label")
    header.append("end_header")
    try:
        with atomic_output(path) as tmp, open(tmp, "wb") as handle:
            handle.write(("\n".join(header) + "\n").encode("ascii"))
            handle.write(vertex_table.tobytes())
            handle.write(face_table.tobytes())
            handle.flush()
            os.fsync(handle.fileno())
    except OSError as exc:
        raise InputError(source, "file", f"cannot write ({exc.strerror or exc})") from None


# --- reading helpers -----------------------------------------------------------------------


def _as_text_if_needed(data: bytes, file_type: str, source: str) -> bytes:
    """Bytes that trimesh can decode as UTF-8, or an InputError for binary garbage.

    trimesh guesses the encoding of text it cannot decode with an optional package
    (charset_normalizer); failing that, it raises an ImportError that would confuse the user.
    Geometry lines are ASCII, so undecodable bytes (in comments or names) become U+FFFD.
    """
    if file_type == "stl" and len(data) >= 84:
        n_triangles = int.from_bytes(data[80:84], "little")
        if len(data) == 84 + 50 * n_triangles:
            return data  # binary STL, consistent with its own triangle count
    if b"\x00" in data:
        kind = ("neither a binary STL (its size does not match its triangle count) nor ASCII"
                if file_type == "stl" else "binary data, not a text OBJ")
        raise InputError(source, "mesh", kind)
    return data.decode("utf-8", errors="replace").encode("utf-8")


def _read_with_trimesh(data: bytes, file_type: str, source: str):
    """(vertices (N, 3) float64, faces (F, 3) int64, labels (F,) or None) from file bytes."""
    import trimesh  # imported here: it takes about half a second, which every CLI call would pay

    options: dict[str, object] = {"process": False, "skip_materials": True}
    if file_type == "obj":
        options["maintain_order"] = True  # keep the file's vertex order
    try:
        loaded = trimesh.load_scene(io.BytesIO(data), file_type=file_type, **options)
        return _bake(loaded, file_type, source, trimesh.Trimesh)
    except InputError:
        raise
    except Exception as exc:  # trimesh raises anything from ValueError to IndexError
        raise InputError(source, "mesh", f"not a readable {file_type.upper()} mesh "
                                         f"({type(exc).__name__}: {_one_line(exc)})") from None


def _bake(loaded, file_type: str, source: str, mesh_type: type):
    """One mesh from every triangle mesh instance of a trimesh Scene, in the root frame."""
    parts, kinds = [], set()
    for node in loaded.graph.nodes_geometry:
        transform, geometry_name = loaded.graph[node]
        geometry = loaded.geometry[geometry_name]
        kinds.add(type(geometry).__name__)
        if isinstance(geometry, mesh_type) and len(geometry.faces):
            parts.append((geometry, np.asarray(transform, dtype=np.float64)))
    raw_ply: Mapping = {}
    if file_type == "ply" and loaded.geometry:
        raw_ply = next(iter(loaded.geometry.values())).metadata.get("_ply_raw", {})
        _check_ply_lengths(raw_ply, source)
    if not parts:
        what = "a point cloud" if "PointCloud" in kinds else "no triangles"
        raise InputError(source, "faces", f"the mesh has no faces ({what})")
    vertex_blocks, face_blocks, offset = [], [], 0
    for geometry, transform in parts:
        vertices = np.asarray(geometry.vertices, dtype=np.float64)
        if not np.array_equal(transform, np.eye(4)):
            vertices = vertices @ transform[:3, :3].T + transform[:3, 3]
        vertex_blocks.append(vertices)
        face_blocks.append(np.asarray(geometry.faces, dtype=np.int64) + offset)
        offset += len(vertices)
    labels = None
    if file_type == "ply":
        labels = _ply_face_labels(raw_ply, source, len(face_blocks[0]))
    return np.concatenate(vertex_blocks), np.concatenate(face_blocks), labels


def _check_ply_lengths(raw: Mapping, source: str) -> None:
    """Refuse a PLY that holds fewer elements than its header declares.

    trimesh reads a truncated ASCII PLY without complaint, returning what is there.
    """
    for element_name, element in raw.items():
        declared = element.get("length")
        data = element.get("data")
        columns = list(data.values()) if isinstance(data, dict) else [data]
        for column in columns:
            if declared is not None and column is not None and len(column) != declared:
                raise InputError(source, "mesh",
                                 f"truncated: the header declares {declared} {element_name} "
                                 f"elements, the file holds {len(column)}")


def _ply_face_labels(raw: Mapping, source: str, n_faces: int) -> np.ndarray | None:
    """The PLY's per-face ``label`` property, or None where the file has none."""
    data = raw.get("face", {}).get("data")
    names = getattr(getattr(data, "dtype", None), "names", None)
    if isinstance(data, dict):
        labels = data.get("label")
    elif names and "label" in names:
        labels = data["label"]
    else:
        return None
    if labels is None:
        return None
    labels = np.asarray(labels)
    if labels.ndim == 2 and labels.shape[1] == 1:  # trimesh's ASCII reader gives (F, 1)
        labels = labels[:, 0]
    if labels.ndim != 1 or not np.issubdtype(labels.dtype, np.integer):
        raise InputError(source, "face_labels", "the face property label must be one integer")
    if len(labels) != n_faces:
        # trimesh splits quads into triangles; labels would no longer line up with faces.
        raise InputError(source, "face_labels",
                         f"{len(labels)} labels for {n_faces} triangles (polygons with more "
                         "than 3 corners cannot carry labels)")
    return labels


def _float_array(values, source: str, where: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputError(source, where, f"not numeric ({_one_line(exc)})") from None
    return array


def _integer_array(values, source: str, where: str) -> np.ndarray:
    try:
        array = np.asarray(values)
    except (TypeError, ValueError) as exc:
        raise InputError(source, where, f"not an array ({_one_line(exc)})") from None
    if array.dtype == np.bool_ or not (np.issubdtype(array.dtype, np.integer) or array.size == 0):
        raise InputError(source, where, f"must be integers, got dtype {array.dtype}")
    return array.astype(np.int64)


def _one_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    text = lines[0] if lines else "no detail"
    return text if len(text) <= 120 else text[:117] + "..."
