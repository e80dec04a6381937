"""Coverage counts, what each added view newly sees, and the coverage colour map."""

import numpy as np
import pytest
from conftest import box, combine, grid_plane

from nbvplan.camera import Camera, Intrinsics
from nbvplan.coverage import coverage_colors, coverage_shares, sequence_coverage, view_counts
from nbvplan.errors import InputError
from nbvplan.scene import Scene
from nbvplan.visibility import VertexVisibility


def test_view_counts_and_shares():
    vertices, faces = grid_plane(0, 0, 10, 10, 1.0)
    scene = Scene.from_arrays(vertices, faces)
    k = Intrinsics.from_hfov(100, 100, 90.0)
    cams = [Camera((5, 5, 100), -90, 0, k), Camera((5, 5, 100), -90, 0, k)]
    counts = view_counts(scene, cams)
    assert counts.tolist() == [2] * len(vertices)
    assert coverage_shares(counts) == {"0": 0.0, "1": 0.0, "2": 1.0, ">=3": 0.0}


def test_sequence_coverage_counts_what_each_view_newly_sees():
    """A 2 m x 2 m x 2 m box on a 10 m plane hides the ground under it from everyone; a nadir
    view sees the rest of the ground and the top, a second identical view adds nothing."""
    plane = grid_plane(0, 0, 10, 10, 1.0)
    vertices, faces, _ = combine(plane, box((4, 4, 0), (6, 6, 2)))
    scene = Scene.from_arrays(vertices, faces)
    k = Intrinsics.from_hfov(200, 200, 120.0)
    nadir = Camera((5, 5, 30), -90, 0, k)
    visibility = VertexVisibility(scene)
    first = sequence_coverage(visibility, np.zeros(scene.n_vertices, dtype=np.int64),
                              [nadir, nadir])
    seen_once = visibility.view_counts([nadir])
    assert first.newly_seen == (int(np.count_nonzero(seen_once)), 0)
    np.testing.assert_array_equal(first.counts, 2 * seen_once)
    ground = np.arange(scene.n_vertices) < len(plane[0])
    x, y = vertices[:, 0], vertices[:, 1]
    under_box = ground & (x > 4) & (x < 6) & (y > 4) & (y < 6)
    clear = ground & ((np.abs(x - 5) > 1.5) | (np.abs(y - 5) > 1.5))
    assert under_box.any() and not first.counts[under_box].any()
    assert (first.counts[clear] == 2).all()
    later = sequence_coverage(visibility, first.counts, [nadir])
    assert later.newly_seen == (0,)


def test_coverage_colors_scale_and_endpoints():
    colors = coverage_colors([0, 5, 10])
    assert colors.shape == (3, 4) and colors.dtype == np.uint8
    assert colors[0].tolist() == [0, 0, 128, 255]    # none: dark blue
    assert colors[2].tolist() == [128, 0, 0, 255]    # the most: dark red
    assert colors[1, 1] > 200                        # middle: green-ish
    assert (coverage_colors(np.zeros(4)) == [0, 0, 128, 255]).all()  # all zero: no 0/0
    assert coverage_colors([1])[0].tolist() == [128, 0, 0, 255]      # scale is max(count, 1)
    shared = coverage_colors([0, 5, 10], max_count=20)
    assert shared[2].tolist() == coverage_colors([10, 20])[0].tolist()
    assert coverage_colors([30], max_count=20)[0].tolist() == [128, 0, 0, 255]
    assert coverage_colors([]).shape == (0, 4)


def test_coverage_colors_match_matplotlib_jet():
    import matplotlib

    counts = np.arange(0, 1001)
    ours = coverage_colors(counts)
    theirs = matplotlib.colormaps["jet"](counts / 1000.0, bytes=True)
    # matplotlib quantises jet to a 256-entry table; the steepest channel moves 4/255 per entry.
    assert np.abs(ours.astype(int) - theirs.astype(int)).max() <= 5


@pytest.mark.parametrize(("counts", "kwargs", "field"), [
    ([-1, 2], {}, "counts"),
    ([np.nan], {}, "counts"),
    ([[1, 2]], {}, "counts"),
    (["a"], {}, "counts"),
    ([1], {"max_count": 0}, "max_count"),
    ([1], {"max_count": True}, "max_count"),
])
def test_coverage_colors_rejects_bad_counts(counts, kwargs, field):
    with pytest.raises(InputError) as info:
        coverage_colors(counts, **kwargs)
    assert info.value.field == field
