"""The study's figures, as in the paper, plus the renders that show what planning reveals."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from nbvplan.fitness import VisibilityWeights
from nbvplan.report.figures import (
    _pyplot,
    _save,
    alpha_figure,
    cameras_figure,
    convergence_figure,
    curves_figure,
    representative_steps,
)
from nbvplan.sim.forest import Forest
from nbvplan.sim.render import LABEL_RGB, render
from nbvplan.sim.study import (
    PLANNED_METHODS,
    ROBUST_SUFFIX,
    RunResult,
    StudyConfig,
    headline_extent_px,
    method_of,
)


def write_study_figures(out_dir: Path, config: StudyConfig, results: Sequence[RunResult],
                        example_forest: Forest | None = None) -> list[Path]:
    """Write every study figure into ``out_dir``; returns the paths written.

    ``example_forest`` is the forest of ``results[0]`` (regenerate it with
    :func:`nbvplan.sim.study.make_forest`); without it the scene figures are skipped.
    """
    written: list[Path] = []
    views = np.arange(config.views + 1)
    n_targets = results[0].n_targets
    methods = list(results[0].methods)
    pixels = {m: np.array([r.methods[m].target_pixels for r in results]) for m in methods}
    # targets_seen.png counts at the summary's headline criterion (4 px by default), as the
    # study reads; targets_seen_1px.png keeps the paper's one pixel where that differs.
    extent = headline_extent_px(config)
    figures = {extent: "targets_seen.png"} | ({} if extent == 1 else {1: "targets_seen_1px.png"})
    for criterion, name in figures.items():
        seen = {m: np.array([r.methods[m].detected(criterion) for r in results])
                for m in methods}
        verb, rule = (("seen", "by at least one camera") if criterion == 1 else
                      ("detected", f"with {criterion} px along their longest visible extent"))
        path = out_dir / name
        curves_figure(views, seen, path, f"targets {verb} {rule}",
                      f"Hidden targets {verb} ({len(results)} forests, mean and min-max)",
                      total=n_targets)
        written.append(path)
    path = out_dir / "target_pixels.png"
    curves_figure(views, pixels, path, "target pixels (sum over cameras and targets)",
                  f"Target pixels ({len(results)} forests, mean and min-max)")
    written.append(path)
    for method in methods:
        if method_of(method)[0].removesuffix(ROBUST_SUFFIX) not in PLANNED_METHODS:
            continue
        steps = representative_steps(config.views)
        histories = {s: np.mean([np.asarray(r.methods[method].histories[s - 1])
                                 for r in results], axis=0) for s in steps}
        path = out_dir / f"convergence_{method.replace(' ', '_')}.png"
        convergence_figure(histories, path,
                           title=f"EA convergence, {method} fitness "
                                 f"(mean over {len(results)} runs)")
        written.append(path)
    path = out_dir / "alpha.png"
    alpha_figure(VisibilityWeights().alpha, path)
    written.append(path)
    if example_forest is not None:
        written += _scene_figures(out_dir, results[0], example_forest)
    return written


def _scene_figures(out_dir: Path, result: RunResult, forest: Forest) -> list[Path]:
    written = []
    planned = next((m for m in ("visibility", "ground-visibility", "geometry")
                    if m in result.methods), None)
    labels = forest.scene.vertex_labels()
    rng = np.random.default_rng(0)  # decimation for the scatter only
    keep = rng.choice(forest.scene.n_vertices, size=min(30000, forest.scene.n_vertices),
                      replace=False)
    colours = LABEL_RGB[labels[keep]] / 255.0
    groups = {"initial (nadir)": _arrows(result.initial, "tab:blue")}
    if planned is not None:
        groups[f"planned ({planned})"] = _arrows(result.methods[planned].cameras, "tab:green")
    path = out_dir / "example_scene.png"
    target_points = np.concatenate([t.vertices_m for t in forest.targets])
    points = np.concatenate([forest.scene.vertices_m[keep], target_points])
    point_colours = np.concatenate([colours, np.tile([[0.9, 0.1, 0.1]], (len(target_points), 1))])
    cameras_figure(points, point_colours, groups, path,
                   title="Forest with hidden targets (red): initial cameras blue, planned green")
    written.append(path)
    if planned is not None:
        revealed = _revealed_target_figure(out_dir / "revealed_target.png", result, forest,
                                           planned)
        if revealed is not None:
            written.append(revealed)
    return written


def _arrows(cameras, colour):
    centres = np.array([c.position_m for c in cameras]).reshape(-1, 3)
    directions = np.array([c.forward_w for c in cameras]).reshape(-1, 3)
    return centres, directions, colour


def _revealed_target_figure(path: Path, result: RunResult, forest: Forest,
                            method: str) -> Path | None:
    """A target no nadir camera sees, next to the planned view that shows it best."""
    initial = np.asarray(result.initial_pixels)
    added = np.asarray(result.methods[method].pixels_per_camera)
    hidden = np.flatnonzero(initial.sum(axis=0) == 0)
    if len(hidden) == 0 or added.size == 0 or added[:, hidden].max() == 0:
        return None
    view_index, column = np.unravel_index(np.argmax(added[:, hidden]), added[:, hidden].shape)
    target = int(hidden[column])
    planned_camera = result.methods[method].cameras[view_index]
    # The nadir camera closest above the target, for comparison.
    centre = forest.targets[target].vertices_m.mean(axis=0)
    nadir_camera = min(result.initial,
                       key=lambda c: float(np.linalg.norm(np.subtract(c.position_m[:2],
                                                                      centre[:2]))))
    # Only this target in the scene, as detection counts it (another could hide it otherwise).
    scene, ids = forest.scene_with_target(target)
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    renders = {}
    for ax, camera, title in ((axes[0], nadir_camera, f"nearest nadir view {nadir_camera.name}"),
                              (axes[1], planned_camera,
                               f"planned view {planned_camera.name} ({method})")):
        image = render(scene, camera, ids)
        renders[camera.name] = image
        ax.imshow(image.rgb)
        mask = image.target_ids == target
        if mask.any():
            rows, cols = np.nonzero(mask)
            ax.add_patch(plt.Rectangle((cols.min() - 6, rows.min() - 6),
                                       cols.max() - cols.min() + 12,
                                       rows.max() - rows.min() + 12, fill=False,
                                       edgecolor="yellow", linewidth=1.5))
        ax.set_title(f"{title}: target {target}, {int(mask.sum())} px", fontsize=10)
        ax.axis("off")
    # The planned view again, cropped around the target so that its red pixels show.
    image = renders[planned_camera.name]
    rows, cols = np.nonzero(image.target_ids == target)
    if rows.size == 0:  # not expected: detection found its pixels in this very render
        rows, cols = np.array([image.rgb.shape[0] // 2]), np.array([image.rgb.shape[1] // 2])
    half = max(20, int(max(np.ptp(rows), np.ptp(cols))))
    r0, c0 = max(0, rows.mean().astype(int) - half), max(0, cols.mean().astype(int) - half)
    axes[2].imshow(image.rgb[r0:r0 + 2 * half, c0:c0 + 2 * half], interpolation="nearest")
    axes[2].set_title(f"planned view, zoomed on target {target}", fontsize=10)
    axes[2].axis("off")
    fig.suptitle(f"Target {target} is hidden from all {len(result.initial)} nadir views and "
                 f"seen from a planned one")
    _save(fig, path)
    return path

