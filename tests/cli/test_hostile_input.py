"""Hostile input through the command line: one line naming the file and the field, exit 2, no
traceback, and no output folder or file left behind."""

import json
import os
import struct

import numpy as np
import pytest
from conftest import FAST, one_line_error, run

HEADER = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
          "property double z\nelement face {faces}\nproperty list uchar int vertex_indices\n"
          "end_header\n")


def binary_ply_cut_short() -> bytes:
    header = (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
              b"property float y\nproperty float z\nelement face 1\n"
              b"property list uchar int vertex_indices\nend_header\n")
    body = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0) + struct.pack("<B3i", 3, 0, 1, 2)
    return header + body[:-7]


HOSTILE_MESHES = {
    "empty file": ("m.ply", b"", "file"),
    "random bytes": ("m.ply", np.random.default_rng(0).bytes(4096), "mesh"),
    "no faces": ("m.ply", (HEADER.format(faces=0) + "0 0 0\n1 0 0\n0 1 0\n").encode(), "faces"),
    "NaN coordinate": ("m.ply", (HEADER.format(faces=1) + "0 0 nan\n1 0 0\n0 1 0\n3 0 1 2\n")
                       .encode(), "vertices"),
    "inf coordinate": ("m.obj", b"v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "vertices"),
    "index out of range": ("m.ply", (HEADER.format(faces=1) + "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n")
                           .encode(), "faces"),
    "truncated binary PLY": ("m.ply", binary_ply_cut_short(), "mesh"),
}


def good_camera_document(cams_path) -> dict:
    return json.loads(cams_path.read_text())


def mutate(change):
    def apply(document):
        change(document)
        return json.dumps(document).encode()
    return apply


HOSTILE_CAMERAS = {
    "empty file": (lambda d: b"", "file"),
    "binary file named .json": (lambda d: bytes(range(256)) * 4, "json"),
    "missing position": (mutate(lambda d: d["cameras"][0].pop("position_m")), "position_m"),
    "missing intrinsics": (mutate(lambda d: d.pop("intrinsics")), "intrinsics"),
    "wrong type": (mutate(lambda d: d["cameras"][1].update(pitch_deg="steep")), "pitch_deg"),
    "NaN yaw": (lambda d: json.dumps(d).replace('"yaw_deg": 0.0', '"yaw_deg": NaN', 1).encode(),
                "yaw_deg"),
    "pitch 400": (mutate(lambda d: d["cameras"][2].update(pitch_deg=400)), "pitch_deg"),
    "duplicate names": (mutate(lambda d: d["cameras"][1].update(name=d["cameras"][0]["name"])),
                        "name"),
    "zero field of view": (mutate(lambda d: d["intrinsics"].update(hfov_deg=0)), "hfov_deg"),
    "a list, not an object": (lambda d: b"[1, 2, 3]", "top level"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE_MESHES))
def test_hostile_meshes(inputs, tmp_path, case):  # noqa: F811
    _, cams = inputs
    name, content, field = HOSTILE_MESHES[case]
    mesh = tmp_path / name
    mesh.write_bytes(content)
    out = tmp_path / "out"
    one_line_error(run("plan", mesh, "--cameras", cams, "--out", out, *FAST), name, field)
    assert not out.exists()
    one_line_error(run("coverage", mesh, "--cameras", cams, "--out", tmp_path / "c.ply"),
                          name, field)
    assert not (tmp_path / "c.ply").exists()


@pytest.mark.parametrize("case", sorted(HOSTILE_CAMERAS))
def test_hostile_camera_files(inputs, tmp_path, case):  # noqa: F811
    mesh, cams = inputs
    make, field = HOSTILE_CAMERAS[case]
    bad = tmp_path / "bad.json"
    bad.write_bytes(make(good_camera_document(cams)))
    out = tmp_path / "out"
    one_line_error(run("plan", mesh, "--cameras", bad, "--out", out, *FAST), "bad.json",
                          field)
    assert not out.exists()
    one_line_error(run("select", mesh, "--cameras", cams, "--candidates", bad, "--out",
                              out), "bad.json", field)
    assert not out.exists()
    one_line_error(run("export", bad, "--format", "qgc", "--out", tmp_path / "m.plan"),
                          "bad.json", field)
    assert not (tmp_path / "m.plan").exists()


def test_unwritable_output_folder(inputs, tmp_path):  # noqa: F811
    mesh, cams = inputs
    # /proc refuses new folders even to root, who may write into any chmod-ed folder.
    one_line_error(run("plan", mesh, "--cameras", cams, "--out", "/proc/nbvplan-out",
                              *FAST), "/proc/nbvplan-out", "--out")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            return  # root: the /proc case above stands for it
        one_line_error(run("plan", mesh, "--cameras", cams, "--out", locked, *FAST),
                              "locked", "--out")
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o700)


BOMB = (b'<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "aaaaaaaaaa">'
        + b"".join(b'<!ENTITY %c "&%c;&%c;&%c;&%c;&%c;&%c;&%c;&%c;&%c;&%c;">'
                   % ((98 + i,) + (97 + i,) * 10) for i in range(8))
        + b']><x:xmpmeta xmlns:x="adobe:ns:meta/">&i;</x:xmpmeta>')
EXTERNAL = (b'<?xml version="1.0"?><!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>'
            b'<x:xmpmeta xmlns:x="adobe:ns:meta/">&e;</x:xmpmeta>')


@pytest.mark.parametrize("xmp", [BOMB, EXTERNAL], ids=["xml-bomb", "external-entity"])
def test_hostile_xmp_in_the_only_photo(inputs, tmp_path, xmp):  # noqa: F811
    from camera_formats import write_dji_jpeg

    mesh, _ = inputs
    photos = tmp_path / "photos"
    photos.mkdir()
    write_dji_jpeg(photos / "DJI_0001.JPG", xmp, gps=(47.0, 8.0, 500.0))
    out = tmp_path / "out"
    result = run("plan", mesh, "--cameras", photos, "--out", out, *FAST)
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    warning, error = lines[0], lines[-1]
    assert "DJI_0001.JPG" in warning and "passwd" not in result.output
    assert error.startswith("error:") and "photos" in error and "Traceback" not in result.output
    assert not out.exists()
