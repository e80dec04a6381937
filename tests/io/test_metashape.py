"""Metashape camera XML: a hand-made export, components, a georeferenced (ECEF) chunk, and
hostile or malformed files."""

import math
import time
import warnings

import numpy as np
import pytest
from camera_formats import assert_same_cameras, pose_of, write_metashape

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_conversion import CameraConversionWarning, SkippedCameraWarning
from nbvplan.io.cameras import GeoOrigin
from nbvplan.io.metashape import read_metashape

K = Intrinsics(6000, 4000, 4200.0, 3012.0, 1990.0)

# Sensor: f 4200 px, principal point 12 px right of and 10 px above the centre, b1 = 20 so
# fx = 4220, fy = 4200 (mean 4210). Camera "nadir": the 4x4 camera-to-chunk matrix of a nadir
# view with image-up north at (1, 2, 3) in component 0, whose transform shifts by (10, 0, 0)
# and scales by 2; the chunk transform then shifts by (0, 0, 100). "loose" was not aligned.
HAND_MADE = """<?xml version="1.0" encoding="UTF-8"?>
<document version="1.5.0">
  <chunk label="Chunk 1" enabled="true">
    <sensors next_id="1">
      <sensor id="0" label="FC6360 (8.8mm)" type="frame">
        <resolution width="6000" height="4000"/>
        <calibration type="frame" class="initial"><f>1</f></calibration>
        <calibration type="frame" class="adjusted">
          <resolution width="6000" height="4000"/>
          <f>4200</f><cx>12</cx><cy>-10</cy><b1>20</b1><k1>-0.1</k1><p1>0.001</p1>
        </calibration>
      </sensor>
    </sensors>
    <components next_id="1" active_id="0">
      <component id="0" label="Component 1">
        <transform><rotation>1 0 0 0 1 0 0 0 1</rotation><translation>10 0 0</translation>
          <scale>2</scale></transform>
      </component>
    </components>
    <cameras next_id="2" next_group_id="1">
      <group id="0" label="flight 1" type="folder">
        <camera id="0" sensor_id="0" component_id="0" label="DJI_0010">
          <transform>1 0 0 1 0 -1 0 2 0 0 -1 3 0 0 0 1</transform>
          <reference x="8.5" y="47.1" z="500" enabled="true"/>
        </camera>
      </group>
      <camera id="1" sensor_id="0" component_id="0" label="loose"/>
    </cameras>
    <reference>LOCAL_CS["Local Coordinates (m)",LOCAL_DATUM["Local Datum",0]]</reference>
    <transform><translation>0 0 100</translation></transform>
  </chunk>
</document>
"""


def test_hand_made_export_gives_the_known_pose(tmp_path):
    path = tmp_path / "cameras.xml"
    path.write_text(HAND_MADE)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        camera_file = read_metashape(path)
    (camera,) = camera_file.all_cameras()
    assert camera.name == "DJI_0010"
    assert camera.position_m == pytest.approx((12.0, 4.0, 106.0))  # 2 * (1, 2, 3) + shifts
    assert (camera.pitch_deg, camera.yaw_deg) == pytest.approx((-90.0, 0.0))
    assert -camera.rotation_cam_from_world[1] == pytest.approx([0, 1, 0])  # image up: north
    assert camera.intrinsics == Intrinsics(6000, 4000, 4210.0, 3012.0, 1990.0)
    assert camera_file.origin is None
    messages = [(w.category, str(w.message)) for w in caught]
    assert (SkippedCameraWarning, f"{path}: camera loose.transform: missing (the camera was "
            "not aligned); skipped") in messages
    assert any(c is CameraConversionWarning and "fx != fy" in m for c, m in messages)
    assert any(c is CameraConversionWarning and "1 sensor: lens distortion" in m
               for c, m in messages)


def test_chunk_similarity_round_trip_with_roll_free_cameras(tmp_path):
    cameras = [Camera((5.0, -3.0, 40.0), -60.0, 135.0, K, "a"),
               Camera((0.0, 0.0, 30.0), -90.0, 0.0, K, "b")]
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    path = write_metashape(tmp_path / "c.xml", [pose_of(c) for c in cameras], chunk_scale=0.25,
                           chunk_rotation=turn, chunk_translation=np.array([7.0, 8.0, 9.0]))
    assert_same_cameras(read_metashape(path).all_cameras(), cameras)


