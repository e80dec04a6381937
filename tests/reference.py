"""Brute-force references for tests: plain numpy, no Embree, for tiny meshes only."""

from __future__ import annotations

import numpy as np

from nbvplan.camera import Camera


def segment_hits_any_face(origin: np.ndarray, targets: np.ndarray, triangles: np.ndarray,
                          epsilon: float) -> np.ndarray:
    """Moller-Trumbore of every segment against every triangle.

    origin : (3,); targets : (M, 3); triangles : (F, 3, 3). A segment is blocked when a triangle
    crosses it at a parameter t in (1e-9, 1 - epsilon) of origin -> target.
    """
    direction = targets - origin                       # (M, 3)
    v0, v1, v2 = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    e1, e2 = v1 - v0, v2 - v0                          # (F, 3)
    p = np.cross(direction[:, None, :], e2[None, :, :])  # (M, F, 3)
    det = np.einsum("fk,mfk->mf", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = origin[None, None, :] - v0[None, :, :]
        u = np.einsum("mfk,mfk->mf", np.broadcast_to(s, p.shape), p) * inv
        q = np.cross(np.broadcast_to(s, p.shape), e1[None, :, :])
        v = np.einsum("mk,mfk->mf", direction, q) * inv
        t = np.einsum("fk,mfk->mf", e2, q) * inv
    hit = ((np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1)
           & (t > 1e-9) & (t < 1.0 - epsilon))
    return hit.any(axis=1)


def brute_force_visible(vertices: np.ndarray, faces: np.ndarray, camera: Camera,
                        epsilon: float = 1e-4) -> np.ndarray:
    """Sorted indices of the vertices ``camera`` sees, by testing every face."""
    inside = np.flatnonzero(camera.in_image(vertices))
    blocked = segment_hits_any_face(camera.center_w, vertices[inside], vertices[faces], epsilon)
    return inside[~blocked]
