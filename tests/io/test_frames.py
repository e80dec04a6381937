"""Mesh frames through PROJ: local ENU and projected CRSs with offsets, round trips against
pyproj alone, headings and the meridian convergence, rotations from ECEF, OpenDroneMap's
coords.txt and .prj files, and CRSs that cannot be used."""

import math

import geodesy
import numpy as np
import pyproj
import pytest

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import ecef_from_enu
from nbvplan.io.cameras import CameraFile, CameraRecord, read_camera_file, write_camera_file
from nbvplan.io.frames import (
    GeoOrigin,
    MeshFrame,
    mesh_georeference,
    read_odm_georeference,
)

K = Intrinsics(640, 480, 500.0)
ODM_OFFSET = (590000.0, 5247000.0)
"""An OpenDroneMap-style offset: the integer mean easting and northing of the photos."""


def geodesic_error_m(lat_a, lon_a, lat_b, lon_b) -> np.ndarray:
    """Distances in metres between WGS84 points, on the ellipsoid."""
    _, _, distance = pyproj.Geod(ellps="WGS84").inv(lon_a, lat_a, lon_b, lat_b)
    return np.abs(np.asarray(distance))


# Published values (the `utm` package's tests), rounded to the metre.
KNOWN_UTM = [
    ((50.77535, 6.08389), (294409, 5628898, 32, True)),      # Aachen
    ((40.71435, -74.00597), (583960, 4507523, 18, True)),    # New York
    ((-41.28646, 174.77624), (313784, 5427057, 60, False)),  # Wellington
    ((-33.92487, 18.42406), (261878, 6243186, 34, False)),   # Cape Town
    ((64.83778, -147.71639), (466013, 7190568, 6, True)),    # Fairbanks
    ((56.79680, -5.00601), (377486, 6296562, 30, True)),     # Ben Nevis
]


@pytest.mark.parametrize("latlon, utm", KNOWN_UTM)
def test_a_utm_frame_matches_published_coordinates(latlon, utm):
    easting, northing, zone, north = utm
    frame = MeshFrame.projected(f"EPSG:{(32600 if north else 32700) + zone}")
    local = frame.local_from_geodetic(*latlon, 100.0)
    assert local[0] == pytest.approx((easting, northing, 100.0), abs=0.5)
    lat, lon, height = frame.geodetic_from_local(local)
    assert (lat[0], lon[0], height[0]) == pytest.approx((*latlon, 100.0), abs=1e-10)


def test_a_point_of_epsg_32632_through_our_frame_comes_back_within_a_centimetre():
    """The issue's round trip: UTM 32N -> our ODM-style frame (and an ENU frame) -> WGS84,
    against pyproj alone."""
    rng = np.random.default_rng(3)
    easting = ODM_OFFSET[0] + rng.uniform(-800.0, 800.0, 200)
    northing = ODM_OFFSET[1] + rng.uniform(-800.0, 800.0, 200)
    height = rng.uniform(380.0, 520.0, 200)
    to_wgs84 = pyproj.Transformer.from_crs("EPSG:32632", "EPSG:4326", always_xy=True)
    want_lon, want_lat = to_wgs84.transform(easting, northing)

    grid = MeshFrame.projected("EPSG:32632", ODM_OFFSET)
    local = np.column_stack([easting - ODM_OFFSET[0], northing - ODM_OFFSET[1], height])
    lat, lon, back_height = grid.geodetic_from_local(local)
    assert geodesic_error_m(lat, lon, want_lat, want_lon).max() < 0.01
    np.testing.assert_allclose(back_height, height, atol=1e-9)
    np.testing.assert_allclose(grid.map_from_local(local), np.column_stack(
        [easting, northing]), atol=1e-6)

    enu = MeshFrame.enu(GeoOrigin(float(want_lat[0]), float(want_lon[0]), 450.0))
    through_enu = enu.geodetic_from_local(enu.local_from_geodetic(want_lat, want_lon, height))
    assert geodesic_error_m(through_enu[0], through_enu[1], want_lat, want_lon).max() < 0.01
    np.testing.assert_allclose(through_enu[2], height, atol=1e-6)
    # ENU against PROJ's own topocentric pipeline (a second, independent path).
    e, n, u = geodesy.geodetic2enu(want_lat, want_lon, height, *vars(enu.origin).values())
    np.testing.assert_allclose(enu.local_from_geodetic(want_lat, want_lon, height),
                               np.column_stack([e, n, u]), atol=1e-6)


