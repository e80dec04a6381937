"""Fused per-vertex kernels (Numba) for scoring a candidate camera from the sky table.

Measured reason (benchmarks/plan_speed.py): scoring a candidate from the sky table in numpy
costs ~6 ms for 26k vertices in view, almost all of it memory traffic between a dozen array
passes; one compiled pass over the vertices does the frustum test, the bilinear table lookup
and the J_v or J_d sum at once, in a fraction of that, and releases the GIL so candidates
score in parallel on threads.

The maths is that of :mod:`nbvplan.visibility` (frustum planes, octahedral bins) and
:mod:`nbvplan.fitness` (alpha, packed information matrices, closed-form log det); the tests
check the kernel against those numpy versions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

VISIBILITY = 0
GEOMETRY = 1


@njit(cache=True, nogil=True, fastmath=False)
def sky_fitness_batch(points, subset_index, table_rows, cell_start, cell_stop, cell_centres,
                      cell_radii, centres, normals, rotations, min_depth, clear, row_bytes, grid,
                      kind, alpha, information, log_det, focal, eps, out):  # pragma: no cover
    """Estimated J_v or J_d gain of P candidate cameras from the sky table, into ``out`` (P,).

    Parameters
    ----------
    points : (K, 3) float64 vertex positions in cell order, metres
    subset_index : (K,) int64 cell-ordered row -> index into the fitness state
    table_rows : (K,) int64 cell-ordered row -> row of the sky table
    cell_start, cell_stop : (C,) int64 rows of each cell; cell_centres : (C, 3), cell_radii : (C,)
        bounding spheres of the cells (see visibility._CellIndex)
    centres : (P, 3) camera centres; normals : (P, 5, 3) inward frustum normals (row 0 forward);
    rotations : (P, 3, 3) R_cam_from_world
    min_depth : near-plane distance along the forward axis, metres
    clear : (R * row_bytes,) uint8 flattened bit-packed sky table (bin (i, j) of row r is bit
        i * G + j of its row, little-endian); row_bytes : bytes per row; grid : G
    kind : VISIBILITY or GEOMETRY
    alpha : (S,) J_v weights; information : (S, 6) packed I_i; log_det : (S,) log det(I_i + eps)
    focal : focal length in pixels; eps : J_d prior
    out : (P,) float64, written: the J_v sum or the J_d gain over the placed views

    Cells whose bounding sphere lies outside a frustum plane are skipped whole and cells wholly
    inside skip the per-vertex test, as :meth:`visibility.VertexVisibility.in_frustum` does.
    """
    for p in range(centres.shape[0]):
        out[p] = _one_camera(points, subset_index, table_rows, cell_start, cell_stop,
                             cell_centres, cell_radii, centres[p], normals[p], rotations[p],
                             min_depth, clear, row_bytes, grid, kind, alpha, information,
                             log_det, focal, eps)


@njit(cache=True, nogil=True, fastmath=False)
def _one_camera(points, subset_index, table_rows, cell_start, cell_stop, cell_centres,
                cell_radii, centre, normals, rotation, min_depth, clear, row_bytes, grid, kind,
                alpha, information, log_det, focal, eps):  # pragma: no cover
    lengths = np.empty(5)
    for j in range(5):
        lengths[j] = math.sqrt(normals[j, 0] ** 2 + normals[j, 1] ** 2 + normals[j, 2] ** 2)
    total = 0.0
    g = grid
    r0x, r0y, r0z = rotation[0, 0], rotation[0, 1], rotation[0, 2]
    r1x, r1y, r1z = rotation[1, 0], rotation[1, 1], rotation[1, 2]
    r2x, r2y, r2z = rotation[2, 0], rotation[2, 1], rotation[2, 2]
    for cell in range(cell_start.shape[0]):
        dx = cell_centres[cell, 0] - centre[0]
        dy = cell_centres[cell, 1] - centre[1]
        dz = cell_centres[cell, 2] - centre[2]
        outside = False
        inside = True
        for j in range(5):
            distance = (dx * normals[j, 0] + dy * normals[j, 1] + dz * normals[j, 2]) / lengths[j]
            if j == 0:
                distance -= min_depth
            margin = distance / cell_radii[cell]
            if margin < -1.0:
                outside = True
                break
            if not margin > 1.0:
                inside = False
        if outside:
            continue
        for row in range(cell_start[cell], cell_stop[cell]):
            ox = points[row, 0] - centre[0]
            oy = points[row, 1] - centre[1]
            oz = points[row, 2] - centre[2]
            if not inside:
                if not ox * normals[0, 0] + oy * normals[0, 1] + oz * normals[0, 2] > min_depth:
                    continue
                if ox * normals[1, 0] + oy * normals[1, 1] + oz * normals[1, 2] < 0.0:
                    continue
                if ox * normals[2, 0] + oy * normals[2, 1] + oz * normals[2, 2] < 0.0:
                    continue
                if not ox * normals[3, 0] + oy * normals[3, 1] + oz * normals[3, 2] > 0.0:
                    continue
                if not ox * normals[4, 0] + oy * normals[4, 1] + oz * normals[4, 2] > 0.0:
                    continue
            # Direction vertex -> camera is -offset; octahedral coordinates of the hemisphere.
            l1 = abs(ox) + abs(oy) + abs(oz)
            px = -ox / l1
            py = -oy / l1
            x = (px + py + 1.0) * (0.5 * g) - 0.5
            y = (px - py + 1.0) * (0.5 * g) - 0.5
            x = min(max(x, 0.0), g - 1.0)
            y = min(max(y, 0.0), g - 1.0)
            i0 = min(int(x), g - 2)
            j0 = min(int(y), g - 2)
            fx = x - i0
            fy = y - j0
            base = table_rows[row] * row_bytes
            k = i0 * g + j0
            c00 = (clear[base + (k >> 3)] >> (k & 7)) & 1
            c01 = (clear[base + ((k + 1) >> 3)] >> ((k + 1) & 7)) & 1
            c10 = (clear[base + ((k + g) >> 3)] >> ((k + g) & 7)) & 1
            c11 = (clear[base + ((k + g + 1) >> 3)] >> ((k + g + 1) & 7)) & 1
            weight = ((c00 * (1.0 - fy) + c01 * fy) * (1.0 - fx)
                      + (c10 * (1.0 - fy) + c11 * fy) * fx)
            if weight <= 0.0:
                continue
            index = subset_index[row]
            if kind == VISIBILITY:
                total += weight * alpha[index]
                continue
            # J_d: A^T A of this camera at this vertex (see fitness.information_terms).
            cx = r0x * ox + r0y * oy + r0z * oz
            cy = r1x * ox + r1y * oy + r1z * oz
            cz = r2x * ox + r2y * oy + r2z * oz
            a = cx / cz
            b = cy / cz
            s2 = (focal / cz) ** 2
            # Rows of A / s: u = r0 - a r2, v = r1 - b r2.
            ux, uy, uz = r0x - a * r2x, r0y - a * r2y, r0z - a * r2z
            vx, vy, vz = r1x - b * r2x, r1y - b * r2y, r1z - b * r2z
            xx = information[index, 0] + s2 * (ux * ux + vx * vx) + eps
            xy = information[index, 1] + s2 * (ux * uy + vx * vy)
            xz = information[index, 2] + s2 * (ux * uz + vx * vz)
            yy = information[index, 3] + s2 * (uy * uy + vy * vy) + eps
            yz = information[index, 4] + s2 * (uy * uz + vy * vz)
            zz = information[index, 5] + s2 * (uz * uz + vz * vz) + eps
            det = (xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz)
                   + xz * (xy * yz - yy * xz))
            total += weight * (math.log(max(det, 2.2250738585072014e-308)) - log_det[index])
    return total


def warm_up() -> None:
    """Compile (or load from the on-disk cache) once, outside any timed or threaded region."""
    points = np.array([[0.0, 0.0, 0.0]])
    index = np.zeros(1, dtype=np.int64)
    normals = np.array([[[0.0, 0.0, -1.0], [1.0, 0, -1], [0, 1.0, -1], [-1.0, 0, -1],
                         [0, -1.0, -1]]])
    sky_fitness_batch(points, index, index, index, index + 1, points.copy(), np.ones(1),
                      np.array([[0.0, 0.0, 10.0]]), normals, np.eye(3)[None], 1e-3,
                      np.full(1, 255, dtype=np.uint8), 1, 2, GEOMETRY, np.ones(1),
                      np.zeros((1, 6)), np.zeros(1), 100.0, 1.0, np.zeros(1))
