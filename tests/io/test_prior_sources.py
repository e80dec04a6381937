"""The lost-person prior's adapters: ipp:LAT,LON into the mesh frame, rasters in any CRS."""

import numpy as np
import pyproj
import pytest
import rasterio
from geodesy import enu2geodetic, geodetic2enu
from rasterio.transform import Affine

from nbvplan.errors import InputError
from nbvplan.io.frames import GeoOrigin, MeshFrame
from nbvplan.io.prior import ipp_in_frame, parse_ipp, read_prior_raster

ORIGIN = (47.37, 8.54, 410.0)
ENU = MeshFrame.enu(GeoOrigin(*ORIGIN))
UTM = "EPSG:32632"


def write_raster(path, values, transform, crs=UTM, nodata=None, dtype="float64"):
    values = np.asarray(values)
    with rasterio.open(path, "w", driver="GTiff", width=values.shape[1],
                       height=values.shape[0], count=1, dtype=dtype, crs=crs,
                       transform=transform, nodata=nodata) as dataset:
        dataset.write(values.astype(dtype), 1)
    return path


def test_parse_ipp_reads_degrees_and_refuses_the_rest():
    assert parse_ipp("ipp:47.5,-8.25") == (47.5, -8.25)
    assert parse_ipp("IPP: -33 , 151.2") == (-33.0, 151.2)
    for bad, needle in (("ipp:47", "ipp:LAT,LON"), ("ipp:a,b", "ipp:LAT,LON"),
                        ("ipp:1,2,3", "ipp:LAT,LON"), ("ipp:91,0", "latitude"),
                        ("ipp:0,-181", "longitude")):
        with pytest.raises(InputError, match=needle):
            parse_ipp(bad)


def test_the_ipp_lands_where_proj_puts_it_in_enu_and_utm_frames():
    lat, lon = 47.3712, 8.5391
    east, north, _ = geodetic2enu(lat, lon, 0.0, *ORIGIN)
    np.testing.assert_allclose(ipp_in_frame(lat, lon, ENU), (east, north), atol=0.05)
    offset = (460000.0, 5246000.0)
    grid = MeshFrame.projected(UTM, offset)
    x, y = pyproj.Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(lon, lat)
    np.testing.assert_allclose(ipp_in_frame(lat, lon, grid), (x - offset[0], y - offset[1]),
                               atol=1e-6)


def test_a_utm_raster_weighs_the_mesh_vertices_in_its_cells(tmp_path):
    # Mesh vertices on a 10 m grid in an ENU frame; where each lies in UTM zone 32 comes from
    # PROJ's own pipelines (tests/geodesy.py), not from io/frames.py.
    gx, gy = np.meshgrid(np.arange(-50.0, 51.0, 10.0), np.arange(-40.0, 41.0, 10.0))
    points = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    lat, lon, _ = enu2geodetic(points[:, 0], points[:, 1], points[:, 2], *ORIGIN)
    easting, northing = pyproj.Transformer.from_crs("EPSG:4326", UTM, always_xy=True
                                                    ).transform(lon, lat)
    # A 2 m raster over the mesh, each cell's value a distinct number.
    west, north = float(np.floor(easting.min()) - 10), float(np.ceil(northing.max()) + 10)
    width = int((easting.max() - west) / 2) + 10
    height = int((north - northing.min()) / 2) + 10
    values = np.arange(1.0, width * height + 1.0).reshape(height, width)
    path = write_raster(tmp_path / "prior.tif", values, Affine(2.0, 0, west, 0, -2.0, north))
    density = read_prior_raster(path, ENU, points)
    columns = np.floor((easting - west) / 2.0).astype(int)
    rows = np.floor((north - northing) / 2.0).astype(int)
    np.testing.assert_array_equal(density, values[rows, columns])


def test_a_geographic_raster_and_nodata_count_as_documented(tmp_path):
    points = np.array([[0.0, 0.0, 5.0], [30.0, 0.0, 0.0], [0.0, 30.0, 0.0], [500.0, 0.0, 0.0]])
    lat, lon, _ = enu2geodetic(points[:, 0], points[:, 1], points[:, 2], *ORIGIN)
    step = 1e-4  # degrees: 7.5 m east, 11 m north
    west, north = float(lon[0]) - 0.5 * step, float(lat[2]) + 0.5 * step
    values = np.full((6, 6), 2.0)
    column, row = int((lon[1] - west) / step), int((north - lat[1]) / step)
    values[row, column] = -9999.0  # nodata: 0
    path = write_raster(tmp_path / "deg.tif", values, Affine(step, 0, west, 0, -step, north),
                        crs="EPSG:4326", nodata=-9999.0)
    np.testing.assert_array_equal(read_prior_raster(path, ENU, points), [2.0, 0.0, 2.0, 0.0])


@pytest.mark.parametrize("case, field", [
    ("no crs", "crs"), ("all zero", "values"), ("negative", "values"), ("nan", "values"),
    ("elsewhere", "bounds"), ("not a raster", "file"), ("missing", "file"),
    ("too large", "size")])
def test_bad_rasters_are_refused_naming_the_file(tmp_path, monkeypatch, case, field):
    points = np.array([[0.0, 0.0, 0.0], [20.0, 20.0, 0.0]])
    easting, northing = ENU.map_from_local(points)[0]
    transform = Affine(1.0, 0, easting - 50, 0, -1.0, northing + 50)
    values = np.ones((100, 100))
    path = tmp_path / "prior.tif"
    if case == "no crs":
        write_raster(path, values, transform, crs=None)
    elif case == "all zero":
        write_raster(path, values * 0, transform)
    elif case == "negative":
        values[3, 3] = -1.0
        write_raster(path, values, transform)
    elif case == "nan":
        values[3, 3] = np.nan
        write_raster(path, values, transform)
    elif case == "elsewhere":
        write_raster(path, values, Affine(1.0, 0, easting + 5000, 0, -1.0, northing))
    elif case == "not a raster":
        path.write_text("not a tiff")
    elif case == "too large":  # the cap lowered: 100 x 100 pixels stand for 50 M
        monkeypatch.setattr("nbvplan.io.prior.MAX_PRIOR_CELLS", 9_999)
        write_raster(path, values, transform)
    with pytest.raises(InputError) as error:
        read_prior_raster(path, ENU, points)
    assert error.value.source == str(path) and error.value.field == field