def test_georeferenced_chunk_goes_from_earth_centred_to_enu(tmp_path):
    origin = (46.95, 7.45, 540.0)
    cameras = [Camera((0.0, 0.0, 80.0), -90.0, 0.0, K, "first"),
               Camera((120.0, -60.0, 75.0), -45.0, 90.0, K, "second")]
    path = write_metashape(tmp_path / "geo.xml", [pose_of(c) for c in cameras],
                           ecef_origin=origin)
    given = read_metashape(path, origin=GeoOrigin(*origin))
    assert given.origin == GeoOrigin(*origin)
    assert_same_cameras(given.all_cameras(), cameras, abs_m=1e-5)
    # Without an origin the first camera's position is the origin.
    own = read_metashape(path)
    assert own.origin.lat_deg == pytest.approx(origin[0], abs=1e-9)
    assert own.origin.alt_m == pytest.approx(origin[2] + 80.0, abs=1e-5)
    first, second = own.all_cameras()
    assert first.position_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-5)
    assert second.forward_w == pytest.approx([math.sqrt(0.5), 0, -math.sqrt(0.5)], abs=1e-4)


def test_georeferenced_chunk_with_local_numbers_is_refused(tmp_path):
    path = write_metashape(tmp_path / "bad.xml", [pose_of(Camera((0, 0, 9), -90, 0, K, "a"))])
    path.write_text(path.read_text().replace('LOCAL_CS["Local Coordinates"]',
                                             'GEOGCS["WGS 84"]'))
    with pytest.raises(InputError, match="chunk.reference: georeferenced, but"):
        read_metashape(path)


def test_cameras_of_a_fisheye_sensor_are_skipped(tmp_path):
    path = write_metashape(tmp_path / "f.xml", [pose_of(Camera((0, 0, 9), -90, 0, K, "a"))])
    path.write_text(path.read_text().replace('type="frame">', 'type="fisheye">', 1))
    with pytest.raises(InputError, match="no usable camera"):
        with pytest.warns(SkippedCameraWarning, match="sensor 0.type: 'fisheye' sensors"):
            read_metashape(path)


BOMB = """<?xml version="1.0"?>
<!DOCTYPE document [
  <!ENTITY a "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa">
  <!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">
  <!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">
  <!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">
  <!ENTITY e "&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;">
]>
<document><chunk><sensors/><cameras><camera label="&e;"/></cameras></chunk></document>
"""
EXTERNAL = """<?xml version="1.0"?>
<!DOCTYPE document [<!ENTITY secret SYSTEM "file:///etc/passwd">]>
<document><chunk><cameras><camera label="&secret;"/></cameras></chunk></document>
"""


@pytest.mark.parametrize("text", [BOMB, EXTERNAL], ids=["entity bomb", "external entity"])
def test_hostile_xml_is_refused_at_once(tmp_path, text):
    path = tmp_path / "evil.xml"
    path.write_text(text)
    start = time.perf_counter()
    with pytest.raises(InputError, match="evil.xml: xml: not usable XML"):
        read_metashape(path)
    assert time.perf_counter() - start < 1.0


@pytest.mark.parametrize("text, field", [
    ("<document><chunk>", "xml"), ("<cameras/>", "document.chunk"),
    ("<document><chunk><cameras/></chunk></document>", "chunk.sensors"),
    ('<document><chunk><sensors><sensor id="0"><calibration><f>1</f></calibration>'
     '<resolution width="4" height="3"/></sensor></sensors></chunk></document>', "chunk.cameras"),
])
def test_malformed_exports_name_the_file_and_element(tmp_path, text, field):
    path = tmp_path / "c.xml"
    path.write_text(text)
    with pytest.raises(InputError) as caught:
        read_metashape(path)
    assert (caught.value.source, caught.value.field) == (str(path), field)
