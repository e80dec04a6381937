"""The picture of a coverage GeoTIFF in docs/geography.md: a simulator forest placed on the
map with an origin, 10 planned views, ``nbvplan coverage --out coverage.tif``, and the
GeoTIFF read back through rasterio and drawn with matplotlib (as a GIS would show it: map
coordinates, nodata where there is no ground).

Usage: python benchmarks/coverage_geotiff.py [--out docs/coverage_geotiff.png] [--views 10]
       [--origin 47.37,8.54,410] [--seed 1] [--work DIR]

Prints the commands it runs and what the GeoTIFF holds.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def nbvplan(*args) -> None:
    command = [sys.executable, "-m", "nbvplan.cli", *map(str, args)]
    print("$ nbvplan " + " ".join(map(str, args)), flush=True)
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/coverage_geotiff.png"))
    parser.add_argument("--views", type=int, default=10)
    parser.add_argument("--origin", default="47.37,8.54,410")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--work", type=Path, default=None, help="Keep the files here.")
    args = parser.parse_args()

    import rasterio

    from nbvplan.report.figures import ground_coverage_figure

    with tempfile.TemporaryDirectory() as scratch:
        work = args.work or Path(scratch)
        forest, plan, tif = work / "f", work / "p", work / "coverage.tif"
        nbvplan("forest", "--seed", args.seed, "--out", forest)
        nbvplan("plan", forest / "scene.ply", "--cameras", forest / "cameras.json",
                "--origin", args.origin, "--views", args.views, "--seed", args.seed,
                "--out", plan)
        nbvplan("coverage", forest / "scene.ply", "--cameras", plan / "plan.json",
                "--out", tif)
        with rasterio.open(tif) as dataset:
            counts = dataset.read(1, masked=True)
            bounds, crs, res = dataset.bounds, dataset.crs, dataset.res
            layout = dataset.tags(ns="IMAGE_STRUCTURE").get("LAYOUT")
        values = np.ma.filled(counts, -1)[::-1]  # the figure's row 0 is the southern row
        ground = values >= 0
        print(f"{tif.name}: {layout} GeoTIFF, {crs}, {res[0]:g} m cells, "
              f"{int(ground.sum())} ground cells; unseen {100 * np.mean(values[ground] == 0):.1f} "
              f"%, seen by >= 3 cameras {100 * np.mean(values[ground] >= 3):.1f} %")
        ground_coverage_figure(
            {f"36 nadir photos + {args.views} planned views": values},
            (bounds.left, bounds.right, bounds.bottom, bounds.top), args.out, crs=str(crs),
            title="nbvplan coverage --out coverage.tif, read back with rasterio")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
