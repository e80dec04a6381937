"""The views a team would fly without nbvplan, to compare planned views against.

Each returns ``n`` cameras named ``<kind>_01``...; randomness only through ``rng``.
"""

from __future__ import annotations

import math

import numpy as np

from nbvplan.camera import Camera, Intrinsics
from nbvplan.optimize import SearchBounds
from nbvplan.sim.forest import Forest


def random_views(bounds: SearchBounds, n: int, intrinsics: Intrinsics,
                 rng: np.random.Generator) -> list[Camera]:
    """``n`` poses uniform in the planner's own pose box (the planner's search, minus search);
    with a terrain-following band, uniform in its altitude gene."""
    genes = bounds.repair(bounds.sample(n, rng))
    positions = bounds.positions_m(genes)
    return [Camera(p, g[3], g[4], intrinsics, name=f"random_{i + 1:02d}")
            for i, (p, g) in enumerate(zip(positions, genes, strict=True))]


def random_nadir_views(forest: Forest, n: int, intrinsics: Intrinsics, altitude_m: float,
                       rng: np.random.Generator) -> list[Camera]:
    """``n`` more nadir photos at random positions over the area, at the survey altitude."""
    x0, y0, x1, y1 = forest.area_m
    xy = rng.uniform([x0, y0], [x1, y1], size=(n, 2))
    z = forest.terrain.height_m(xy) + altitude_m
    return [Camera((x, y, h), -90.0, 0.0, intrinsics, name=f"nadir_{i + 1:02d}")
            for i, ((x, y), h) in enumerate(zip(xy, z, strict=True))]


def oblique_grid_views(forest: Forest, n: int, intrinsics: Intrinsics, altitude_m: float,
                       pitch_deg: float = -50.0) -> list[Camera]:
    """A fixed double-grid oblique pattern, as mapping apps fly forests.

    Two passes of ``ceil(n / 2)`` photos: the first flies east-west rows (camera facing the
    direction of flight, alternating east and west row by row), the second north-south
    columns. Each photo's optical axis meets the ground at the centre of a cell of a regular
    grid over the area, so the camera stands back from that point along its heading, at
    ``altitude_m`` above it. Deterministic: no rng.
    """
    x0, y0, x1, y1 = forest.area_m
    per_pass = math.ceil(n / 2)
    rows = max(1, math.floor(math.sqrt(per_pass)))
    cols = math.ceil(per_pass / rows)
    back = altitude_m / math.tan(math.radians(-pitch_deg))  # horizontal stand-off
    cameras: list[Camera] = []
    for pass_index in range(2):
        along, across = (cols, rows) if pass_index == 0 else (rows, cols)
        for line in range(across):
            for step in range(along):
                if len(cameras) == n or step + line * along >= per_pass:
                    break
                u = (step + 0.5) / along
                w = (line + 0.5) / across
                if pass_index == 0:
                    yaw = 90.0 if line % 2 == 0 else 270.0
                    aim = (x0 + u * (x1 - x0), y0 + w * (y1 - y0))
                else:
                    yaw = 0.0 if line % 2 == 0 else 180.0
                    aim = (x0 + w * (x1 - x0), y0 + u * (y1 - y0))
                heading = np.array([math.sin(math.radians(yaw)), math.cos(math.radians(yaw))])
                xy = np.asarray(aim) - back * heading
                ground = float(forest.terrain.height_m(np.asarray([aim]))[0])
                cameras.append(Camera((xy[0], xy[1], ground + altitude_m), pitch_deg, yaw,
                                      intrinsics, name=f"oblique_{len(cameras) + 1:02d}"))
    return cameras