def test_the_north_azimuth_is_minus_the_meridian_convergence():
    grid = MeshFrame.projected("EPSG:32632", ODM_OFFSET)
    local = np.array([[300.0, -200.0, 60.0], [-150.0, 400.0, 45.0]])
    lat, lon, _ = grid.geodetic_from_local(local)
    factors = pyproj.Proj("EPSG:32632").get_factors(lon, lat)
    np.testing.assert_allclose(grid.north_azimuth_deg(local),
                               -np.asarray(factors.meridian_convergence), atol=1e-7)
    # 1.2 degrees east of the central meridian at 47.4 N: about -0.88 degrees.
    assert grid.north_azimuth_deg(local)[0] == pytest.approx(-0.88, abs=0.01)
    # A heading in and out again is the same heading.
    compass = np.array([10.0, 359.5])
    yaw = grid.local_headings_deg(compass, local)
    np.testing.assert_allclose(grid.compass_headings_deg(yaw, local), compass, atol=1e-9)
    # In ENU the frame's +y is true north at the origin only: 0.009 degrees per km.
    enu = MeshFrame.enu(GeoOrigin(47.0, 8.0, 400.0))
    azimuth = enu.north_azimuth_deg([[0.0, 0.0, 0.0], [1000.0, 0.0, 0.0]])
    assert azimuth[0] == pytest.approx(0.0, abs=1e-9)
    assert abs(azimuth[1]) == pytest.approx(math.degrees(1000.0 / 6.39e6 * math.tan(
        math.radians(47.0))), rel=0.01)


def test_grid_frame_positions_and_rotations_match_a_direct_conversion():
    """Cameras ENU about a reference -> an ODM grid, against PROJ's pipelines directly."""
    reference = GeoOrigin(47.3712, 10.2, 420.0)  # 1.2 deg east of zone 32's central meridian
    reference_lla = (reference.lat_deg, reference.lon_deg, reference.alt_m)
    frame = MeshFrame.projected("EPSG:32632", ODM_OFFSET)
    utm = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    cameras = [Camera((300.0, -200.0, 60.0), -35.0, 70.0, K, "a"),
               Camera((-150.0, 400.0, 45.0), -90.0, 0.0, K, "b")]
    centers = np.array([c.position_m for c in cameras])
    rotations = np.array([c.rotation_cam_from_world.T for c in cameras])
    grid_centers, grid_rotations = frame.local_from_ecef(*ecef_from_enu(centers, rotations,
                                                                        reference))
    for camera, center, rotation in zip(cameras, grid_centers, grid_rotations, strict=True):
        lat, lon, height = geodesy.enu2geodetic(*camera.position_m, *reference_lla)
        x, y = utm.transform(lon, lat)
        assert center == pytest.approx([x - ODM_OFFSET[0], y - ODM_OFFSET[1], height], abs=1e-6)

        def in_local_enu(vector_w, camera=camera, here=(lat, lon, height)):
            """A direction in the reference's ENU -> the same in ENU at the camera."""
            tip = geodesy.enu2geodetic(*(camera.center_w + 10.0 * vector_w), *reference_lla)
            return np.array(geodesy.geodetic2enu(*tip, *here)) / 10.0

        forward_grid = rotation[:, 2]
        assert forward_grid[2] == pytest.approx(in_local_enu(camera.forward_w)[2], abs=1e-9)
        nadir = camera.pitch_deg < -89.0
        vector_w = -camera.rotation_cam_from_world[1] if nadir else camera.forward_w
        local = in_local_enu(vector_w)[:2]
        east, north = local / np.linalg.norm(local)  # one metre of it, put on the map
        step_lat, step_lon, _ = geodesy.enu2geodetic(east, north, 0.0, lat, lon, height)
        x1, y1 = utm.transform(step_lon, step_lat)
        grid_vector = -rotation[:, 1] if nadir else forward_grid
        got_heading = math.atan2(grid_vector[0], grid_vector[1])
        assert math.remainder(got_heading - math.atan2(x1 - x, y1 - y), 2 * math.pi) == \
            pytest.approx(0.0, abs=1e-7)
    back_centers, back_rotations = frame.ecef_from_local(grid_centers, grid_rotations)
    np.testing.assert_allclose(back_centers, ecef_from_enu(centers, rotations, reference)[0],
                               atol=1e-5)


