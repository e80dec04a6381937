"""Meshes: PLY round trip to the last bit, trimesh formats, hostile files, coverage colours."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nbvplan.coverage import coverage_colors
from nbvplan.errors import InputError
from nbvplan.io.mesh import load_scene, write_ply
from nbvplan.scene import FaceLabel


def unit_box():
    """8 vertices and 12 triangles of a box from (0, 0, 0) to (2, 3, 4)."""
    box = trimesh.creation.box(extents=(2.0, 3.0, 4.0))
    box.apply_translation((1.0, 1.5, 2.0))
    return box


def grid(n: int = 6, offset=(0.0, 0.0, 0.0), seed: int = 0):
    """An n x n vertex grid with jittered float64 coordinates and its 2 (n-1)^2 triangles."""
    rng = np.random.default_rng(seed)
    gx, gy = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    vertices = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(n * n)])
    vertices += rng.uniform(-0.3, 0.3, vertices.shape)  # digits all the way down
    vertices += np.asarray(offset)
    index = np.arange(n * n).reshape(n, n)
    a, b = index[:-1, :-1].ravel(), index[1:, :-1].ravel()
    c, d = index[1:, 1:].ravel(), index[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return vertices, faces


ASCII_HEADER = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float z\nelement face {faces}\nproperty list uchar int vertex_indices\n"
                "end_header\n")


# --- our PLY writer --------------------------------------------------------------------------


def test_ply_round_trip_keeps_utm_coordinates_to_the_last_bit(tmp_path):
    vertices, faces = grid(offset=(5.0e6 + 0.123456789, 4.2e6 - 0.987654321, 512.25))
    labels = np.resize([FaceLabel.GROUND, FaceLabel.TRUNK, FaceLabel.FOLIAGE, FaceLabel.TARGET],
                       len(faces)).astype(np.uint8)
    path = tmp_path / "utm.ply"
    write_ply(path, vertices, faces, face_labels=labels)
    scene = load_scene(path)
    assert scene.vertices_m.dtype == np.float64
    assert np.array_equal(scene.vertices_m.view(np.uint64), vertices.view(np.uint64))
    assert np.array_equal(scene.faces, faces)
    assert np.array_equal(scene.face_labels, labels)
    assert scene.dropped_faces == 0


def test_ply_header_and_layout(tmp_path):
    vertices, faces = grid(3)
    path = tmp_path / "mesh.ply"
    write_ply(path, vertices, faces, face_labels=np.ones(len(faces), int),
              vertex_colors=np.zeros((len(vertices), 3), np.uint8),
              vertex_scalars={"camera_count": np.arange(len(vertices))})
    data = path.read_bytes()
    header, body = data.split(b"end_header\n", 1)
    lines = header.decode("ascii").splitlines()
    assert lines[:2] == ["ply", "format binary_little_endian 1.0"]
    assert [line for line in lines if line.startswith("property")] == [
        "property double x", "property double y", "property double z",
        "property uchar red", "property uchar green", "property uchar blue",
        "property float camera_count",
        "property list uchar int vertex_indices", "property uchar label"]
    assert len(body) == len(vertices) * (3 * 8 + 3 + 4) + len(faces) * (1 + 3 * 4 + 1)


def test_trimesh_reads_our_colours_and_scalars(tmp_path):
    vertices, faces = grid(4)
    counts = np.arange(len(vertices)) % 5
    colors = coverage_colors(counts)
    path = tmp_path / "coverage.ply"
    write_ply(path, vertices, faces, vertex_colors=colors,
              vertex_scalars={"camera_count": counts, "score": counts * 0.5})
    mesh = trimesh.load(path, process=False)
    assert np.array_equal(mesh.visual.vertex_colors, colors)
    raw = mesh.metadata["_ply_raw"]["vertex"]["data"]
    assert raw["camera_count"].dtype == np.float32
    assert np.array_equal(raw["camera_count"], counts.astype(np.float32))
    assert np.array_equal(raw["score"], (counts * 0.5).astype(np.float32))
    rgb = tmp_path / "rgb.ply"
    write_ply(rgb, vertices, faces, vertex_colors=colors[:, :3])
    assert np.array_equal(trimesh.load(rgb, process=False).visual.vertex_colors, colors)


def test_ply_without_labels_loads_without_labels(tmp_path):
    vertices, faces = grid(3)
    path = tmp_path / "plain.ply"
    write_ply(path, vertices, faces)
    assert load_scene(path).face_labels is None


def test_ascii_ply_with_labels(tmp_path):
    path = tmp_path / "ascii.ply"
    path.write_text(ASCII_HEADER.format(faces=1).replace(
        "vertex_indices\n", "vertex_indices\nproperty int label\n")
        + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2 4\n")
    assert load_scene(path).face_labels.tolist() == [FaceLabel.TARGET]


BAD_WRITES = [
    ({"vertices_m": np.zeros((4, 2))}, "vertices_m"),
    ({"vertices_m": [["a", "b", "c"]] * 4}, "vertices_m"),
    ({"vertices_m": np.full((4, 3), np.nan)}, "vertices_m"),
    ({"faces": [[0, 1, 4]]}, "faces"),
    ({"faces": [[0, 1, -1]]}, "faces"),
    ({"faces": [[0, 1, 2, 3]]}, "faces"),
    ({"faces": [[0.0, 1.0, 2.0]]}, "faces"),
    ({"face_labels": [1, 2]}, "face_labels"),
    ({"face_labels": [256]}, "face_labels"),
    ({"vertex_colors": np.zeros((3, 3), np.uint8)}, "vertex_colors"),
    ({"vertex_colors": np.full((4, 3), 300)}, "vertex_colors"),
    ({"vertex_colors": np.zeros((4, 3), float)}, "vertex_colors"),
    ({"vertex_scalars": {"camera count": np.zeros(4)}}, "vertex_scalars.camera count"),
    ({"vertex_scalars": {"red": np.zeros(4)}}, "vertex_scalars.red"),
    ({"vertex_scalars": {"count": np.zeros(3)}}, "vertex_scalars.count"),
    ({"vertex_scalars": {"count": np.full(4, 1e39)}}, "vertex_scalars.count"),
]


@pytest.mark.parametrize(("override", "field"), BAD_WRITES)
def test_write_ply_validates_its_arguments(tmp_path, override, field):
    arguments = {"vertices_m": np.eye(4, 3), "faces": [[0, 1, 2]]} | override
    path = tmp_path / "bad.ply"
    with pytest.raises(InputError) as info:
        write_ply(path, arguments.pop("vertices_m"), arguments.pop("faces"), **arguments)
    assert (info.value.source, info.value.field) == (str(path), field)
    assert list(tmp_path.iterdir()) == []


def test_write_ply_into_a_missing_folder(tmp_path):
    with pytest.raises(InputError) as info:
        write_ply(tmp_path / "no" / "mesh.ply", np.eye(3), [[0, 1, 2]])
    assert info.value.field == "file"


# --- trimesh formats -------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".glb", ".ply"])
def test_formats_written_by_trimesh_load(tmp_path, suffix):
    box = unit_box()
    path = tmp_path / f"box{suffix}"
    box.export(path)
    scene = load_scene(path)
    assert scene.n_faces == 12
    assert scene.face_labels is None
    np.testing.assert_allclose(scene.bounds_m, [[0, 0, 0], [2, 3, 4]], atol=1e-6)
    if suffix != ".stl":  # STL stores triangle corners, not shared vertices
        np.testing.assert_allclose(scene.vertices_m, box.vertices, atol=1e-6)
        assert np.array_equal(scene.faces, box.faces)


def test_uppercase_suffix(tmp_path):
    path = tmp_path / "BOX.OBJ"
    unit_box().export(path, file_type="obj")
    assert load_scene(path).n_faces == 12


def test_glb_with_several_meshes_is_baked_into_one(tmp_path):
    scene = trimesh.Scene()
    box = unit_box()
    scene.add_geometry(box, node_name="a")
    scene.add_geometry(box, node_name="b",
                       transform=trimesh.transformations.translation_matrix((10, 0, 0)))
    scene.add_geometry(trimesh.creation.icosphere(subdivisions=1), node_name="c",
                       transform=trimesh.transformations.translation_matrix((0, 0, -5)))
    path = tmp_path / "forest.glb"
    scene.export(path)
    loaded = load_scene(path)
    assert loaded.n_faces == 12 + 12 + 80
    np.testing.assert_allclose(loaded.bounds_m, [[-1, -1, -6], [12, 3, 4]], atol=1e-6)


# --- hostile files ---------------------------------------------------------------------------


def truncated_ply(tmp_path):
    vertices, faces = grid(4)
    write_ply(tmp_path / "whole.ply", vertices, faces)
    return (tmp_path / "whole.ply").read_bytes()[:-7]


HOSTILE = [
    # (id, file name, content, field)
    ("empty-ply", "m.ply", b"", "file"),
    ("empty-obj", "m.obj", b"", "file"),
    ("empty-stl", "m.stl", b"", "file"),
    ("empty-glb", "m.glb", b"", "file"),
    ("random-ply", "m.ply", np.random.default_rng(1).bytes(2000), "mesh"),
    ("random-obj", "m.obj", np.random.default_rng(2).bytes(2000), "mesh"),
    ("random-stl", "m.stl", np.random.default_rng(3).bytes(2000), "mesh"),
    ("random-glb", "m.glb", np.random.default_rng(4).bytes(2000), "mesh"),
    ("text-as-glb", "m.glb", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "mesh"),
    ("header-only-ply", "m.ply", ASCII_HEADER.format(faces=1).encode(), "mesh"),
    ("truncated-ascii-ply", "m.ply",
     (ASCII_HEADER.format(faces=2) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").encode(), "mesh"),
    ("ply-claims-1e12-vertices", "m.ply",
     ASCII_HEADER.replace("vertex 3", "vertex 1000000000000").format(faces=0).encode(), "mesh"),
    ("point-cloud-ply", "m.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
     b"property float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n", "faces"),
    ("point-cloud-obj", "m.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "faces"),
    ("comments-only-obj", "m.obj", b"# nothing here\n", "faces"),
    ("ply-no-faces", "m.ply", (ASCII_HEADER.format(faces=0) + "0 0 0\n1 0 0\n0 1 0\n").encode(),
     "faces"),
    ("nan-ply", "m.ply", (ASCII_HEADER.format(faces=1) + "0 0 nan\n1 0 0\n0 1 0\n3 0 1 2\n")
     .encode(), "vertices"),
    ("inf-obj", "m.obj", b"v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "vertices"),
    ("out-of-range-ply", "m.ply",
     (ASCII_HEADER.format(faces=1) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n").encode(), "faces"),
    ("out-of-range-obj", "m.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "mesh"),
    ("degenerate-only", "m.ply",
     (ASCII_HEADER.format(faces=1) + "0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n").encode(), "faces"),
    ("bad-label-value", "m.ply", (ASCII_HEADER.format(faces=1).replace(
        "vertex_indices\n", "vertex_indices\nproperty uchar label\n")
        + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2 9\n").encode(), "face_labels"),
    ("float-label", "m.ply", (ASCII_HEADER.format(faces=1).replace(
        "vertex_indices\n", "vertex_indices\nproperty float label\n")
        + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2 1.5\n").encode(), "face_labels"),
    ("labelled-quad", "m.ply", (ASCII_HEADER.replace("vertex 3", "vertex 4").format(faces=1)
                                .replace("vertex_indices\n",
                                         "vertex_indices\nproperty uchar label\n")
                                + "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 1\n").encode(),
     "face_labels"),
    ("unknown-suffix", "m.fbx", b"Kaydara FBX Binary", "suffix"),
    ("no-suffix", "mesh", b"ply\n", "suffix"),
]


@pytest.mark.parametrize(("name", "content", "field"), [case[1:] for case in HOSTILE],
                         ids=[case[0] for case in HOSTILE])
def test_hostile_meshes_are_input_errors(tmp_path, name, content, field):
    path = tmp_path / name
    path.write_bytes(content)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(InputError) as info:
            load_scene(path)
    error = info.value
    assert (error.source, error.field) == (str(path), field), error
    assert str(path) in str(error) and field in str(error)
    assert "\n" not in str(error)


def test_truncated_binary_ply(tmp_path):
    path = tmp_path / "cut.ply"
    path.write_bytes(truncated_ply(tmp_path))
    with pytest.raises(InputError) as info:
        load_scene(path)
    assert info.value.field == "mesh"


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(InputError) as info:
        load_scene(tmp_path / "missing.ply")
    assert info.value.field == "file" and "missing.ply" in str(info.value)
    (tmp_path / "folder.obj").mkdir()
    with pytest.raises(InputError) as info:
        load_scene(tmp_path / "folder.obj")
    assert info.value.field == "file"


# --- fuzz ------------------------------------------------------------------------------------

FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


def load_or_input_error(path):
    """Load; any exception other than InputError fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return load_scene(path)
        except InputError as error:
            assert str(path) in str(error) and "\n" not in str(error)
            return None


