"""A generated forest on disk: ``scene.ply``, ``targets.ply``, ``targets.json``, images.

``scene.ply`` carries a per-face ``label`` (1 ground, 2 trunk, 3 foliage) and no targets, as the
planner must not know where people are; ``targets.ply`` holds every target (label 4) and
``targets.json`` each target's face range in it, centre, heading and posture.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from nbvplan.io.atomic import atomic_output, write_text_atomic
from nbvplan.io.mesh import load_scene, write_ply
from nbvplan.scene import FaceLabel, Scene
from nbvplan.sim.forest import Forest


def write_forest(out_dir: Path, forest: Forest, seed: int) -> list[Path]:
    """Write the scene without targets, the targets (mesh and JSON); returns the paths."""
    scene = forest.scene
    write_ply(out_dir / "scene.ply", scene.vertices_m, scene.faces, face_labels=scene.face_labels)
    vertices, faces, entries, offset, face_offset = [], [], [], 0, 0
    for target in forest.targets:
        vertices.append(target.vertices_m)
        faces.append(target.faces + offset)
        entries.append({"index": target.index, "centre_m": list(target.centre_m),
                        "heading_deg": target.heading_deg, "posture": str(target.posture),
                        "bounds_m": target.bounds_m.tolist(),
                        "faces": [face_offset, face_offset + len(target.faces)]})
        offset += len(target.vertices_m)
        face_offset += len(target.faces)
    written = [out_dir / "scene.ply"]
    if forest.targets:
        all_faces = np.concatenate(faces)
        write_ply(out_dir / "targets.ply", np.concatenate(vertices), all_faces,
                  face_labels=np.full(len(all_faces), FaceLabel.TARGET, dtype=np.uint8))
        written.append(out_dir / "targets.ply")
    write_text_atomic(out_dir / "targets.json", json.dumps({
        "seed": seed, "area_m": list(forest.area_m), "n_faces": scene.n_faces,
        "targets": entries}, indent=1))
    written.append(out_dir / "targets.json")
    return written


def combine_scenes(scene: Scene, extra: Scene) -> Scene:
    """One scene with the faces of both (labels kept where both have them)."""
    labels = None
    if scene.face_labels is not None and extra.face_labels is not None:
        labels = np.concatenate([scene.face_labels, extra.face_labels])
    return Scene.from_arrays(np.concatenate([scene.vertices_m, extra.vertices_m]),
                             np.concatenate([scene.faces, extra.faces + scene.n_vertices]),
                             labels)


def load_scene_with_targets(mesh: Path, targets: Path | None) -> Scene:
    """The mesh, plus the targets mesh when given (for renders that show them)."""
    scene = load_scene(mesh)
    return scene if targets is None else combine_scenes(scene, load_scene(targets))


def write_png(path: Path, rgb: np.ndarray) -> None:
    """(H, W, 3) uint8 -> PNG, atomically."""
    from PIL import Image

    with atomic_output(path) as tmp:
        Image.fromarray(np.ascontiguousarray(rgb)).save(tmp, format="PNG")
