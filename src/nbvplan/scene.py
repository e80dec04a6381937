"""Scene: a validated triangle mesh with an Embree ray engine built once.

Coordinates stay in the mesh's own frame, in float64, everywhere in the API. Embree works in
float32, which loses decimetres at UTM-sized coordinates (5e6 m), so the engine alone sees the
mesh shifted by ``engine_origin_m`` (a rounded centre of the bounding box); every query shifts its
rays by the same offset in float64 before the cast, and callers never see the shift.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from nbvplan.errors import InputError

DEFAULT_SEGMENT_EPSILON = 1e-4
"""Segments to vertices are shortened by this fraction of their length, so that a vertex's own
faces (which contain the segment's end point) never count as occluders."""

NORMAL_AGREEMENT = 0.3
"""A vertex has a normal when the area-weighted sum of its faces' unit normals is at least this
share of their total area: below it the faces point opposite ways (a double-sided card, a
fold sharper than about 145 degrees) and no one surface direction describes the vertex."""


class FaceLabel(IntEnum):
    """What a face is, where the scene knows it (simulated forests do; photogrammetry does not)."""

    UNKNOWN = 0
    GROUND = 1
    TRUNK = 2
    FOLIAGE = 3
    TARGET = 4


@dataclass(frozen=True, eq=False)
class Scene:
    """A triangle mesh ready for exact visibility queries.

    Build it with :meth:`Scene.from_arrays`, which validates the input.
    """

    vertices_m: np.ndarray
    """(N, 3) float64, metres, mesh frame."""
    faces: np.ndarray
    """(F, 3) int64 indices into ``vertices_m``; degenerate faces already removed."""
    face_labels: np.ndarray | None = None
    """(F,) uint8 :class:`FaceLabel` values, or None when the mesh has no labels."""
    dropped_faces: int = 0
    """How many degenerate faces (repeated indices or zero area) were removed on load."""
    engine_origin_m: np.ndarray = field(init=False, repr=False)
    _engine: object = field(init=False, repr=False)
    cache: dict = field(init=False, repr=False, default_factory=dict)
    """Derived per-scene data built once on demand (e.g. the depth table of
    :mod:`nbvplan.visibility`), keyed by its builder."""

    def __post_init__(self) -> None:
        lower, upper = self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)
        object.__setattr__(self, "engine_origin_m", np.round((lower + upper) / 2.0))
        object.__setattr__(self, "_engine", _build_engine(self.vertices_m - self.engine_origin_m,
                                                          self.faces))
        for array in (self.vertices_m, self.faces, self.face_labels):
            if array is not None:
                array.setflags(write=False)

    @classmethod
    def from_arrays(cls, vertices, faces, face_labels=None, source: str = "") -> Scene:
        """Validate a mesh and build its ray engine.

        Parameters
        ----------
        vertices : (N, 3) array-like of float, metres
        faces : (F, 3) array-like of int, indices into vertices
        face_labels : (F,) array-like of int (FaceLabel values), optional
        source : file name used in error messages

        Raises
        ------
        InputError
            Non-finite coordinates, no faces, indices out of range, wrong shapes, or nothing left
            after dropping degenerate faces. Degenerate faces are dropped with a warning.
        """
        try:
            vertices = np.array(vertices, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(source, "vertices", f"not numeric ({exc})") from None
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
            raise InputError(source, "vertices", f"expected shape (N, 3), got {vertices.shape}")
        bad = ~np.isfinite(vertices).all(axis=1)
        if bad.any():
            raise InputError(source, "vertices",
                             f"{int(bad.sum())} vertices have NaN or infinite coordinates "
                             f"(first at index {int(np.flatnonzero(bad)[0])})")
        try:
            faces_arr = np.asarray(faces)
            integral = (faces_arr.size == 0 or np.issubdtype(faces_arr.dtype, np.integer)
                        or (np.all(np.isfinite(faces_arr))
                            and np.all(faces_arr == np.round(faces_arr))))
            faces_arr = faces_arr.astype(np.int64)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InputError(source, "faces", f"not integer indices ({exc})") from None
        if not integral:
            raise InputError(source, "faces", "indices must be integers")
        if faces_arr.size == 0:
            raise InputError(source, "faces", "the mesh has no faces")
        if faces_arr.ndim != 2 or faces_arr.shape[1] != 3:
            raise InputError(source, "faces", f"expected triangles (F, 3), got {faces_arr.shape}")
        out_of_range = (faces_arr < 0) | (faces_arr >= len(vertices))
        if out_of_range.any():
            first = int(np.flatnonzero(out_of_range.any(axis=1))[0])
            raise InputError(source, "faces",
                             f"face {first} indexes a vertex outside 0..{len(vertices) - 1}")
        labels = None
        if face_labels is not None:
            labels = np.asarray(face_labels)
            if labels.shape != (len(faces_arr),):
                raise InputError(source, "face_labels",
                                 f"expected {len(faces_arr)} labels, got shape {labels.shape}")
            valid = {int(label) for label in FaceLabel}
            if not np.isin(labels, list(valid)).all():
                raise InputError(source, "face_labels", f"labels must be one of {sorted(valid)}")
            labels = labels.astype(np.uint8)

        keep = _non_degenerate(vertices, faces_arr)
        dropped = int((~keep).sum())
        if dropped == len(faces_arr):
            raise InputError(source, "faces", "every face is degenerate (zero area)")
        if dropped:
            warnings.warn(f"{source or 'mesh'}: dropped {dropped} degenerate faces",
                          stacklevel=2)
            faces_arr = faces_arr[keep]
            labels = None if labels is None else labels[keep]
        return cls(vertices_m=vertices, faces=np.ascontiguousarray(faces_arr),
                   face_labels=labels, dropped_faces=dropped)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices_m)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def bounds_m(self) -> np.ndarray:
        """(2, 3) float64: the lower and upper corners of the bounding box."""
        return np.stack([self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)])

    def vertex_labels(self) -> np.ndarray | None:
        """(N,) uint8: per vertex the highest-priority label of its faces, or None.

        Priority: target > ground > trunk > foliage > unknown, so that a ground vertex under a
        trunk still counts as ground.
        """
        if self.face_labels is None:
            return None
        priority = np.array([0, 3, 2, 1, 4])  # by FaceLabel value
        inverse = np.array([FaceLabel.UNKNOWN, FaceLabel.FOLIAGE, FaceLabel.TRUNK,
                            FaceLabel.GROUND, FaceLabel.TARGET], dtype=np.uint8)
        best = np.zeros(self.n_vertices, dtype=np.int64)
        face_priority = np.repeat(priority[self.face_labels], 3)
        np.maximum.at(best, self.faces.ravel(), face_priority)
        return inverse[best]

    def vertex_normals(self) -> np.ndarray:
        """(N, 3) float64 unit vertex normals, world frame, built once and kept in ``cache``.

        Each vertex's normal is the sum of its faces' unit normals weighted by their areas (the
        faces' cross products, summed and normalised), in the direction the faces' winding
        gives. Where the faces disagree (the sum is shorter than :data:`NORMAL_AGREEMENT` of
        their total area) and at vertices of no face, the normal is the zero vector: ill-defined
        (see :func:`nbvplan.camera.pixel_footprint_m`, which treats such a vertex as facing
        the camera). The sign does not matter to its users.
        """
        normals = self.cache.get("vertex_normals")
        if normals is None:
            corners = self.vertices_m[self.faces]
            doubled = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            summed = np.zeros((self.n_vertices, 3))
            area = np.zeros(self.n_vertices)
            for k in range(3):
                np.add.at(summed, self.faces[:, k], doubled)
                np.add.at(area, self.faces[:, k], np.linalg.norm(doubled, axis=1))
            length = np.linalg.norm(summed, axis=1)
            defined = (length > 0.0) & (length >= NORMAL_AGREEMENT * area)
            normals = np.zeros((self.n_vertices, 3))
            normals[defined] = summed[defined] / length[defined, None]
            normals.setflags(write=False)
            normals = self.cache.setdefault("vertex_normals", normals)
        return normals

    def segments_occluded(self, origins_w: np.ndarray, targets_w: np.ndarray,
                          epsilon: float = DEFAULT_SEGMENT_EPSILON) -> np.ndarray:
        """Whether each segment from an origin to a target crosses a face.

        Parameters
        ----------
        origins_w : (M, 3) or (3,) float, metres, mesh frame
        targets_w : (M, 3) float, metres, mesh frame
        epsilon : the segment ends this fraction of its length short of its target

        Returns
        -------
        (M,) bool, True where something blocks the segment.
        """
        targets = np.asarray(targets_w, dtype=np.float64)
        origins = np.asarray(origins_w, dtype=np.float64)
        return self.engine_segments_occluded(self.to_engine_frame(origins),
                                             (targets - origins).astype(np.float32), epsilon)

    def to_engine_frame(self, points_w: np.ndarray) -> np.ndarray:
        """(..., 3) mesh-frame points -> float32 points in the ray engine's shifted frame."""
        return (np.asarray(points_w, dtype=np.float64) - self.engine_origin_m).astype(np.float32)

    def engine_segments_occluded(self, origins_e: np.ndarray, offsets: np.ndarray,
                                 epsilon: float = DEFAULT_SEGMENT_EPSILON) -> np.ndarray:
        """:meth:`segments_occluded` with the origins already in the engine frame.

        Parameters
        ----------
        origins_e : (M, 3) or (3,) float32, from :meth:`to_engine_frame`
        offsets : (M, 3) float32, target minus origin in metres (frame-independent); the
            segment is ``origin + t * offset`` for t in [0, 1 - epsilon]

        The hot path computes the offsets in float64 and rounds them once.
        """
        if len(offsets) == 0:
            return np.zeros(0, dtype=bool)
        origins = np.broadcast_to(origins_e, offsets.shape)
        tfar = np.full(len(offsets), 1.0 - epsilon, dtype=np.float32)
        hit = self._engine.run(origins, np.ascontiguousarray(offsets, dtype=np.float32),
                               dists=tfar, query="OCCLUDED")
        return np.asarray(hit) != -1

    def engine_rays_blocked(self, origins_e: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """(M,) bool: whether each unbounded ray hits any face (an occlusion query, cheaper than
        finding the first hit as :meth:`cast_rays` does).

        ``origins_e``: (M, 3) float32 from :meth:`to_engine_frame`; ``directions``: (M, 3)
        float32.
        """
        if len(directions) == 0:
            return np.zeros(0, dtype=bool)
        hit = self._engine.run(np.ascontiguousarray(origins_e, dtype=np.float32),
                               np.ascontiguousarray(directions, dtype=np.float32),
                               query="OCCLUDED")
        return np.asarray(hit) != -1

    def engine_first_hit(self, origins_e: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """(M,) float32 distance along each ray to the first face, ``inf`` where it hits none.

        ``origins_e``: (M, 3) float32 from :meth:`to_engine_frame`; ``directions``: (M, 3)
        float32 unit vectors. The depth table casts its rays through this.
        """
        if len(directions) == 0:
            return np.zeros(0, dtype=np.float32)
        result = np.array(self._engine.run(np.ascontiguousarray(origins_e, dtype=np.float32),
                                           np.ascontiguousarray(directions, dtype=np.float32),
                                           query="DISTANCE"), dtype=np.float32)
        result[result >= _ENGINE_MISS] = np.inf  # Embree's tfar of a miss: 1e37
        return result

    def cast_rays(self, origins_w: np.ndarray, directions_w: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """First face hit along each ray.

        Parameters
        ----------
        origins_w : (M, 3) or (3,) float, metres, mesh frame
        directions_w : (M, 3) float, unit vectors

        Returns
        -------
        face_index : (M,) int64, -1 where the ray hits nothing
        distance_m : (M,) float64, inf where the ray hits nothing
        """
        directions = np.asarray(directions_w, dtype=np.float64)
        origins = np.broadcast_to(np.asarray(origins_w, dtype=np.float64), directions.shape)
        if len(directions) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        start = (origins - self.engine_origin_m).astype(np.float32)
        result = self._engine.run(start, directions.astype(np.float32), query="INTERSECT",
                                  output=1)
        face_index = np.asarray(result["primID"]).astype(np.int64)
        distance = np.asarray(result["tfar"]).astype(np.float64)
        distance[face_index < 0] = np.inf
        return face_index, distance


_ENGINE_MISS = np.float32(1e36)
"""Distances from the engine at or above this are misses."""


def _non_degenerate(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: faces with three distinct indices and a non-zero area."""
    distinct = ((faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                & (faces[:, 0] != faces[:, 2]))
    corners = vertices[faces]
    edge_a = corners[:, 1] - corners[:, 0]
    edge_b = corners[:, 2] - corners[:, 0]
    doubled_area = np.linalg.norm(np.cross(edge_a, edge_b), axis=1)
    # Relative to the face's own size, so that the test is the same near the origin and at UTM.
    longest_sq = np.maximum((edge_a * edge_a).sum(axis=1), (edge_b * edge_b).sum(axis=1))
    return distinct & (doubled_area > 1e-9 * longest_sq)


def _build_engine(vertices_local: np.ndarray, faces: np.ndarray):
    # Imported here so that modules which only need the dataclass stay importable without Embree.
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    engine = rtcore_scene.EmbreeScene()
    TriangleMesh(engine, np.ascontiguousarray(vertices_local, dtype=np.float32),
                 np.ascontiguousarray(faces, dtype=np.int32))
    return engine
