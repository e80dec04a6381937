"""Figures of plans and studies, written atomically as PNG (matplotlib imported lazily)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from nbvplan.io.atomic import atomic_output


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | Path) -> None:
    plt = _pyplot()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight", format="png")
    plt.close(fig)


def representative_steps(n_views: int) -> list[int]:
    """The first, middle and last view steps (1-based, distinct): 1, 11 and 20 of 20 views,
    as the paper plots them."""
    return sorted({1, n_views // 2 + 1, n_views} - {0})


def convergence_figure(histories: Mapping[int, np.ndarray], path: str | Path,
                       title: str = "Evolutionary search convergence") -> None:
    """Max and mean population fitness per generation, one panel per planned view.

    Parameters
    ----------
    histories : {step: (G, 2) array of (max, mean) per generation}; several runs may be
        averaged by the caller before passing them
    """
    plt = _pyplot()
    steps = sorted(histories)
    fig, axes = plt.subplots(1, len(steps), figsize=(4.2 * len(steps), 3.4), squeeze=False)
    for ax, step in zip(axes[0], steps, strict=True):
        values = np.asarray(histories[step], dtype=float)
        generations = np.arange(len(values))
        ax.plot(generations, values[:, 0], color="tab:blue", label="max")
        ax.plot(generations, values[:, 1], color="tab:red", label="mean")
        ax.set_title(f"view {step}")
        ax.set_xlabel("generation")
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("fitness")
    axes[0][0].legend(loc="lower right")
    fig.suptitle(title)
    _save(fig, path)


def alpha_figure(alpha_of_m, path: str | Path, max_views: int = 10) -> None:
    """The J_v weight alpha as a function of how many cameras already see a vertex."""
    plt = _pyplot()
    m = np.linspace(0, max_views, 400)
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    ax.plot(m, alpha_of_m(m), color="tab:blue")
    integers = np.arange(max_views + 1)
    ax.plot(integers, alpha_of_m(integers), "o", color="tab:blue", ms=4)
    ax.set_xlabel("cameras that already see the vertex, $m_i$")
    ax.set_ylabel(r"weight $\alpha_i$")
    ax.set_title(r"$\alpha_i = (1 - \tanh(m_i - 3)) / 2$")
    ax.grid(alpha=0.3)
    _save(fig, path)


def curves_figure(views: Sequence[int], curves: Mapping[str, np.ndarray], path: str | Path,
                  ylabel: str, title: str, total: float | None = None,
                  variant_suffix: str = " on reconstruction") -> None:
    """A mean line with a min-max band per method, against the number of added views.

    Parameters
    ----------
    views : (V,) added-view counts (0 = initial cameras only)
    curves : {method: (R, V) array, one row per run}
    total : draws a dashed line at this value (e.g. the number of targets)
    variant_suffix : a method named ``<base><suffix>`` is drawn dashed in ``<base>``'s colour
        (the same method planned on another model), without a band
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    colours: dict[str, str] = {}
    for method, runs in curves.items():
        runs = np.asarray(runs, dtype=float)
        base = method.removesuffix(variant_suffix)
        if base != method and base in colours:
            ax.plot(views, runs.mean(axis=0), label=method, lw=2, ls="--",
                    color=colours[base])
            continue
        line, = ax.plot(views, runs.mean(axis=0), label=method, lw=2)
        colours[method] = line.get_color()
        ax.fill_between(views, runs.min(axis=0), runs.max(axis=0), color=line.get_color(),
                        alpha=0.15)
    if total is not None:
        ax.axhline(total, color="grey", ls="--", lw=1)
    ax.set_xlabel("planned views added to the initial cameras")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    _save(fig, path)


def cameras_figure(points_w: np.ndarray, point_colors: np.ndarray,
                   camera_groups: Mapping[str, tuple[np.ndarray, np.ndarray, str]],
                   path: str | Path, title: str = "") -> None:
    """3D view of mesh vertices with cameras as arrows (initial blue, planned green ...).

    Parameters
    ----------
    points_w : (N, 3) vertices to scatter (decimate before calling for big meshes)
    point_colors : (N, 3) or (N, 4) floats in [0, 1]
    camera_groups : {label: ((C, 3) centres, (C, 3) unit viewing directions, colour)}
    """
    plt = _pyplot()
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(points_w[:, 0], points_w[:, 1], points_w[:, 2], c=point_colors, s=0.6,
               depthshade=False, linewidths=0)
    for label, (centres, directions, color) in camera_groups.items():
        if len(centres) == 0:
            continue
        ax.scatter(centres[:, 0], centres[:, 1], centres[:, 2], color=color, s=14, label=label)
        ax.quiver(centres[:, 0], centres[:, 1], centres[:, 2], directions[:, 0],
                  directions[:, 1], directions[:, 2], length=4.0, color=color, linewidth=1.0)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)")
    lower = np.min([points_w.min(axis=0)] + [g[0].min(axis=0) for g in camera_groups.values()
                                              if len(g[0])], axis=0)
    upper = np.max([points_w.max(axis=0)] + [g[0].max(axis=0) for g in camera_groups.values()
                                              if len(g[0])], axis=0)
    ax.set_box_aspect(np.maximum(upper - lower, 1e-3))
    ax.legend(loc="upper left")
    if title:
        ax.set_title(title)
    _save(fig, path)