def test_an_enu_frame_carries_cameras_from_one_origin_to_another_exactly():
    first, second = GeoOrigin(-33.9, 18.4, 10.0), GeoOrigin(-33.901, 18.402, 35.0)
    camera = Camera((120.0, -80.0, 50.0), -50.0, -140.0, K, "c")
    centers, rotations = ecef_from_enu([camera.position_m], [camera.rotation_cam_from_world.T],
                                       first)
    moved_centers, moved_rotations = MeshFrame.enu(second).local_from_ecef(centers, rotations)
    back_centers, back_rotations = MeshFrame.enu(first).local_from_ecef(
        *ecef_from_enu(moved_centers, moved_rotations, second))
    assert back_centers[0] == pytest.approx(camera.position_m, abs=1e-6)
    assert back_rotations[0] == pytest.approx(camera.rotation_cam_from_world.T, abs=1e-12)
    expected = geodesy.geodetic2enu(*geodesy.enu2geodetic(*camera.position_m, -33.9, 18.4,
                                                          10.0), -33.901, 18.402, 35.0)
    assert moved_centers[0] == pytest.approx(expected, abs=1e-6)


def test_map_crs_of_an_enu_frame_is_its_utm_zone():
    assert MeshFrame.enu(GeoOrigin(47.0, 8.5, 400.0)).map_crs == "EPSG:32632"
    assert MeshFrame.enu(GeoOrigin(-33.9, 18.4, 10.0)).map_crs == "EPSG:32734"
    frame = MeshFrame.projected("EPSG:32632+5773", (1.0, 2.0))
    assert (frame.map_crs, frame.height_kind) == ("EPSG:32632", "orthometric")
    assert MeshFrame.projected("EPSG:32632").height_kind == "as given"


def test_ellipsoidal_heights_from_a_geoid_are_refused_without_the_model():
    import warnings

    from pyproj.transformer import TransformerGroup

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # PROJ says which grid is missing
        group = TransformerGroup("EPSG:32632+5773", "EPSG:4979")
    if group.best_available:
        pytest.skip("this machine has PROJ's EGM96 grid")
    frame = MeshFrame.projected("EPSG:32632+5773", ODM_OFFSET)
    with pytest.raises(InputError) as caught:
        frame.ellipsoidal_heights_m([[0.0, 0.0, 400.0]])
    assert caught.value.field == "crs" and "geoid" in caught.value.message


@pytest.mark.parametrize("crs, needle", [
    ("EPSG:99999", "not a CRS PROJ knows"), ("not a crs", "not a CRS PROJ knows"),
    ("EPSG:4326", "geographic"), ("EPSG:4978", "projected"), ("EPSG:2263", "foot"),
    ("", "must be a CRS"),
])
def test_a_crs_that_cannot_be_a_mesh_frame_is_refused(crs, needle):
    with pytest.raises(InputError) as caught:
        MeshFrame.projected(crs)
    assert caught.value.field == "crs" and needle in caught.value.message


def test_frames_check_what_they_are_given():
    with pytest.raises(InputError):
        MeshFrame()
    with pytest.raises(InputError):
        MeshFrame(origin=GeoOrigin(1.0, 2.0, 3.0), crs="EPSG:32632")
    with pytest.raises(InputError):
        MeshFrame(origin=GeoOrigin(1.0, 2.0, 3.0), offset_m=(1.0, 0.0, 0.0))
    assert MeshFrame.projected("epsg:32632", (1, 2)) == MeshFrame(
        crs="EPSG:32632", offset_m=(1.0, 2.0, 0.0))


