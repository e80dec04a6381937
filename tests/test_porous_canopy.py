"""The porous canopy: Beer-Lambert transmission along segments through a 2.5D canopy volume,
its extinction from the nadir gap fraction, and that gap fraction read from photos."""

import math

import numpy as np
import pytest

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.ground import GroundModel, heightfield_mesh
from nbvplan.planning_scene import CanopyModel
from nbvplan.porous_canopy import (
    MIN_GAP_FRACTION,
    PorousCanopy,
    extinction_from_gap_fraction,
    porous_canopy,
)
from nbvplan.scene import Scene
from nbvplan.sim.reconstruction import nadir_gap_fraction

CELL = 0.5
N = 41  # samples a side: x, y in [-10, 10] m


def uniform_slab(base=2.0, top=6.0, k=0.5, ground=None) -> PorousCanopy:
    """A canopy from ``base`` to ``top`` m over flat ground (z = 0) everywhere."""
    shape = (N, N)
    return PorousCanopy((-10.0, -10.0), CELL,
                        np.zeros(shape) if ground is None else ground,
                        np.full(shape, base), np.full(shape, top), np.full(shape, k))


def test_vertical_segment_through_a_uniform_slab_keeps_exp_minus_k_thickness():
    slab = uniform_slab()
    t = slab.transmission(np.array([[0.0, 0.0, 10.0]]), np.array([[0.0, 0.0, 0.0]]),
                          step_m=0.01)
    assert t[0] == pytest.approx(math.exp(-0.5 * 4.0), rel=1e-3)


def test_oblique_segment_crosses_a_longer_path():
    slab = uniform_slab()
    # 45 degrees down: the 4 m thick slab is crossed over 4 sqrt(2) m.
    depth = slab.optical_depth(np.array([[-8.0, 0.0, 8.0]]), np.array([[0.0, 0.0, 0.0]]),
                               step_m=0.01)
    assert depth[0] == pytest.approx(0.5 * 4.0 * math.sqrt(2.0), rel=2e-3)


def test_segment_below_the_crowns_is_clear_and_one_above_is_clear():
    slab = uniform_slab()
    under = slab.transmission(np.array([[-5.0, 0.0, 1.0]]), np.array([[5.0, 0.0, 1.0]]))
    over = slab.transmission(np.array([[-5.0, 0.0, 7.0]]), np.array([[5.0, 0.0, 7.0]]))
    assert under[0] == 1.0 and over[0] == 1.0


def test_no_canopy_and_outside_the_grid_transmit_everything():
    open_sky = uniform_slab(base=np.nan, top=np.nan)
    assert open_sky.transmission(np.array([0.0, 0.0, 10.0]), np.array([[1.0, 1.0, 0.0]]))[0] == 1.0
    far = uniform_slab().transmission(np.array([50.0, 50.0, 10.0]),
                                      np.array([[60.0, 50.0, 0.0]]))
    assert far[0] == 1.0


def test_ground_between_camera_and_target_blocks():
    ground = np.zeros((N, N))
    ground[:, 18:23] = 3.0  # a 2 m wide ridge along y at x = -1..1
    slab = uniform_slab(base=np.nan, top=np.nan, ground=ground)
    across = slab.transmission(np.array([-8.0, 0.0, 1.0]), np.array([[8.0, 0.0, 0.0]]))
    over = slab.transmission(np.array([-8.0, 0.0, 10.0]), np.array([[8.0, 0.0, 0.0]]))
    assert across[0] == 0.0 and over[0] == 1.0


def test_transmission_takes_one_origin_for_many_targets_and_rejects_nan():
    slab = uniform_slab()
    targets = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 0.0, 7.0]])
    t = slab.transmission(np.array([0.0, 0.0, 10.0]), targets)
    assert t.shape == (3,) and t[2] == 1.0 and t[1] < t[0] < 1.0
    with pytest.raises(InputError, match="origins_m"):
        slab.transmission(np.array([np.nan, 0.0, 10.0]), targets)


def test_porous_canopy_of_a_mesh_puts_the_volume_under_its_crowns():
    # A 2.5D mesh: flat ground, and a 10 m high block over x in [-4, 4], y in [-4, 4].
    heights = np.zeros((N, N))
    heights[12:29, 12:29] = 10.0
    vertices, faces = heightfield_mesh((-10.0, -10.0), CELL, heights)
    scene = Scene.from_arrays(vertices, faces)
    ground = GroundModel((-10.0, -10.0), CELL, np.zeros((N, N)))
    canopy = porous_canopy(scene, ground, CanopyModel(crown_base_fraction=0.4),
                           extinction_per_m=0.25)
    assert canopy.top_m[20, 20] == pytest.approx(10.0)
    assert canopy.base_m[20, 20] == pytest.approx(4.0)
    assert np.isnan(canopy.top_m[2, 2]) and canopy.thickness_m()[2, 2] == 0.0
    down = canopy.transmission(np.array([0.0, 0.0, 20.0]), np.array([[0.0, 0.0, 0.0]]),
                               step_m=0.01)
    assert down[0] == pytest.approx(math.exp(-0.25 * 6.0), rel=1e-2)
    with pytest.raises(InputError, match="extinction_per_m"):
        porous_canopy(scene, ground, extinction_per_m=np.ones((3, 3)))


def test_extinction_inverts_the_gap_fraction_and_reads_unknowns_as_the_default():
    thickness = np.array([[4.0, 4.0, 0.0, 4.0]])
    k = np.array([[0.1, 0.7, 0.3, 0.0]])
    gap = np.exp(-k * thickness)
    gap[0, 3] = np.nan
    read = extinction_from_gap_fraction(gap, thickness, default_per_m=2.0)
    assert read[0, :2] == pytest.approx(k[0, :2])
    assert read[0, 2] == 2.0 and read[0, 3] == 2.0  # no canopy; unknown
    closed = extinction_from_gap_fraction(np.zeros((1, 1)), np.full((1, 1), 5.0))
    assert closed[0, 0] == pytest.approx(-math.log(MIN_GAP_FRACTION) / 5.0)


def test_nadir_gap_fraction_reads_a_roof_as_closed_and_open_ground_as_open():
    # Flat ground, and an opaque roof 5 m up over x < 0: nadir photos from 30 m.
    ground_h = np.zeros((N, N))
    gv, gf = heightfield_mesh((-10.0, -10.0), CELL, ground_h)
    roof_h = np.full((N, N), np.nan)
    roof_h[:, :21] = 5.0
    rv, rf = heightfield_mesh((-10.0, -10.0), CELL, roof_h)
    scene = Scene.from_arrays(np.vstack([gv, rv]), np.vstack([gf, rf + len(gv)]))
    k = Intrinsics(width_px=120, height_px=120, focal_px=120.0)
    cameras = [Camera((x, y, 30.0), -90.0, 0.0, k) for x in (-5.0, 5.0) for y in (-5.0, 5.0)]
    ground = GroundModel((-10.0, -10.0), CELL, ground_h)
    gap = nadir_gap_fraction(scene, cameras, ground, window_m=1.0, pixel_stride=2)
    assert np.nanmax(gap[5:36, 3:15]) == 0.0   # under the roof, away from its edge
    assert np.nanmin(gap[5:36, 26:38]) == 1.0  # in the open
