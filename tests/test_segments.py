"""The ground grid, per-cell counts, and per-segment shares and probability of detection."""

import numpy as np
import pytest
import shapely
from conftest import ROOF_M, camera_above_roof, grid_plane, roof_over_ground

from nbvplan.coverage import view_counts
from nbvplan.errors import InputError
from nbvplan.segments import (
    GroundGrid,
    ground_grid,
    ground_shares,
    probability_of_detection,
    segment_coverage,
)


def test_cells_over_vertices_take_exactly_the_per_vertex_counts():
    scene = roof_over_ground()
    ground = scene.face_labels == 1
    counts = view_counts(scene, [camera_above_roof()])
    grid = ground_grid(scene.vertices_m[:, :2], scene.vertices_m[:, 2], scene.faces[ground], 0.5)
    assert grid.shape == (40, 40) and (grid.x0_m, grid.y0_m) == (0.0, 0.0)
    cells = grid.cell_values(counts)
    xs, ys = grid.centres()
    gx, gy = np.meshgrid(xs, ys)
    vertex = grid.vertex[grid.ground]
    np.testing.assert_allclose(scene.vertices_m[vertex, 0], gx[grid.ground])
    np.testing.assert_allclose(scene.vertices_m[vertex, 1], gy[grid.ground])
    assert grid.ground.all()
    np.testing.assert_array_equal(cells[grid.ground], counts[vertex])
    # Under the roof nothing is seen, elsewhere the one camera sees the ground.
    x0, y0, x1, y1 = ROOF_M
    under = (gx > x0) & (gx < x1) & (gy > y0) & (gy < y1)
    assert under.sum() == 96
    assert (cells[under] == 0).all() and (cells[~under] == 1).all()


def test_cells_off_the_ground_are_nodata_and_the_lowest_triangle_wins():
    vertices, faces = grid_plane(0.0, 0.0, 4.0, 4.0, 1.0)
    upper = vertices + [0.0, 0.0, 5.0]
    stacked = np.vstack([vertices, upper])
    both = np.vstack([faces, faces + len(vertices)])
    grid = ground_grid(stacked[:, :2], stacked[:, 2], both, 0.5)
    assert grid.shape == (8, 8)
    assert (grid.vertex < len(vertices)).all()  # the lower surface, never the one above
    # An L-shaped ground: the cells beyond it are nodata.
    half = faces[vertices[faces].mean(axis=1)[:, 0] < 2.0]
    grid = ground_grid(vertices[:, :2], vertices[:, 2], half, 0.5)
    assert grid.ground[:, :4].all() and not grid.ground[:, 4:].any()
    assert (grid.cell_values(np.arange(len(vertices)))[:, 4:] == -1).all()


def test_too_many_cells_or_no_ground_is_refused():
    vertices, faces = grid_plane(0.0, 0.0, 1000.0, 1000.0, 500.0)
    with pytest.raises(InputError) as caught:
        ground_grid(vertices[:, :2], vertices[:, 2], faces, 0.1)
    assert caught.value.field == "cell_m"
    with pytest.raises(InputError):
        ground_grid(vertices[:, :2], vertices[:, 2], faces[:0], 0.5)
    with pytest.raises(InputError):
        ground_grid(vertices[:, :2], vertices[:, 2], faces, 0.0)


def test_probability_of_detection_is_the_stated_model():
    np.testing.assert_allclose(probability_of_detection([0, 1, 2, 3], 0.5),
                               [0.0, 0.5, 0.75, 0.875])
    np.testing.assert_allclose(probability_of_detection([4], 1.0), [1.0])
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(InputError):
            probability_of_detection([1], bad)
    shares = ground_shares(np.array([0, 1, 3, 5]), 0.5)
    assert shares.seen == {1: 0.75, 3: 0.5}
    assert shares.pod == pytest.approx((0 + 0.5 + 0.875 + 0.96875) / 4)


def test_segment_table_by_hand():
    """Two halves of the roof scene: the west one holds 48 of the 96 cells under the roof."""
    scene = roof_over_ground()
    counts = view_counts(scene, [camera_above_roof()])
    grid = ground_grid(scene.vertices_m[:, :2], scene.vertices_m[:, 2],
                       scene.faces[scene.face_labels == 1], 0.5)
    one = grid.cell_values(counts)
    three = np.where(one >= 0, one * 3, -1)
    west, east = shapely.box(0.0, 0.0, 10.0, 20.0), shapely.box(10.0, 0.0, 20.0, 20.0)
    away = shapely.box(100.0, 100.0, 110.0, 110.0)
    rows = segment_coverage(grid, [("west", west), ("east", east), ("away", away)],
                            {"before": one, "after": three}, p_view=0.5)
    west_row, east_row, away_row = rows
    assert (west_row.area_m2, west_row.ground_area_m2) == (200.0, 200.0)
    seen = (800 - 48) / 800
    assert west_row.shares["before"].seen == {1: seen, 3: 0.0}
    assert west_row.shares["before"].pod == pytest.approx(seen * 0.5)
    assert west_row.shares["after"].seen == {1: seen, 3: seen}
    assert west_row.shares["after"].pod == pytest.approx(seen * 0.875)
    assert east_row.shares["before"].seen[1] == seen
    assert away_row.ground_area_m2 == 0.0 and np.isnan(away_row.shares["after"].pod)


def test_a_grid_checks_the_values_it_is_given():
    grid = GroundGrid(0.0, 0.0, 1.0, np.array([[0, 5]]))
    with pytest.raises(InputError):
        grid.cell_values(np.zeros(3))
    assert grid.cell_values(np.arange(10)).tolist() == [[0, 5]]
