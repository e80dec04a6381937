"""Scale: ``nbvplan plan`` with its defaults on a forest of about 2 million faces.

Generates the forest (the benchmark forest's trees and leaves over a larger area), writes its
mesh and 36 nadir cameras, runs ``nbvplan plan`` on them in a child process and prints the
wall time and the child's peak resident memory (the issue's bound: 8 GB).

Usage: python benchmarks/scale.py [--side 95] [--views 20] [--out DIR] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from nbvplan.io.cameras import CameraFile, CameraRecord, write_camera_file
from nbvplan.io.mesh import write_ply
from nbvplan.sim import BENCHMARK_CONFIG, default_intrinsics, generate_forest, initial_nadir_cameras


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--side", type=float, default=95.0, help="Forest side in metres.")
    parser.add_argument("--views", type=int, default=20)
    parser.add_argument("--out", type=Path, default=None, help="Keep the inputs and plan here.")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    folder = args.out or Path(tempfile.mkdtemp(prefix="nbvplan-scale-"))
    folder.mkdir(parents=True, exist_ok=True)

    start = time.perf_counter()
    config = dataclasses.replace(BENCHMARK_CONFIG, area_size_m=(args.side, args.side))
    forest = generate_forest(config, np.random.default_rng(args.seed))
    intrinsics = default_intrinsics()
    initial = initial_nadir_cameras(forest, intrinsics)
    scene = forest.scene
    write_ply(folder / "scene.ply", scene.vertices_m, scene.faces, face_labels=scene.face_labels)
    write_camera_file(folder / "cameras.json", CameraFile(
        intrinsics=intrinsics, cameras=tuple(CameraRecord(c, "initial") for c in initial)))
    print(f"forest {args.side:g} m x {args.side:g} m: {scene.n_faces:,} faces, "
          f"{scene.n_vertices:,} vertices; generated and written in "
          f"{time.perf_counter() - start:.0f} s ({(folder / 'scene.ply').stat().st_size / 1e6:.0f}"
          f" MB PLY) in {folder}", flush=True)
    del forest, scene

    command = [sys.executable, "-m", "nbvplan.cli", "plan", str(folder / "scene.ply"),
               "--cameras", str(folder / "cameras.json"), "--views", str(args.views),
               "--seed", str(args.seed), "--out", str(folder / "plan")]
    start = time.perf_counter()
    completed = subprocess.run(command, capture_output=True, text=True)
    wall_s = time.perf_counter() - start
    peak_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024 ** 2
    if completed.returncode != 0:
        print(completed.stdout[-2000:], completed.stderr[-2000:])
        raise SystemExit(f"nbvplan plan failed with exit code {completed.returncode}")
    print(" ".join(line for line in completed.stdout.splitlines() if "search:" in line
                   or "after planning" in line))
    print(f"nbvplan plan, {args.views} views, defaults: {wall_s:.0f} s wall, "
          f"peak resident memory {peak_gb:.2f} GB (bound: 8 GB)")


if __name__ == "__main__":
    main()
