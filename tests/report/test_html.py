"""The report page's structure: valid HTML, nothing loaded from the network, the mesh and every
camera embedded as the viewer reads them, and the browser decimation's face limit."""

import base64
import io
import json
from html.parser import HTMLParser

import numpy as np
import pytest
from conftest import grid_plane
from PIL import Image
from report_fixtures import K, report_inputs

from nbvplan.camera import Camera
from nbvplan.coverage import coverage_colors
from nbvplan.errors import InputError
from nbvplan.report.html import (
    ReportCamera,
    camera_fields,
    decimate_for_browser,
    frustum_points_w,
    markdown_html,
    report_html,
)


class Page(HTMLParser):
    """Every start tag with its attributes, the text of each <script>, the camera table."""

    def __init__(self, text: str):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.scripts: list[tuple[dict, str]] = []
        self.camera_rows: list[list[str]] = []
        self._script: dict | None = None
        self._in_camera_table = False
        self._cell: list[str] | None = None
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        attributes = dict(attrs)
        self.tags.append((tag, attributes))
        if tag == "script":
            self._script = attributes
            self.scripts.append((attributes, ""))
        elif tag == "table" and attributes.get("id") == "nbvplan-cameras":
            self._in_camera_table = True
        elif tag == "tr" and self._in_camera_table and "data-camera" in attributes:
            self.camera_rows.append([])
        elif tag == "td" and self._in_camera_table and self.camera_rows:
            self._cell = []

    def handle_endtag(self, tag):
        if tag == "script":
            self._script = None
        elif tag == "table":
            self._in_camera_table = False
        elif tag == "td" and self._cell is not None:
            self.camera_rows[-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data):
        if self._script is not None:
            attributes, text = self.scripts[-1]
            self.scripts[-1] = (attributes, text + data)
        elif self._cell is not None:
            self._cell.append(data)

    def data(self) -> dict:
        return json.loads(next(text for attributes, text in self.scripts
                               if attributes.get("id") == "nbvplan-data"))


def decoded(text: str, dtype: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(text), dtype=dtype)


@pytest.fixture(scope="module")
def toy_page():
    inputs = report_inputs()
    return inputs, report_html(inputs)


def test_page_parses_and_loads_nothing_from_the_network(toy_page):
    _, text = toy_page
    page = Page(text)
    assert text.startswith("<!DOCTYPE html>")
    assert [t for t, _ in page.tags].count("canvas") == 1
    for tag, attributes in page.tags:
        for name in ("src", "href"):
            value = attributes.get(name)
            if value is not None:
                assert value.startswith("data:"), (tag, name, value[:60])
        assert not (tag == "script" and "src" in attributes)
        assert tag != "link"
    assert "http://" not in text and "https://" not in text
    # The viewer and its data are inlined, and no data ends a <script> early.
    assert text.count("</script>") == 2
    assert "window.nbvplanViewer" in page.scripts[-1][1]


def test_mesh_is_embedded_as_the_viewer_reads_it(toy_page):
    inputs, text = toy_page
    data = Page(text).data()
    n_vertices, n_faces = len(inputs.vertices_m), len(inputs.faces)
    assert data["mesh"]["vertexCount"] == n_vertices and data["mesh"]["faceCount"] == n_faces
    positions = decoded(data["mesh"]["positions"], "<f4").reshape(-1, 3)
    np.testing.assert_allclose(positions + data["centreM"], inputs.vertices_m, atol=1e-5)
    indices = decoded(data["mesh"]["indices"], "<u4").reshape(-1, 3)
    np.testing.assert_array_equal(indices, inputs.faces)
    (view_set,) = data["viewSets"]
    colors = decoded(view_set["colors"], "u1").reshape(-1, 3)
    counts = inputs.view_sets[0].view_counts
    np.testing.assert_array_equal(colors, coverage_colors(counts, int(counts.max()))[:, :3])
    assert len(np.unique(colors, axis=0)) > 2  # some vertices seen by more cameras than others
    route = np.array(view_set["route"]) + data["centreM"]
    np.testing.assert_allclose(route, inputs.view_sets[0].route.waypoints_w, atol=1e-3)


def test_every_camera_is_present_with_its_pose(toy_page):
    inputs, text = toy_page
    page = Page(text)
    data = page.data()
    cameras = [*inputs.initial, *inputs.view_sets[0].planned]
    assert [c["name"] for c in data["cameras"]] == [c.camera.name for c in cameras]
    assert len(page.camera_rows) == len(cameras)
    for report_camera, embedded, row in zip(cameras, data["cameras"], page.camera_rows,
                                            strict=True):
        camera = report_camera.camera
        fields = dict(embedded["fields"])
        for axis, value in zip("xyz", camera.position_m, strict=True):
            assert fields[axis] == f"{value:.2f} m"
        assert fields["pitch"] == f"{camera.pitch_deg:.1f}°"
        assert fields["yaw"] == f"{camera.yaw_deg:.1f}°"
        assert row[0] == camera.name
        assert row[2:7] == [f"{v:.2f}" for v in camera.position_m] + [
            f"{camera.pitch_deg:.1f}", f"{camera.yaw_deg:.1f}"]
        frustum = np.array(embedded["frustum"]) + data["centreM"]
        np.testing.assert_allclose(frustum[0], camera.position_m, atol=1e-3)
        assert embedded["role"] == report_camera.role
    planned = dict(data["cameras"][2]["fields"])
    assert planned["step"] == "1" and planned["fitness"] == "100"
    assert planned["newly seen vertices"] == "50"


def test_renders_are_embedded_as_png(toy_page):
    inputs, text = toy_page
    cameras = Page(text).data()["cameras"]
    assert cameras[0]["render"] is None
    image = Image.open(io.BytesIO(base64.b64decode(cameras[2]["render"])))
    assert image.format == "PNG"
    np.testing.assert_array_equal(np.asarray(image), inputs.view_sets[0].planned[0].render_rgb)


