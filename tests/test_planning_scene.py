"""The scene the planner plans on: the ground model under a reconstruction, the canopy read as a
slab over open space, and what each hides from a camera, on the closed roof on posts."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import grid_plane, roof_on_posts

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.ground import GroundModel, estimate_ground
from nbvplan.planning_scene import CanopyModel, canopy_top_m, planning_scene
from nbvplan.roi import roi_vertex_ids
from nbvplan.scene import FaceLabel, Scene
from nbvplan.sim.reconstruction import ReconstructionConfig, reconstruct
from nbvplan.visibility import VertexVisibility

K = Intrinsics.from_hfov(160, 120, 70.0)
WIDE = Intrinsics.from_hfov(200, 200, 120.0)


@pytest.fixture(scope="module")
def roof_model():
    """The 2.5D reconstruction of the roof on posts (a plateau at 3 m, walls down to the
    ground) as a Scene, and the ground estimated from it."""
    cameras = [Camera((x, y, 15.0), -90.0, 0.0, K) for x in (-4, 0, 4) for y in (-4, 0, 4)]
    rec = reconstruct(roof_on_posts(), cameras, ReconstructionConfig(pixel_stride=2))
    scene = Scene.from_arrays(rec.vertices_m, rec.faces)
    return scene, estimate_ground(rec.vertices_m, rec.faces)


def under_roof(scene: Scene, ids: np.ndarray) -> np.ndarray:
    """Of the vertices ``ids``, those at ground level well inside the roof's footprint."""
    points = scene.vertices_m[ids]
    return ids[(np.abs(points[:, :2]) < 2.0).all(axis=1) & (points[:, 2] < 0.2)]


def test_without_models_the_scene_is_unchanged(roof_model):
    scene, _ = roof_model
    assert planning_scene(scene).scene is scene


def test_ground_model_replaces_the_mesh_ground_and_is_the_ground_roi(roof_model):
    scene, ground = roof_model
    model = planning_scene(scene, ground)
    planned = model.scene
    assert model.n_dropped_ground > 0 and model.n_dropped_walls == 0
    ground_vertices, _ = ground.mesh()
    np.testing.assert_array_equal(planned.vertices_m[model.ground_vertex_ids], ground_vertices)
    # The reconstruction has no labels: ground = the model's vertices.
    np.testing.assert_array_equal(roi_vertex_ids(planned, "ground"), model.ground_vertex_ids)
    # The ground under the roof is there now, which the reconstruction lacked...
    hidden = under_roof(planned, model.ground_vertex_ids)
    assert len(hidden) > 20
    assert len(under_roof(scene, np.arange(scene.n_vertices))) == 0
    # ... and the roof hides it from above and, with its walls, from the side.
    visibility = VertexVisibility(planned, hidden)
    above = Camera((0.0, 0.0, 20.0), -90.0, 0.0, WIDE)
    side = Camera((-10.0, 0.0, 1.0), -5.0, 90.0, WIDE)
    assert visibility.view_counts([above, side]).sum() == 0


def test_canopy_slab_opens_the_space_under_the_roof_to_the_side(roof_model):
    scene, ground = roof_model
    model = planning_scene(scene, ground, CanopyModel(crown_base_fraction=0.45))
    assert model.n_dropped_walls > 0 and model.n_underside_faces > 0
    hidden = under_roof(model.scene, model.ground_vertex_ids)
    visibility = VertexVisibility(model.scene, hidden)
    above = Camera((0.0, 0.0, 20.0), -90.0, 0.0, WIDE)
    # 1 m up, 10 m away: the line of sight stays under the underside (0.45 x 3 m = 1.35 m).
    side = Camera((-10.0, 0.0, 1.0), -5.0, 90.0, WIDE)
    counts = visibility.view_counts([above]), visibility.view_counts([side])
    assert counts[0].sum() == 0                  # the slab still hides it from above
    assert counts[1].mean() > 0.8                # the side sees under it
    # The underside stands where the fraction puts it, and faces down.
    underside = model.scene.face_labels == FaceLabel.FOLIAGE
    corners = model.scene.vertices_m[model.scene.faces[underside]]
    np.testing.assert_allclose(corners[:, :, 2], 0.45 * 3.0, atol=0.05)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    assert (normals[:, 2] < 0).all()


def test_a_fraction_of_zero_keeps_the_space_closed(roof_model):
    scene, ground = roof_model
    model = planning_scene(scene, ground, CanopyModel(crown_base_fraction=0.0))
    assert model.n_underside_faces == 0


def test_canopy_top_is_the_mesh_top(roof_model):
    scene, ground = roof_model
    top = canopy_top_m(scene, ground)
    xy = ground.sample_xy()
    inside = (np.abs(xy) < 2.5).all(axis=-1)
    np.testing.assert_allclose(top[inside], 3.0, atol=1e-4)  # Embree casts in float32


def test_bad_models_are_input_errors(roof_model):
    scene, ground = roof_model
    with pytest.raises(InputError, match="canopy"):
        planning_scene(scene, None, CanopyModel())
    far = GroundModel(origin_m=(1000.0, 1000.0), cell_m=1.0, heights_m=np.zeros((3, 3)))
    with pytest.raises(InputError, match="ground"):
        planning_scene(scene, far)
    with pytest.raises(InputError, match="ground_band_m"):
        planning_scene(scene, ground, ground_band_m=-1.0)
    for field, value in (("wall_slope_deg", 0.0), ("crown_base_fraction", 1.5),
                         ("min_canopy_m", float("nan"))):
        with pytest.raises(InputError, match=field):
            CanopyModel(**{field: value})


def test_a_labelled_mesh_keeps_its_labels():
    vertices, faces = grid_plane(0, 0, 10, 10, 1.0, z=0.0)
    labels = np.full(len(faces), FaceLabel.GROUND)
    scene = Scene.from_arrays(vertices + [0, 0, 2.0], faces, labels)  # 2 m above the model
    ground = GroundModel(origin_m=(0.0, 0.0), cell_m=1.0, heights_m=np.zeros((11, 11)))
    model = planning_scene(scene, ground)
    assert model.n_dropped_ground == 0
    assert (model.scene.face_labels == FaceLabel.GROUND).sum() == 2 * len(faces)