def test_the_camera_file_records_a_projected_frame(tmp_path):
    import json

    import jsonschema

    from nbvplan.io.cameras import camera_file_schema

    frame = MeshFrame.projected("EPSG:32632", ODM_OFFSET)
    original = CameraFile(K, (CameraRecord(Camera((1.0, 2.0, 30.0), -90.0, 0.0, K, "a"),
                                           "initial"),), frame=frame)
    assert original.origin is None
    path = tmp_path / "cams.json"
    write_camera_file(path, original)
    document = json.loads(path.read_text())
    assert document["frame"] == {"crs": "EPSG:32632", "offset_m": [*ODM_OFFSET, 0.0]}
    jsonschema.validate(document, camera_file_schema())
    assert read_camera_file(path) == original
    document["origin"] = {"lat_deg": 1.0, "lon_deg": 2.0, "alt_m": 3.0}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(document, camera_file_schema())
    path.write_text(json.dumps(document))
    with pytest.raises(InputError, match="not both"):
        read_camera_file(path)
    document.pop("origin")
    document["frame"]["crs"] = "EPSG:4326"
    path.write_text(json.dumps(document))
    with pytest.raises(InputError) as caught:
        read_camera_file(path)
    assert caught.value.field == "frame.crs"


@pytest.mark.parametrize("text, crs", [
    ("WGS84 UTM 32N\n590000 5247000\n1.0 2.0 3.0\n", "EPSG:32632"),
    ("WGS84 UTM 7S\n 400000.5  8800000.25 \n", "EPSG:32707"),
    ("EPSG:32733\n0 0\n", "EPSG:32733"),
    ("+proj=utm +zone=18 +datum=WGS84 +units=m +no_defs\n583000 4507000\n", None),
])
def test_odm_georeference_reads_crs_and_offset(tmp_path, text, crs):
    path = tmp_path / "coords.txt"
    path.write_text(text)
    frame = read_odm_georeference(path)
    offset = [float(v) for v in text.splitlines()[1].split()]
    assert frame.offset_m == (*offset, 0.0)
    if crs is not None:
        assert frame.crs == crs
    else:  # the PROJ string is kept as PROJ reads it: UTM 18N all the same
        assert frame.map_from_local([[0.0, 0.0, 0.0]])[0] == pytest.approx(offset)
        assert pyproj.CRS(frame.crs).equals(pyproj.CRS("EPSG:32618"), ignore_axis_order=True)


@pytest.mark.parametrize("text, field", [
    ("", "file"), ("WGS84 UTM 32N\n", "file"), ("NAD27 State Plane\n0 0\n", "line 1"),
    ("WGS84 UTM 61N\n0 0\n", "line 1"), ("WGS84 UTM 32N\nabc def\n", "line 2"),
    ("WGS84 UTM 32N\n1 nan\n", "line 2"), ("EPSG:4326\n0 0\n", "line 1"),
])
def test_odm_georeference_refuses_what_it_cannot_place(tmp_path, text, field):
    path = tmp_path / "coords.txt"
    path.write_text(text)
    with pytest.raises(InputError) as caught:
        read_odm_georeference(path)
    assert caught.value.source == str(path)
    assert caught.value.field == field


def test_an_odm_project_says_its_crs_in_proj_txt_when_coords_txt_does_not(tmp_path):
    georeferencing = tmp_path / "odm_georeferencing"
    georeferencing.mkdir()
    (georeferencing / "coords.txt").write_text("a custom CRS\n424000 5207000\n")
    (georeferencing / "proj.txt").write_text("+proj=utm +zone=32 +datum=WGS84 +units=m\n")
    (tmp_path / "odm_texturing").mkdir()
    frame = mesh_georeference(tmp_path / "odm_texturing" / "odm_textured_model_geo.obj")
    assert frame.offset_m == (424000.0, 5207000.0, 0.0)
    assert pyproj.CRS(frame.crs).equals(pyproj.CRS("EPSG:32632"), ignore_axis_order=True)


def test_a_prj_beside_a_mesh_gives_its_crs(tmp_path):
    (tmp_path / "scene.prj").write_text(pyproj.CRS("EPSG:32633").to_wkt("WKT1_ESRI"))
    frame = mesh_georeference(tmp_path / "scene.ply")
    assert frame.map_crs == "EPSG:32633" and frame.offset_m == (0.0, 0.0, 0.0)
    assert mesh_georeference(tmp_path / "other.ply") is None
    (tmp_path / "bad.prj").write_text("GEOGCS nonsense")
    with pytest.raises(InputError) as caught:
        mesh_georeference(tmp_path / "bad.ply")
    assert caught.value.source == str(tmp_path / "bad.prj")
