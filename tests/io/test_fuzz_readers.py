"""Property-based fuzz of every camera-source reader, the ODM geo-reference, search segments
(GeoJSON, KML), checkpoints and study results: arbitrary bytes and mutated valid files give a
camera file (or a clean result) or our InputError, never another exception, a hang or a Python
warning turned error."""

import json
import tempfile
import warnings
from pathlib import Path

import pytest
from camera_formats import (
    dji_attributes,
    dji_xmp,
    pose_of,
    write_colmap_binary,
    write_colmap_text,
    write_dji_jpeg,
    write_metashape,
    write_nerf,
    write_opensfm,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nbvplan.camera import Camera, Intrinsics
from nbvplan.errors import InputError
from nbvplan.io.camera_sources import read_cameras
from nbvplan.io.checkpoint import read_checkpoint, write_checkpoint
from nbvplan.io.frames import MeshFrame, read_odm_georeference
from nbvplan.io.gis import read_segments
from nbvplan.io.study_file import read_results_json
from nbvplan.sim.study import StudyConfig

K = Intrinsics.from_hfov(64, 48, 70.0)
CAMERAS = [Camera((3.0, 4.0, 30.0), -90.0, 10.0, K, "a"),
           Camera((-5.0, 2.0, 25.0), -40.0, 250.0, K, "b")]
FUZZ = settings(max_examples=40, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
EDITS = st.lists(st.tuples(st.integers(0, 1 << 16), st.integers(0, 255)), min_size=1,
                 max_size=8)


def valid_sources(folder: Path) -> dict[str, Path]:
    """One valid file of every format, in ``folder``; name -> the file the fuzz mutates."""
    poses = [pose_of(c) for c in CAMERAS]
    text_model, binary_model = folder / "colmap_txt", folder / "colmap_bin"
    text_model.mkdir()
    binary_model.mkdir()
    write_colmap_text(text_model, poses)
    write_colmap_binary(binary_model, poses)
    photos = folder / "photos"
    photos.mkdir()
    write_dji_jpeg(photos / "DJI_0001.JPG", dji_xmp(dji_attributes(
        47.0, 8.0, 500.0, -45.0, 90.0, CalibratedFocalLength="45.7",
        CalibratedOpticalCenterX="32", CalibratedOpticalCenterY="24")), gps=(47.0, 8.0, 500.0))
    (folder / "odm_georeferencing").mkdir()
    coords = folder / "odm_georeferencing" / "coords.txt"
    coords.write_text("WGS84 UTM 32N\n466000 5205000\n")
    return {
        "colmap-text": text_model / "images.txt",
        "colmap-binary": binary_model / "images.bin",
        "opensfm": write_opensfm(folder / "reconstruction.json", poses),
        "metashape": write_metashape(folder / "cameras.xml", poses),
        "nerf": write_nerf(folder / "transforms.json", poses),
        "dji": photos / "DJI_0001.JPG",
        "odm-coords": coords,
        "segments-geojson": _write(folder / "segments.geojson", json.dumps({
            "type": "FeatureCollection", "features": [{
                "type": "Feature", "properties": {"title": "A"}, "geometry": {
                    "type": "Polygon", "coordinates": [SEGMENT_RING]}}]})),
        "segments-kml": _write(folder / "segments.kml", (
            '<?xml version="1.0" encoding="UTF-8"?><kml xmlns="http://www.opengis.net/kml/2.2">'
            "<Document><Placemark><name>A</name><Polygon><outerBoundaryIs><LinearRing>"
            "<coordinates>" + " ".join(f"{x},{y},0" for x, y in SEGMENT_RING)
            + "</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>"
            "</Document></kml>")),
    }


SEGMENT_RING = [[8.0, 47.0], [8.001, 47.0], [8.001, 47.001], [8.0, 47.001], [8.0, 47.0]]
GRID = MeshFrame.projected("EPSG:32632", (466000.0, 5205000.0))


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def read_any(kind: str, path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            if kind == "odm-coords":
                read_odm_georeference(path)
            elif kind.startswith("segments"):
                read_segments(path, GRID)
            elif kind == "dji":
                read_cameras(path.parent)
            elif kind.startswith("colmap"):
                read_cameras(path.parent)
            else:
                read_cameras(path)
        except InputError:
            pass


KINDS = ["colmap-text", "colmap-binary", "opensfm", "metashape", "nerf", "dji", "odm-coords",
         "segments-geojson", "segments-kml"]


@pytest.mark.parametrize("kind", KINDS)
def test_valid_fixtures_read(kind, tmp_path):
    path = valid_sources(tmp_path)[kind]
    if kind == "odm-coords":
        assert read_odm_georeference(path) is not None
        return
    if kind.startswith("segments"):
        assert read_segments(path, GRID)[0].name == "A"
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cameras = read_cameras(path.parent if kind in ("dji", "colmap-text", "colmap-binary")
                               else path)
    assert len(cameras.cameras) >= 1


@pytest.mark.parametrize("kind", KINDS)
@FUZZ
@given(data=st.binary(max_size=2048))
def test_fuzz_arbitrary_bytes(kind, data):
    with tempfile.TemporaryDirectory() as folder:
        path = valid_sources(Path(folder))[kind]
        path.write_bytes(data)
        read_any(kind, path)


@pytest.mark.parametrize("kind", KINDS)
@FUZZ
@given(edits=EDITS, cut=st.one_of(st.none(), st.integers(0, 4096)))
def test_fuzz_mutated_valid_files(kind, edits, cut):
    with tempfile.TemporaryDirectory() as folder:
        path = valid_sources(Path(folder))[kind]
        data = bytearray(path.read_bytes())
        for position, value in edits:
            data[position % len(data)] = value
        path.write_bytes(bytes(data[:cut] if cut is not None else data))
        read_any(kind, path)


@FUZZ
@given(data=st.binary(max_size=1024), as_text=st.booleans())
def test_fuzz_checkpoint_and_results(data, as_text):
    config = StudyConfig(runs=1, views=1)
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        write_checkpoint(folder, "plan", "f" * 64, {"views": ["nbv_01"]}, complete=False)
        checkpoint = folder / "checkpoint.json"
        if as_text:  # a valid checkpoint with its JSON values replaced by fuzz
            payload = json.loads(checkpoint.read_text())
            payload["state"] = data.decode("latin-1")
            checkpoint.write_text(json.dumps(payload))
        else:
            checkpoint.write_bytes(data)
        (folder / "results.json").write_bytes(data)
        for read in (lambda: read_checkpoint(folder, "plan", "f" * 64),
                     lambda: read_results_json(folder / "results.json", config)):
            try:
                read()
            except InputError:
                pass
