"""The sampled search's scoring from the depth table: J_v or J_d of candidate poses whose
visibility is estimated from the scene's :class:`~nbvplan.visibility.DepthTable`.

:func:`table_fitness_poses` drives the compiled kernels (:mod:`nbvplan.kernels`) over the
batch's threads and writes the table's codes: the bins a lookup needs but the table lacks are
asked for, cast, and the vertices that waited for them added, in one round per call (and asked
again when the round is interrupted). :func:`table_fitness` scores one camera. The weights they
sum with are the :class:`~nbvplan.fitness.CoverageState`'s, formed there only.
"""

from __future__ import annotations

import math

import numpy as np

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.fitness import FITNESS_KINDS, CoverageState
from nbvplan.visibility import (
    DEPTH_OF_CODE,
    MIN_DEPTH_M,
    NOT_CAST,
    REQUESTED,
    frustum_normals,
    run_threads,
)

Workspace = dict[int, tuple[np.ndarray, np.ndarray]]
"""Request buffers kept from call to call, one pair per chunk of a batch (fresh pages cost a
fault each)."""


def table_fitness(coverage: CoverageState, kind: str, camera: Camera, visibility, table,
                  state_index: np.ndarray | None = None) -> float:
    """J_v or J_d of a candidate with visibility estimated from the depth table.

    Parameters
    ----------
    coverage : the state of the placed views (its weights, discounts and information)
    kind : ``visibility`` or ``geometry``
    visibility : the :class:`~nbvplan.visibility.VertexVisibility` of the vertices to sum
        over: ``coverage``'s vertices in the same order, or a subset of them
    table : the scene's :class:`~nbvplan.visibility.DepthTable`, with rows for those
        vertices (the rays a lookup needs are cast on the way)
    state_index : (K,) int64, for a subset: the index into ``coverage`` of each of
        ``visibility``'s vertices in its cell order; None when ``visibility`` covers
        ``coverage``'s vertices one to one

    One compiled pass (:func:`nbvplan.kernels.table_fitness_batch`) does the frustum test,
    the bilinear lookup and the weighted sum; it equals
    :meth:`~nbvplan.fitness.CoverageState.fitness` with the weights of
    :meth:`VertexVisibility.estimated_visible`.
    """
    return float(table_fitness_poses(coverage, kind, camera.center_w[None],
                                     camera.rotation_cam_from_world[None], camera.intrinsics,
                                     visibility, table, state_index)[0])


