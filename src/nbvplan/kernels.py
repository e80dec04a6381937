"""Fused per-vertex kernels (Numba) for scoring candidate cameras from the depth table, and
the marching kernel of the porous canopy (:func:`canopy_optical_depth`, for
:mod:`nbvplan.porous_canopy`).

Measured reason (benchmarks/plan_speed.py): scoring a candidate from a direction table in numpy
costs ~6 ms for 26k vertices in view, almost all of it memory traffic between a dozen array
passes; one compiled pass over the vertices does the frustum test, the bilinear table lookup
and the J_v or J_d sum at once, in a fraction of that, and releases the GIL so candidates
score in parallel on threads.

The depth table is filled lazily: where a lookup meets a bin whose ray is not cast yet, the
kernel marks it requested, lists it, and lists the vertex as pending for that candidate; the
caller casts the listed rays and adds the pending vertices (:func:`table_fitness_pending`,
:func:`nbvplan.table_scoring.table_fitness_poses`). A round sees only the bins cast
before it, so a candidate's sum does not depend on the order in which candidates or threads
asked for them.

The maths is that of :mod:`nbvplan.visibility` (frustum planes, octahedral bins) and
:mod:`nbvplan.fitness` (alpha, packed information matrices, closed-form log det); the tests
check the kernel against those numpy versions. Compiled once, cached on disk (``cache=True``),
so a second process loads the machine code instead of compiling it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

VISIBILITY = 0
GEOMETRY = 1

_NOT_CAST = 0
_REQUESTED = 1


@njit(cache=True, nogil=True, fastmath=False)
def table_fitness_batch(points, subset_index, table_rows, cell_start, cell_stop, cell_centres,
                        cell_radii, centres, normals, rotations, min_depth, surface_normals,
                        max_gsd, codes, depth_of_code, grid, kind, alpha, weight, information,
                        log_det, focal, eps, out, requests, n_requests, pending,
                        n_pending):  # pragma: no cover
    """Estimated J_v or J_d gain of P candidate cameras from the depth table, into ``out`` (P,).

    Parameters
    ----------
    points : (K, 3) float64 vertex positions in cell order, metres
    subset_index : (K,) int64 cell-ordered row -> index into the fitness state
    table_rows : (K,) int64 cell-ordered row -> row of the depth table
    cell_start, cell_stop : (C,) int64 rows of each cell; cell_centres : (C, 3), cell_radii : (C,)
        bounding spheres of the cells (see visibility._CellIndex)
    centres : (P, 3) camera centres; normals : (P, 5, 3) inward frustum normals (row 0 forward);
    rotations : (P, 3, 3) R_cam_from_world
    min_depth : near-plane distance along the forward axis, metres
    surface_normals : (K, 3) float64 unit vertex normals in cell order, world frame (zero where
        ill-defined); read only when ``max_gsd`` is finite
    max_gsd : the resolution rule, metres: a vertex whose ground sample distance
        (:func:`_footprint`) exceeds it is not seen and its bin never requested; ``inf`` = off
    codes : (G * G, R) uint8 depth table, bin-major (bin (i, j) is row i * G + j); codes 0
        (not cast) and 1 (requested) have no distance yet; written: 0 -> 1 for the bins this
        call requests
    depth_of_code : (256,) float64 metres each code stands for (visibility.DEPTH_OF_CODE)
    grid : G
    kind : VISIBILITY or GEOMETRY
    alpha : (S,) J_v discounts (alpha(m_i), or (1 - p)^m_i); weight : (S,) what multiplies
        each vertex's J_v or J_d term (CoverageState forms both: ones without a prior, w_i,
        or for J_d w_i (1 - p)^m_i); information : (S, 6) packed I_i;
        log_det : (S,) log det(I_i + eps)
    focal : focal length in pixels; eps : J_d prior
    out : (P,) float64, written: the J_v sum or the J_d gain over the placed views, of the
        vertices whose bins are cast
    requests : (Q, 2) int64, written: (table row, bin) of the bins this call requests; room for
        every lookup (P * K rows)
    n_requests : (1,) int64, written: how many rows of ``requests`` were filled
    pending : (Q, 2) int64, written: (candidate, cell-ordered row) of each vertex whose bin is
        not cast yet, in order; :func:`table_fitness_pending` adds them once cast
    n_pending : (1,) int64, written: how many rows of ``pending`` were filled

    Cells whose bounding sphere lies outside a frustum plane are skipped whole and cells wholly
    inside skip the per-vertex test, as :meth:`visibility.VertexVisibility.in_frustum` does.
    A candidate's total is its cast vertices in cell order, then its pending ones in cell
    order: the same sum whatever the threads, since a round sees the bins cast before it.
    """
    n_requests[0] = 0
    n_pending[0] = 0
    for p in range(centres.shape[0]):
        out[p] = _one_camera(p, points, subset_index, table_rows, cell_start, cell_stop,
                             cell_centres, cell_radii, centres[p], normals[p], rotations[p],
                             min_depth, surface_normals, max_gsd, codes, depth_of_code, grid,
                             kind, alpha, weight, information, log_det, focal, eps, requests,
                             n_requests, pending, n_pending)


@njit(cache=True, nogil=True, fastmath=False)
def table_fitness_pending(points, subset_index, table_rows, centres, rotations, codes,
                          depth_of_code, grid, kind, alpha, weight, information, log_det,
                          focal, eps, pending, n_pending, out):  # pragma: no cover
    """Add the pending vertices of :func:`table_fitness_batch` to ``out``, their bins now cast
    (arguments as there)."""
    for q in range(n_pending[0]):
        p = pending[q, 0]
        row = pending[q, 1]
        ox = points[row, 0] - centres[p, 0]
        oy = points[row, 1] - centres[p, 1]
        oz = points[row, 2] - centres[p, 2]
        code = codes[_bin(ox, oy, oz, grid), table_rows[row]]
        if ox * ox + oy * oy + oz * oz < depth_of_code[code] ** 2:
            out[p] += _gain(kind, subset_index[row], ox, oy, oz, rotations[p], alpha,
                            weight, information, log_det, focal, eps)


@njit(cache=True, nogil=True, fastmath=False, inline="always")
def _bin(ox, oy, oz, g):  # pragma: no cover
    """Bin ``i * G + j`` of the direction from a vertex to a camera at offset ``o`` = vertex -
    camera (full-sphere octahedral map, as visibility.octahedral_bins)."""
    l1 = abs(ox) + abs(oy) + abs(oz)
    px = -ox / l1
    py = -oy / l1
    if oz > 0.0:  # the camera is below the vertex: fold the lower hemisphere out
        qx = (1.0 - abs(py)) * (1.0 if px >= 0.0 else -1.0)
        qy = (1.0 - abs(px)) * (1.0 if py >= 0.0 else -1.0)
        px = qx
        py = qy
    i = min(int((px + 1.0) * (0.5 * g)), g - 1)
    j = min(int((py + 1.0) * (0.5 * g)), g - 1)
    return i * g + j


@njit(cache=True, nogil=True, fastmath=False, inline="always")
def _gain(kind, index, ox, oy, oz, rotation, alpha, weight, information, log_det, focal,
          eps):  # pragma: no cover
    """J_v weight or J_d log-det gain of one visible vertex (see fitness.information_terms),
    times its prior weight."""
    if kind == VISIBILITY:
        return weight[index] * alpha[index]
    r0x, r0y, r0z = rotation[0, 0], rotation[0, 1], rotation[0, 2]
    r1x, r1y, r1z = rotation[1, 0], rotation[1, 1], rotation[1, 2]
    r2x, r2y, r2z = rotation[2, 0], rotation[2, 1], rotation[2, 2]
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
    det = xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz) + xz * (xy * yz - yy * xz)
    return weight[index] * (math.log(max(det, 2.2250738585072014e-308)) - log_det[index])


@njit(cache=True, nogil=True, fastmath=False, inline="always")
def _footprint(ox, oy, oz, rotation, nwx, nwy, nwz, focal):  # pragma: no cover
    """Ground sample distance in metres of a vertex at offset ``o`` (vertex - camera) with
    world-frame unit normal ``nw`` (zero: ill-defined, facing the camera): the arithmetic of
    camera.pixel_footprint_m for one vertex."""
    cx = rotation[0, 0] * ox + rotation[0, 1] * oy + rotation[0, 2] * oz
    cy = rotation[1, 0] * ox + rotation[1, 1] * oy + rotation[1, 2] * oz
    cz = rotation[2, 0] * ox + rotation[2, 1] * oy + rotation[2, 2] * oz
    if nwx == 0.0 and nwy == 0.0 and nwz == 0.0:
        return cz / focal
    a = cx / cz
    b = cy / cz
    nx = rotation[0, 0] * nwx + rotation[0, 1] * nwy + rotation[0, 2] * nwz
    ny = rotation[1, 0] * nwx + rotation[1, 1] * nwy + rotation[1, 2] * nwz
    nz = rotation[2, 0] * nwx + rotation[2, 1] * nwy + rotation[2, 2] * nwz
    det = (a * nx + b * ny + nz) ** 2
    if not det > 0.0:
        return math.inf
    if abs(nx) <= abs(ny) and abs(nx) <= abs(nz):
        t1x, t1y, t1z = 0.0, nz, -ny
    elif abs(ny) <= abs(nz):
        t1x, t1y, t1z = -nz, 0.0, nx
    else:
        t1x, t1y, t1z = ny, -nx, 0.0
    length = math.sqrt(t1x ** 2 + t1y ** 2 + t1z ** 2)
    t1x, t1y, t1z = t1x / length, t1y / length, t1z / length
    t2x = ny * t1z - nz * t1y
    t2y = nz * t1x - nx * t1z
    t2z = nx * t1y - ny * t1x
    u1 = t1x - a * t1z
    v1 = t1y - b * t1z
    u2 = t2x - a * t2z
    v2 = t2y - b * t2z
    p = u1 * u1 + v1 * v1
    s = u2 * u2 + v2 * v2
    r = u1 * u2 + v1 * v2
    largest = 0.5 * (p + s + math.sqrt((p - s) ** 2 + 4.0 * r * r))
    return cz / (focal * math.sqrt(det / largest))


@njit(cache=True, nogil=True, fastmath=False)
def _one_camera(p, points, subset_index, table_rows, cell_start, cell_stop, cell_centres,
                cell_radii, centre, normals, rotation, min_depth, surface_normals, max_gsd,
                codes, depth_of_code, grid, kind, alpha, weight, information, log_det, focal,
                eps, requests, n_requests, pending, n_pending):  # pragma: no cover
    lengths = np.empty(5)
    for j in range(5):
        lengths[j] = math.sqrt(normals[j, 0] ** 2 + normals[j, 1] ** 2 + normals[j, 2] ** 2)
    total = 0.0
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
            if max_gsd < math.inf and not _footprint(
                    ox, oy, oz, rotation, surface_normals[row, 0], surface_normals[row, 1],
                    surface_normals[row, 2], focal) <= max_gsd:
                continue
            table_row = table_rows[row]
            k = _bin(ox, oy, oz, grid)
            code = codes[k, table_row]
            if code <= _REQUESTED:
                if code == _NOT_CAST:
                    codes[k, table_row] = _REQUESTED
                    requests[n_requests[0], 0] = table_row
                    requests[n_requests[0], 1] = k
                    n_requests[0] += 1
                pending[n_pending[0], 0] = p
                pending[n_pending[0], 1] = row
                n_pending[0] += 1
                continue
            if ox * ox + oy * oy + oz * oz < depth_of_code[code] ** 2:
                total += _gain(kind, subset_index[row], ox, oy, oz, rotation, alpha, weight,
                               information, log_det, focal, eps)
    return total


@njit(cache=True, nogil=True, fastmath=False)
def canopy_optical_depth(origins, targets, origin_x, origin_y, cell, base, top, extinction,
                         ground, step, ground_tolerance, end_skip):  # pragma: no cover
    """Optical depth of a 2.5D porous canopy along N segments, into an (N,) float64 array.

    Parameters
    ----------
    origins, targets : (N, 3) float64 segment ends (camera, then the point looked at), metres
    origin_x, origin_y : position of grid sample (0, 0), metres; cell : sample spacing, metres
    base, top : (ny, nx) float64 the canopy's volume in each cell, from ``base`` up to ``top``
        (metres; base >= top where there is none)
    extinction : (ny, nx) float64 extinction coefficient k inside the volume, 1 / metres
    ground : (ny, nx) float64 ground heights, NaN unknown: a sample more than
        ``ground_tolerance`` below it, farther than ``end_skip`` from the target, is in the
        ground, and the segment blocked (optical depth inf)
    step : marching step along the segment, metres

    The segment is sampled at the midpoints of ceil(length / step) equal pieces; each sample
    looks up its nearest grid cell (outside the grid: nothing there) and adds k * piece where
    it lies inside the volume. Beer-Lambert then gives the transmission exp(-depth).
    """
    n = origins.shape[0]
    ny, nx = top.shape
    out = np.zeros(n)
    for r in range(n):
        dx = targets[r, 0] - origins[r, 0]
        dy = targets[r, 1] - origins[r, 1]
        dz = targets[r, 2] - origins[r, 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        pieces = max(1, int(math.ceil(length / step)))
        piece = length / pieces
        depth = 0.0
        for k in range(pieces):
            s = (k + 0.5) / pieces
            x = origins[r, 0] + s * dx
            y = origins[r, 1] + s * dy
            z = origins[r, 2] + s * dz
            i = int(math.floor((x - origin_x) / cell + 0.5))
            j = int(math.floor((y - origin_y) / cell + 0.5))
            if i < 0 or j < 0 or i >= nx or j >= ny:
                continue
            if (1.0 - s) * length > end_skip and z < ground[j, i] - ground_tolerance:
                depth = math.inf
                break
            if base[j, i] < z < top[j, i]:
                depth += extinction[j, i] * piece
        out[r] = depth
    return out


def warm_up() -> None:
    """Compile (or load from the on-disk cache) once, outside any timed or threaded region."""
    points = np.array([[0.0, 0.0, 0.0]])
    index = np.zeros(1, dtype=np.int64)
    normals = np.array([[[0.0, 0.0, -1.0], [1.0, 0, -1], [0, 1.0, -1], [-1.0, 0, -1],
                         [0, -1.0, -1]]])
    centres, rotations = np.array([[0.0, 0.0, 10.0]]), np.eye(3)[None]
    codes, depth_of_code = np.zeros((4, 1), dtype=np.uint8), np.full(256, np.inf)
    pairs, count = np.zeros((1, 2), dtype=np.int64), np.zeros(1, dtype=np.int64)
    for kind in (VISIBILITY, GEOMETRY):
        out = np.zeros(1)
        table_fitness_batch(points, index, index, index, index + 1, points.copy(), np.ones(1),
                            centres, normals, rotations, 1e-3, np.zeros((0, 3)), np.inf,
                            codes, depth_of_code, 2, kind,
                            np.ones(1), np.ones(1), np.zeros((1, 6)), np.zeros(1), 100.0, 1.0,
                            out,
                            pairs.copy(), count.copy(), pairs, count)
        table_fitness_pending(points, index, index, centres, rotations, codes, depth_of_code,
                              2, kind, np.ones(1), np.ones(1), np.zeros((1, 6)), np.zeros(1),
                              100.0, 1.0, pairs, count, out)