@FUZZ
@given(data=st.binary(max_size=1024), suffix=st.sampled_from([".ply", ".obj", ".stl", ".glb"]))
def test_fuzz_arbitrary_bytes(tmp_path, data, suffix):
    path = tmp_path / f"fuzz{suffix}"
    path.write_bytes(data)
    load_or_input_error(path)


@FUZZ
@given(text=st.lists(st.sampled_from(["v 0 0 0", "v 1 0 0", "v 0 1 0", "v 1e308 -1e308 0",
                                      "v nan 0 0", "f 1 2 3", "f 1 2 4", "f -1 -2 -3",
                                      "f 1/1 2/2 3/3", "f 0 1 2", "vt 0 0", "vn 0 0 1",
                                      "o part", "usemtl x", "f 1 2", "f 1 2 3 4", "v 1 2"]),
                     max_size=12),
       suffix=st.sampled_from([".obj", ".stl"]))
def test_fuzz_text_meshes(tmp_path, text, suffix):
    path = tmp_path / f"fuzz{suffix}"
    path.write_text("\n".join(text) + "\n")
    load_or_input_error(path)


@pytest.fixture(scope="module")
def valid_ply(tmp_path_factory) -> bytes:
    vertices, faces = grid(3, offset=(5e6, 5e6, 0.0))
    path = tmp_path_factory.mktemp("ply") / "valid.ply"
    write_ply(path, vertices, faces, face_labels=np.ones(len(faces), int),
              vertex_colors=coverage_colors(np.arange(len(vertices))))
    return path.read_bytes()


@FUZZ
@given(edits=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)),
                      min_size=1, max_size=8),
       cut=st.integers(0, 64))
def test_fuzz_mutated_ply(tmp_path, valid_ply, edits, cut):
    data = bytearray(valid_ply)
    for position, value in edits:
        data[position % len(data)] = value
    path = tmp_path / "fuzz.ply"
    path.write_bytes(bytes(data[:len(data) - cut]))
    load_or_input_error(path)
