"""DTM GeoTIFFs: round trip into and out of the mesh frame, CRS rules, hostile rasters."""

from __future__ import annotations

import numpy as np
import pytest
import rasterio
from rasterio.transform import Affine

from nbvplan.errors import InputError
from nbvplan.ground import GroundModel
from nbvplan.io.terrain import read_ground_raster, write_ground_raster

UTM = "EPSG:32632"
OFFSET = (500_000.0, 5_200_000.0)


def model() -> GroundModel:
    rng = np.random.default_rng(0)
    heights = 400.0 + rng.uniform(-2.0, 2.0, (6, 9))
    heights[0, 0] = np.nan
    heights[5, 3] = np.nan
    return GroundModel(origin_m=(12.25, -7.75), cell_m=0.5, heights_m=heights)


def write_raw(path, data, crs=UTM, transform=None, nodata=None, dtype="float32"):
    """A raster written with rasterio directly, for what our writer never makes."""
    transform = transform or Affine(0.5, 0.0, 500_000.0, 0.0, -0.5, 5_200_010.0)
    data = np.asarray(data)
    with rasterio.open(path, "w", driver="GTiff", width=data.shape[1], height=data.shape[0],
                       count=1, dtype=dtype, crs=crs, transform=transform, nodata=nodata) as ds:
        ds.write(data.astype(dtype), 1)


def test_round_trip_keeps_heights_cell_transform_and_crs(tmp_path):
    path = tmp_path / "dtm.tif"
    original = model()
    write_ground_raster(path, original, crs=UTM, offset_m=OFFSET)
    with rasterio.open(path) as dataset:
        assert dataset.crs == rasterio.crs.CRS.from_user_input(UTM)
        # The south-west sample (12.25, -7.75) is the centre of the bottom-left pixel.
        assert dataset.transform == Affine(0.5, 0.0, 500_012.0, 0.0, -0.5, 5_199_995.0)
        assert dataset.shape == (6, 9) and dataset.dtypes == ("float64",)
        assert np.isnan(dataset.nodata)
    back = read_ground_raster(path, crs=UTM, offset_m=OFFSET)
    assert back.origin_m == original.origin_m and back.cell_m == original.cell_m
    np.testing.assert_array_equal(back.heights_m, original.heights_m)  # NaN where NaN
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_offset_moves_the_raster_into_the_mesh_frame(tmp_path):
    path = tmp_path / "dtm.tif"
    write_ground_raster(path, model(), crs=UTM, offset_m=OFFSET)
    shifted = read_ground_raster(path, crs=UTM, offset_m=(OFFSET[0] + 10.0, OFFSET[1]))
    assert shifted.origin_m == (2.25, -7.75)


def test_local_frame_reads_a_raster_without_crs(tmp_path):
    path = tmp_path / "local.tif"
    write_ground_raster(path, model(), crs=None)
    with rasterio.open(path) as dataset:
        assert dataset.crs is None
    back = read_ground_raster(path, crs=None)
    assert back.origin_m == model().origin_m
    np.testing.assert_array_equal(back.heights_m, model().heights_m)


def test_south_up_raster_and_nodata_value(tmp_path):
    path = tmp_path / "south_up.tif"
    data = np.array([[1.0, 2.0], [3.0, -9999.0]])  # row 0 is the southern row here
    write_raw(path, data, transform=Affine(1.0, 0.0, 100.0, 0.0, 1.0, 200.0), nodata=-9999.0)
    back = read_ground_raster(path, crs=UTM, offset_m=(100.0, 200.0))
    assert back.origin_m == (0.5, 0.5) and back.cell_m == 1.0
    np.testing.assert_array_equal(back.heights_m, [[1.0, 2.0], [3.0, np.nan]])


def test_missing_file_raises(tmp_path):
    path = tmp_path / "nope.tif"
    with pytest.raises(InputError, match="nope.tif: file"):
        read_ground_raster(path, crs=UTM)


def test_not_a_raster_raises(tmp_path):
    path = tmp_path / "junk.tif"
    path.write_bytes(b"II*\x00 this is not a tiff")
    with pytest.raises(InputError, match="junk.tif: file"):
        read_ground_raster(path, crs=UTM)


def test_raster_without_crs_where_one_is_needed_raises(tmp_path):
    path = tmp_path / "no_crs.tif"
    write_raw(path, np.zeros((3, 3)), crs=None)
    with pytest.raises(InputError, match="no_crs.tif: crs: the raster has no CRS"):
        read_ground_raster(path, crs=UTM, offset_m=OFFSET)


def test_other_crs_raises(tmp_path):
    path = tmp_path / "other.tif"
    write_raw(path, np.zeros((3, 3)), crs="EPSG:32633")
    with pytest.raises(InputError, match="other.tif: crs: .*EPSG:32633"):
        read_ground_raster(path, crs=UTM)


def test_georeferenced_raster_for_a_local_frame_raises(tmp_path):
    path = tmp_path / "utm.tif"
    write_raw(path, np.zeros((3, 3)))
    with pytest.raises(InputError, match="utm.tif: crs: .*has none"):
        read_ground_raster(path, crs=None)


def test_all_nan_heights_raise(tmp_path):
    path = tmp_path / "empty.tif"
    write_raw(path, np.full((4, 4), np.nan))
    with pytest.raises(InputError, match="empty.tif: heights: every pixel"):
        read_ground_raster(path, crs=UTM)
    nodata = tmp_path / "nodata.tif"
    write_raw(nodata, np.full((4, 4), -9999.0), nodata=-9999.0)
    with pytest.raises(InputError, match="nodata.tif: heights"):
        read_ground_raster(nodata, crs=UTM)


def test_infinite_heights_raise(tmp_path):
    path = tmp_path / "inf.tif"
    write_raw(path, np.array([[0.0, np.inf], [1.0, 2.0]]))
    with pytest.raises(InputError, match="inf.tif: heights: .*infinite"):
        read_ground_raster(path, crs=UTM)


@pytest.mark.parametrize("transform", [Affine(0.5, 0.1, 0.0, 0.0, -0.5, 0.0),
                                       Affine(0.5, 0.0, 0.0, 0.0, -0.25, 0.0)])
def test_rotated_or_non_square_pixels_raise(tmp_path, transform):
    path = tmp_path / "odd.tif"
    write_raw(path, np.zeros((3, 3)), transform=transform)
    with pytest.raises(InputError, match="odd.tif: transform"):
        read_ground_raster(path, crs=UTM)


def test_bad_arguments_raise(tmp_path):
    path = tmp_path / "dtm.tif"
    with pytest.raises(InputError, match="crs: not a CRS"):
        write_ground_raster(path, model(), crs="not a crs")
    with pytest.raises(InputError, match="offset_m"):
        write_ground_raster(path, model(), crs=UTM, offset_m=(1.0, np.nan))
    with pytest.raises(InputError, match="model"):
        write_ground_raster(path, np.zeros((3, 3)), crs=UTM)
    with pytest.raises(InputError, match="dtm.tif: file"):
        write_ground_raster(tmp_path / "missing_dir" / "dtm.tif", model(), crs=UTM)
    assert not path.exists()
