import math
import warnings

import numpy as np
import pytest

from nbvplan.errors import InputError
from nbvplan.scene import FaceLabel, Scene

TRI = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)


@pytest.mark.parametrize(("vertices", "faces", "field"), [
    (np.zeros((0, 3)), np.zeros((0, 3), int), "vertices"),
    (TRI, np.zeros((0, 3), int), "faces"),
    (np.where(TRI == 1, math.nan, TRI), [[0, 1, 2]], "vertices"),
    (np.where(TRI == 1, math.inf, TRI), [[0, 1, 2]], "vertices"),
    (TRI, [[0, 1, 4]], "faces"),
    (TRI, [[0, 1, -1]], "faces"),
    (TRI, [[0, 1]], "faces"),
    (TRI[:, :2], [[0, 1, 2]], "vertices"),
    (TRI, [[0, 0, 1], [1, 1, 1]], "faces"),
    (TRI, [[0.5, 1, 2]], "faces"),
])
def test_invalid_meshes_raise_input_error(vertices, faces, field):
    with pytest.raises(InputError) as info:
        Scene.from_arrays(vertices, faces, source="m.ply")
    assert info.value.field == field
    assert str(info.value).startswith("m.ply: ")


def test_degenerate_faces_are_dropped_with_a_warning():
    with pytest.warns(UserWarning, match="dropped 2 degenerate"):
        scene = Scene.from_arrays(TRI, [[0, 1, 2], [0, 0, 1], [0, 1, 1]],
                                  face_labels=[1, 2, 3])
    assert scene.n_faces == 1 and scene.dropped_faces == 2
    assert scene.face_labels.tolist() == [FaceLabel.GROUND]


def test_collinear_face_is_degenerate_at_utm_offsets_too():
    line = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], float) + 5e6
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = Scene.from_arrays(line, [[0, 1, 2], [0, 1, 3]])
    assert scene.n_faces == 1 and len(caught) == 1


def test_segment_queries_are_exact_at_utm_offsets():
    # A 1 m triangle at z = 0 and rays 2 cm either side of its edge, near 0 and at 5e6 m.
    for offset in (np.zeros(3), np.array([5e6, 5e6, 300.0])):
        scene = Scene.from_arrays(TRI[:3] + offset, [[0, 1, 2]])
        origin = offset + [0.25, 0.25, 10.0]
        targets = offset + np.array([[0.25, 0.25, -1], [0.49, 0.49, -1.0], [0.51, 0.51, -1.0],
                                     [0.25, 0.25, 0.01]])
        above = targets + [0, 0, 11.0]
        assert scene.segments_occluded(above, targets).tolist() == [True, True, False, False]
        faces, dist = scene.cast_rays(origin, np.array([[0, 0, -1.0], [0, 0, 1.0]]))
        assert faces.tolist() == [0, -1]
        assert dist[0] == pytest.approx(10.0, abs=1e-5) and math.isinf(dist[1])


def test_vertex_labels_prefer_ground_over_trunk():
    scene = Scene.from_arrays(TRI, [[0, 1, 2], [0, 1, 3]], face_labels=[FaceLabel.GROUND,
                                                                        FaceLabel.TRUNK])
    assert scene.vertex_labels().tolist() == [1, 1, 1, 2]
    assert Scene.from_arrays(TRI, [[0, 1, 2]]).vertex_labels() is None


def test_bad_labels():
    with pytest.raises(InputError, match="face_labels"):
        Scene.from_arrays(TRI, [[0, 1, 2]], face_labels=[9])
    with pytest.raises(InputError, match="face_labels"):
        Scene.from_arrays(TRI, [[0, 1, 2]], face_labels=[1, 1])


def test_vertex_normals_are_area_weighted_and_ill_defined_where_faces_disagree():
    from conftest import box, grid_plane

    plane = Scene.from_arrays(*grid_plane(0, 0, 3, 3, 1.0))
    normals = plane.vertex_normals()
    np.testing.assert_allclose(np.abs(normals), np.tile([0.0, 0.0, 1.0], (16, 1)), atol=1e-12)
    assert plane.vertex_normals() is normals  # built once, kept on the scene
    # A box corner: three faces of areas 1 x 2, 1 x 3 and 2 x 3 (its faces are split in two
    # triangles; the corner belongs to one or both of each face's triangles).
    cube = Scene.from_arrays(*box((0, 0, 0), (1, 2, 3)))
    corner = cube.vertex_normals()[6]  # (1, 2, 3): outward normals +x, +y, +z
    faces_at_corner = cube.faces[(cube.faces == 6).any(axis=1)]
    corners = cube.vertices_m[faces_at_corner]
    summed = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]).sum(axis=0)
    np.testing.assert_allclose(corner, summed / np.linalg.norm(summed), rtol=1e-12)
    assert np.all(corner > 0)
    # A double-sided card (the same triangle wound both ways): no normal.
    card = Scene.from_arrays(TRI[:3], [[0, 1, 2], [0, 2, 1]])
    np.testing.assert_array_equal(card.vertex_normals(), np.zeros((3, 3)))