def coverage_figure(vertices_m: np.ndarray, faces: np.ndarray,
                    counts: Mapping[str, np.ndarray], path: str | Path) -> None:
    """Top-down pictures of the mesh coloured by camera count, side by side, on one scale
    (blue few, red many), as the paper's coverage figure shows them.

    Parameters
    ----------
    vertices_m : (N, 3) float, metres, mesh frame; faces : (F, 3) int
    counts : title -> (N,) cameras seeing each vertex (e.g. "initial", "initial + selected")

    Faces are drawn from the lowest up, so the picture shows what a camera straight above
    would: the canopy over the ground beneath it.
    """
    plt = _pyplot()
    from matplotlib.collections import PolyCollection

    vertices_m = np.asarray(vertices_m, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    order = np.argsort(vertices_m[faces, 2].mean(axis=1), kind="stable")
    polygons = vertices_m[faces[order]][:, :, :2]
    top = max(max(float(np.max(c)) for c in counts.values()), 1.0)
    fig, axes = plt.subplots(1, len(counts), figsize=(5.2 * len(counts), 5.0), squeeze=False)
    for ax, (title, per_vertex) in zip(axes[0], counts.items(), strict=True):
        face_counts = np.asarray(per_vertex, dtype=np.float64)[faces[order]].mean(axis=1)
        collection = PolyCollection(polygons, array=face_counts, cmap="jet",
                                    edgecolors="none", antialiased=False)
        collection.set_clim(0.0, top)
        ax.add_collection(collection)
        ax.autoscale_view()
        ax.set_aspect("equal")
        seen = float(np.mean(np.asarray(per_vertex) > 0))
        ax.set_title(f"{title}: {100 * seen:.1f} % of vertices seen")
        ax.set_xlabel("x (m, east)")
        ax.set_ylabel("y (m, north)")
    fig.colorbar(collection, ax=list(axes[0]), label="cameras seeing the surface", shrink=0.8)
    _save(fig, path)


def ground_coverage_figure(layers: Mapping[str, np.ndarray],
                           extent_m: tuple[float, float, float, float],
                           path: str | Path, segments: Sequence[tuple[str, object]] = (),
                           crs: str = "", title: str = "Ground coverage",
                           max_count: int = 6) -> None:
    """Top-down maps of per-cell camera counts, one panel per layer, with segment outlines.

    Parameters
    ----------
    layers : {label: (ny, nx) int counts, row 0 the southern row, < 0 where there is no ground}
    extent_m : (west, east, south, north) of the grid, map coordinates in metres
    segments : (name, shapely Polygon or MultiPolygon in the same coordinates) to outline
    crs : the map CRS, named on the axes
    max_count : counts from this up share the last colour
    """
    plt = _pyplot()
    from matplotlib.colors import BoundaryNorm, ListedColormap

    colours = ["#7f0000", "#f46d43", "#fdae61", "#fee08b", "#a6d96a", "#1a9850", "#006837"]
    colours = (colours + [colours[-1]] * max_count)[:max_count + 1]
    cmap = ListedColormap(colours[:max_count + 1])
    cmap.set_bad("#d9d9d9")
    norm = BoundaryNorm(np.arange(-0.5, max_count + 1.5), cmap.N)
    west, east, south, north = extent_m
    width = max(east - west, 1e-9)
    aspect = (north - south) / width
    fig, axes = plt.subplots(1, len(layers), figsize=(5.2 * len(layers), 4.6 * min(
        max(aspect, 0.4), 2.0) + 0.8), squeeze=False)
    image = None
    for ax, (label, counts) in zip(axes[0], layers.items(), strict=True):
        values = np.asarray(counts, dtype=np.float64)
        shown = np.ma.masked_less(np.minimum(values, max_count), 0)
        image = ax.imshow(shown, origin="lower", extent=(west, east, south, north),
                          cmap=cmap, norm=norm, interpolation="nearest")
        ground = values >= 0
        unseen = 100.0 * float(np.mean(values[ground] == 0)) if ground.any() else 0.0
        ax.set_title(f"{label}: {unseen:.1f} % of the ground unseen")
        for name, polygon in segments:
            for part in getattr(polygon, "geoms", [polygon]):
                x, y = part.exterior.xy
                ax.plot(x, y, color="black", lw=1.2)
            point = polygon.representative_point()
            ax.annotate(name, (point.x, point.y), ha="center", va="center", fontsize=8,
                        bbox={"boxstyle": "round", "fc": "white", "alpha": 0.7, "lw": 0})
        ax.set_xlim(west, east)
        ax.set_ylim(south, north)
        ax.set_xlabel(f"easting (m){', ' + crs if crs else ''}")
        if ax is axes[0][0]:
            ax.set_ylabel("northing (m)")
        ax.ticklabel_format(useOffset=False, style="plain")
        ax.tick_params(labelsize=7)
    fig.subplots_adjust(wspace=0.25)
    bar = fig.colorbar(image, ax=axes[0].tolist(), ticks=np.arange(max_count + 1),
                       fraction=0.03, pad=0.02)
    bar.ax.set_yticklabels([str(k) for k in range(max_count)] + [f">= {max_count}"])
    bar.set_label("cameras seeing the ground (grey: no ground)")
    fig.suptitle(title)
    _save(fig, path)