def table_fitness_poses(coverage: CoverageState, kind: str, centres_w: np.ndarray,
                        rotations_cam_from_world: np.ndarray, intrinsics: Intrinsics,
                        visibility, table, state_index: np.ndarray | None = None,
                        n_threads: int = 1, table_rows: np.ndarray | None = None,
                        workspace: Workspace | None = None) -> np.ndarray:
    """:func:`table_fitness` of many poses in compiled calls (no Camera objects).

    Parameters
    ----------
    coverage, kind : as for :func:`table_fitness`
    centres_w : (P, 3) float64 camera centres, metres, world frame
    rotations_cam_from_world : (P, 3, 3) float64, as :func:`nbvplan.camera.
        rotation_cam_from_world` gives them
    intrinsics : shared by the poses
    visibility, table, state_index : as for :func:`table_fitness`
    n_threads : threads over the poses (the kernel releases the GIL)
    table_rows : (K,) int64, optional: ``table.rows(visibility.sorted_vertex_ids)``,
        for a caller that scores many batches
    workspace : optional, for a caller that scores many batches: the request buffers of
        earlier calls, reused and kept (a dict, empty at first)

    One round: every pose is scored from the bins already cast; the rays of the bins some
    pose needed but the table lacked are cast; the vertices that waited for them are
    added. The sum does not depend on the threads.

    Returns
    -------
    (P,) float64, equal to :func:`table_fitness` of each pose.
    """
    from nbvplan.kernels import (
        GEOMETRY,
        VISIBILITY,
        table_fitness_batch,
        table_fitness_pending,
    )

    if kind not in FITNESS_KINDS:
        raise InputError("", "fitness", f"must be one of {', '.join(FITNESS_KINDS)}, "
                         f"got {kind!r}")
    if state_index is None:
        state_index = visibility.sorted_subset_index
    if table_rows is None:
        table_rows = table.rows(visibility.sorted_vertex_ids)
    workspace = {} if workspace is None else workspace
    centres = np.ascontiguousarray(centres_w, dtype=np.float64)
    rotations = np.ascontiguousarray(rotations_cam_from_world, dtype=np.float64)
    normals = np.ascontiguousarray(frustum_normals(rotations, intrinsics))
    cells = visibility.cells
    code = VISIBILITY if kind == "visibility" else GEOMETRY
    out = np.zeros(len(centres))

    n_rows = len(table_rows)
    max_gsd = math.inf if visibility.max_gsd_m is None else float(visibility.max_gsd_m)
    arguments = (coverage.alpha, coverage.term_weight(kind), coverage.information,
                 coverage.log_det, intrinsics.focal_px, coverage.prior.eps)

    def score(item):
        index, part = item
        values = np.zeros(part.stop - part.start)
        # Room for every lookup: no request can be dropped, so every round sees the same
        # bins whatever the threads.
        requests, pending = _buffers(workspace, index, len(values) * n_rows)
        counts = np.zeros(2, dtype=np.int64)
        table_fitness_batch(visibility.sorted_points_w, state_index, table_rows,
                            cells.start, cells.stop, cells.centres, cells.radii,
                            centres[part], normals[part], rotations[part], MIN_DEPTH_M,
                            visibility.sorted_normals_w, max_gsd, table.codes,
                            DEPTH_OF_CODE, table.grid, code, *arguments,
                            values, requests, counts[0:1], pending, counts[1:2])
        return values, requests[:counts[0]], pending, counts[1:2]

    def finish(item) -> None:
        part, (values, _, pending, n_pending) = item
        table_fitness_pending(visibility.sorted_points_w, state_index, table_rows,
                              centres[part], rotations[part], table.codes, DEPTH_OF_CODE,
                              table.grid, code, *arguments, pending, n_pending, values)
        out[part] = values

    cuts = np.linspace(0, len(centres), min(n_threads, len(centres)) + 1).astype(int)
    parts = [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]
    results = _score_and_cast(table, parts, score, n_threads)
    run_threads(list(zip(parts, results, strict=True)), finish, n_threads)
    return out + coverage.baseline(kind)


def _buffers(workspace: Workspace, index: int, capacity: int) -> tuple[np.ndarray, np.ndarray]:
    """Chunk ``index``'s request and pending buffers, (capacity, 2) int64 at least: those of
    ``workspace`` where large enough, else new ones, kept there."""
    requests, pending = workspace.get(index, (None, None))
    if requests is None or len(requests) < capacity:
        requests = np.empty((capacity, 2), dtype=np.int64)
        pending = np.empty((capacity, 2), dtype=np.int64)
        workspace[index] = (requests, pending)
    return requests, pending


def _score_and_cast(table, parts: list[slice], score, n_threads: int) -> list:
    """Score each chunk of poses (``score`` of ``(index, part)``) on the threads, then cast
    the bins they asked for; the chunks' results, in order."""
    try:
        results = run_threads(list(enumerate(parts)), score, n_threads)
        requests = np.concatenate([r for _, r, _, _ in results])
        table.cast_requests(requests[:, 0], requests[:, 1], n_threads)
    except BaseException:
        # Interrupted between asking and casting: the bins asked for are asked again.
        table.codes[table.codes == REQUESTED] = NOT_CAST
        raise
    return results


__all__ = ["Workspace", "table_fitness", "table_fitness_poses"]
