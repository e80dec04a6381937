"""Time to the first view of ``nbvplan plan``, cold (nothing compiled yet) and warm (a second run).

Writes the default forest's mesh and its 36 nadir cameras, then runs the plan run
(:func:`nbvplan.runs.plan.run_plan`, what ``nbvplan plan`` calls) twice in fresh child
processes that share one empty Numba cache folder (``NUMBA_CACHE_DIR``): the first compiles the
kernels and caches them, the second loads them. Each child reports its import time, the time
from the mesh being loaded (the run's ``started`` callback: mesh, cameras and pose box read)
to the first view, and to the last.

Usage: python benchmarks/first_view.py [--views 20] [--seed 0] [--threads 2] [--runs 2]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from nbvplan.io.cameras import CameraFile, CameraRecord, write_camera_file
from nbvplan.io.mesh import write_ply
from nbvplan.sim import default_intrinsics, generate_forest, initial_nadir_cameras
from nbvplan.sim.forest_config import island

CHILD = """
import json, sys, time
start = time.perf_counter()
from pathlib import Path
from nbvplan.runs.inputs import CameraSource
from nbvplan.planner_config import PlannerConfig
from nbvplan.runs.plan import PlanListener, PlanOptions, run_plan
imported = time.perf_counter()
marks = {}
class Listener(PlanListener):
    def started(self, n_done, n_total):
        marks["loaded"] = time.perf_counter()
    def view(self, view):
        marks.setdefault("first", time.perf_counter())
        marks["last"] = time.perf_counter()
folder = Path(sys.argv[1])
views, seed, threads = (int(v) for v in sys.argv[2:5])
options = PlanOptions(views=views, seed=seed, planner=PlannerConfig(n_threads=threads))
run_plan(folder / "scene.ply", CameraSource(folder / "cameras.json"), options, folder / "plan",
         listener=Listener())
print(json.dumps({"import_s": imported - start, "load_s": marks["loaded"] - imported,
                  "first_view_s": marks["first"] - marks["loaded"],
                  "all_views_s": marks["last"] - marks["loaded"]}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--runs", type=int, default=2, help="Runs after the cold one.")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="nbvplan-first-view-"))
    forest = generate_forest(island(), np.random.default_rng(args.seed))
    intrinsics = default_intrinsics()
    write_ply(folder / "scene.ply", forest.scene.vertices_m, forest.scene.faces)
    write_camera_file(folder / "cameras.json", CameraFile(intrinsics=intrinsics, cameras=tuple(
        CameraRecord(c, "initial") for c in initial_nadir_cameras(forest, intrinsics))))
    environment = {**os.environ, "NUMBA_CACHE_DIR": str(folder / "numba-cache")}
    print(f"{args.views}-view plan of the default forest ({forest.scene.n_faces} faces), "
          f"{args.threads} threads; seconds")
    print(f"{'run':>6} {'import':>7} {'load':>6} {'first view':>10} {'all views':>9}")
    for run in range(1 + args.runs):
        output = subprocess.run([sys.executable, "-c", CHILD, str(folder), str(args.views),
                                 str(args.seed), str(args.threads)], env=environment,
                                capture_output=True, text=True, check=True).stdout
        times = json.loads(output.strip().splitlines()[-1])
        print(f"{'cold' if run == 0 else 'warm':>6} {times['import_s']:>7.2f} "
              f"{times['load_s']:>6.2f} {times['first_view_s']:>10.2f} "
              f"{times['all_views_s']:>9.2f}", flush=True)


if __name__ == "__main__":
    main()