def test_text_from_files_and_names_is_escaped():
    summary = ("# Study: 1 run\n\nCommand: `nbvplan simulate`\n\n| method | N = 0 |\n"
               "|---|---|\n| visibility | 31.0 [31, 31] |\n")
    ranking = "rank,photo,fitness\n1,<b>photo</b>.jpg,3.5\n"
    image = io.BytesIO()
    Image.new("RGB", (4, 3), (10, 20, 30)).save(image, format="PNG")
    inputs = report_inputs(summary_md=summary, ranking_csv=ranking,
                           figures=(("alpha.png", image.getvalue()),),
                           title="</script><script>alert(1)</script>")
    text = report_html(inputs)
    page = Page(text)
    assert text.count("</script>") == 2
    assert "&lt;b&gt;photo&lt;/b&gt;.jpg" in text
    assert "<h3>Study: 1 run</h3>" in text and "<code>nbvplan simulate</code>" in text
    assert "<td>31.0 [31, 31]</td>" in text
    images = [a["src"] for t, a in page.tags if t == "img" and a.get("alt") == "alpha.png"]
    assert base64.b64decode(images[0].split(",", 1)[1]) == image.getvalue()


def test_markdown_shows_unknown_syntax_as_text():
    assert markdown_html("a `b` <i>c</i>") == "<p>a <code>b</code> &lt;i&gt;c&lt;/i&gt;</p>"
    assert markdown_html("odd ` tick") == "<p>odd ` tick</p>"


def test_frustum_of_a_nadir_camera_points_down_with_image_up_north():
    camera = Camera((1.0, 2.0, 10.0), -90.0, 0.0, K)
    points = frustum_points_w(camera, 2.0)
    half_x = 2.0 * (K.width_px / 2) / K.focal_px
    half_y = 2.0 * (K.height_px / 2) / K.focal_px
    np.testing.assert_allclose(points[0], (1.0, 2.0, 10.0))
    # Top-left, top-right, bottom-right, bottom-left: image top is north, image left west.
    expected = [(1 - half_x, 2 + half_y), (1 + half_x, 2 + half_y), (1 + half_x, 2 - half_y),
                (1 - half_x, 2 - half_y)]
    np.testing.assert_allclose(points[1:, :2], expected, atol=1e-9)
    np.testing.assert_allclose(points[1:, 2], 8.0)


@pytest.fixture(scope="module")
def fine_grid():
    vertices, faces = grid_plane(0, 0, 40, 40, 0.25)  # 160 x 160 cells: 51 200 faces
    bumps = np.sin(vertices[:, 0]) * np.cos(vertices[:, 1])
    return vertices + np.column_stack([0 * bumps, 0 * bumps, bumps]), faces


@pytest.mark.parametrize("max_faces", [1, 500, 5000, 51_199])
def test_decimation_keeps_at_most_max_faces(fine_grid, max_faces):
    vertices, faces = fine_grid
    mesh = decimate_for_browser(vertices, faces, max_faces)
    assert len(mesh.faces) <= max_faces
    if max_faces >= 500:  # the smallest cell that fits: close to the limit, not far below
        assert len(mesh.faces) >= 0.5 * max_faces
    assert mesh.cell_m is not None and len(mesh.faces) == len(np.unique(
        np.sort(mesh.faces, axis=1), axis=0))
    kept = mesh.vertex_of_source >= 0
    # Every input vertex moved at most one cell diagonal, and into a vertex that is drawn.
    moved = np.linalg.norm(mesh.vertices_m[mesh.vertex_of_source[kept]] - vertices[kept], axis=1)
    assert np.all(moved <= np.sqrt(3) * mesh.cell_m + 1e-9)
    assert set(np.unique(mesh.faces)) == set(np.unique(mesh.vertex_of_source[kept]))


def test_decimation_keeps_small_meshes_and_averages_values(fine_grid):
    vertices, faces = fine_grid
    kept = decimate_for_browser(vertices, faces, len(faces))
    assert kept.cell_m is None
    np.testing.assert_array_equal(kept.faces, faces)
    mesh = decimate_for_browser(vertices, faces, 2000)
    values = vertices[:, 0]
    means = mesh.vertex_means(values)
    # A merged vertex sits at the mean of its sources, so the mean of their x is its x.
    np.testing.assert_allclose(means, mesh.vertices_m[:, 0], atol=1e-9)


def test_report_of_a_large_mesh_sends_at_most_max_faces(fine_grid):
    vertices, faces = fine_grid
    from nbvplan.scene import Scene

    scene = Scene.from_arrays(vertices, faces)
    text = report_html(report_inputs(scene, max_faces=3000, render=False))
    data = Page(text).data()
    assert data["mesh"]["faceCount"] <= 3000
    assert len(decoded(data["mesh"]["indices"], "<u4")) == 3 * data["mesh"]["faceCount"]
    assert len(decoded(data["viewSets"][0]["colors"], "u1")) == 3 * data["mesh"]["vertexCount"]
    assert "the 3D view shows" in text


def test_inputs_are_checked():
    with pytest.raises(InputError, match="max_faces"):
        decimate_for_browser(np.zeros((3, 3)), np.array([[0, 1, 2]]), 0)
    with pytest.raises(InputError, match="initial_counts"):
        report_inputs(initial_counts=np.zeros(3))
    with pytest.raises(InputError, match="role"):
        ReportCamera(Camera((0, 0, 1), -90, 0, K), "candidate")
    assert camera_fields(ReportCamera(Camera((0, 0, 1), -90, 0, K), "initial"))[0] == (
        "x", "0.00 m")
