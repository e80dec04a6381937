"""Coverage: per mesh vertex, how many cameras see it, what each new view adds, and its colours.

One place for what the ``coverage`` command, the selection's before/after files and the HTML
report all count. Pure core: arrays in, arrays out. Visibility is the exact per-vertex test of
:class:`~nbvplan.visibility.VertexVisibility` (frustum, then an occlusion ray per vertex).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from nbvplan.camera import Camera
from nbvplan.checks import check_number
from nbvplan.errors import InputError
from nbvplan.scene import DEFAULT_SEGMENT_EPSILON, Scene
from nbvplan.visibility import VertexVisibility

VISIBILITY_BATCH = 8
"""Cameras whose visible-vertex lists are held in memory at once while counting."""

_JET_ANCHORS = (
    ((0.0, 0.0), (0.35, 0.0), (0.66, 1.0), (0.89, 1.0), (1.0, 0.5)),
    ((0.0, 0.0), (0.125, 0.0), (0.375, 1.0), (0.64, 1.0), (0.91, 0.0), (1.0, 0.0)),
    ((0.0, 0.5), (0.11, 1.0), (0.34, 1.0), (0.65, 0.0), (1.0, 0.0)),
)
"""matplotlib's "jet" colormap as piecewise-linear anchors (position, value) per channel, so
that colouring needs no matplotlib import."""


def view_counts(scene: Scene, cameras: Sequence[Camera],
                segment_epsilon: float = DEFAULT_SEGMENT_EPSILON,
                n_threads: int | None = None, max_gsd_m: float | None = None) -> np.ndarray:
    """(N,) int64: for every mesh vertex, how many of ``cameras`` see it (with ``max_gsd_m``,
    at a ground sample distance of at most that many metres: the planner's resolution rule)."""
    return VertexVisibility(scene, None, segment_epsilon, n_threads,
                            max_gsd_m).view_counts(cameras)


def coverage_shares(counts: np.ndarray) -> dict[str, float]:
    """Share of vertices seen by 0, 1, 2 and >= 3 cameras."""
    counts = np.asarray(counts)
    n = max(len(counts), 1)
    return {"0": float(np.sum(counts == 0)) / n, "1": float(np.sum(counts == 1)) / n,
            "2": float(np.sum(counts == 2)) / n, ">=3": float(np.sum(counts >= 3)) / n}


@dataclass(frozen=True)
class SequenceCoverage:
    """Coverage of views added one after another to cameras already placed."""

    counts: np.ndarray
    """(N,) int64: per vertex, how many of the placed cameras and the views see it."""
    newly_seen: tuple[int, ...]
    """Per view, in order: vertices it sees that no camera before it saw."""


def sequence_coverage(visibility: VertexVisibility, placed_counts: np.ndarray,
                      views: Sequence[Camera], on_batch=None) -> SequenceCoverage:
    """Add ``views`` in order to the per-vertex ``placed_counts`` ((N,) int of the vertices of
    ``visibility``), counting what each newly sees; ``on_batch(n)`` after every ``n`` views."""
    counts = np.array(placed_counts, dtype=np.int64, copy=True)
    seen = counts > 0
    newly_seen = []
    for start in range(0, len(views), VISIBILITY_BATCH):
        batch = list(views[start:start + VISIBILITY_BATCH])
        for visible in visibility.visible_batch(batch):
            newly_seen.append(int(np.count_nonzero(~seen[visible])))
            seen[visible] = True
            counts[visible] += 1
        if on_batch is not None:
            on_batch(len(batch))
    return SequenceCoverage(counts, tuple(newly_seen))


def coverage_colors(counts, max_count: int | None = None) -> np.ndarray:
    """Colour vertices by how many cameras see them: dark blue for none, dark red for many.

    The colormap is matplotlib's "jet" (computed here, no matplotlib import) over the scale
    ``0 .. max(max(counts), 1)``: 0 is dark blue, the largest count dark red, and an all-zero
    input stays dark blue rather than dividing by zero. Pass ``max_count`` to share one scale
    between several meshes; counts above it are drawn as it.

    Parameters
    ----------
    counts : (N,) int or float, >= 0, cameras seeing each vertex
    max_count : the count drawn dark red (>= 1); default the largest count

    Returns
    -------
    (N, 4) uint8 RGBA, alpha 255.
    """
    try:
        values = np.asarray(counts, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("", "counts", "must be numbers") from None
    if values.ndim != 1:
        raise InputError("", "counts", f"expected shape (N,), got {values.shape}")
    if not np.isfinite(values).all() or (values.size and values.min() < 0):
        raise InputError("", "counts", "must be finite and >= 0")
    if max_count is None:
        scale = max(float(values.max()) if values.size else 0.0, 1.0)
    else:
        scale = check_number("max_count", max_count, 1.0)
    position = np.clip(values / scale, 0.0, 1.0)
    rgba = np.full((len(values), 4), 255, dtype=np.uint8)
    for channel, anchors in enumerate(_JET_ANCHORS):
        xs, ys = zip(*anchors, strict=True)
        rgba[:, channel] = np.round(np.interp(position, xs, ys) * 255.0).astype(np.uint8)
    return rgba
