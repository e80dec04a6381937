"""The report in a real browser: headless Chromium draws the 3D view (software WebGL through
SwiftShader) and a click on a camera shows its pose.

Needs Chromium (Debian's ``chromium`` package; another binary through ``NBVPLAN_CHROMIUM``) and
the ``playwright`` package, which drives it without downloading a browser of its own. Without
them the tests skip, unless ``NBVPLAN_REQUIRE_BROWSER`` is set (CI sets it): then they fail.
"""

import io
import os
import shutil

import numpy as np
import pytest
from PIL import Image
from report_fixtures import report_inputs

from nbvplan.report.html import report_html

CHROMIUM_ARGS = [
    "--no-sandbox",  # CI containers run as root, where Chromium's sandbox cannot start
    # This machine has no network: background requests would make Chromium hang on start.
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--no-first-run",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",  # WebGL without a GPU
]


def chromium_path() -> str | None:
    """``NBVPLAN_CHROMIUM`` when set (None if it is not a program), else Chromium on the PATH."""
    chosen = os.environ.get("NBVPLAN_CHROMIUM")
    if chosen:
        return shutil.which(chosen)
    return shutil.which("chromium") or shutil.which("chromium-browser")


def missing_browser() -> str | None:
    """Why the browser tests cannot run here, or None when they can."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install playwright)"
    if chromium_path() is None:
        return ("no Chromium found (apt-get install chromium, or set NBVPLAN_CHROMIUM to its "
                "path)")
    return None


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    reason = missing_browser()
    if reason is not None:
        if os.environ.get("NBVPLAN_REQUIRE_BROWSER"):
            pytest.fail(f"NBVPLAN_REQUIRE_BROWSER is set but {reason}")
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    report = tmp_path_factory.mktemp("browser") / "report.html"
    report.write_text(report_html(report_inputs()), encoding="utf-8")
    profile = tmp_path_factory.mktemp("chromium-profile")
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(profile), executable_path=chromium_path(), headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1200, "height": 900})
        try:
            tab = context.new_page()
            errors: list[str] = []
            tab.on("pageerror", lambda error: errors.append(str(error)))
            tab.goto(report.as_uri())
            tab.wait_for_function("window.nbvplanViewer && window.nbvplanViewer.ready",
                                  timeout=20_000)
            assert errors == []
            yield tab
        finally:
            context.close()


def test_the_canvas_draws_the_scene(page):
    shot = np.asarray(Image.open(io.BytesIO(page.locator("#nbvplan-canvas").screenshot()))
                      .convert("RGB"))
    colours, counts = np.unique(shot.reshape(-1, 3), axis=0, return_counts=True)
    # The background alone is one colour; the shaded, coverage-coloured mesh and the cameras
    # add many, and cover a good part of the canvas.
    assert len(colours) > 100, len(colours)
    assert counts.max() < 0.95 * counts.sum(), counts.max() / counts.sum()


def test_clicking_a_camera_shows_its_pose(page):
    inputs = report_inputs()
    names = page.evaluate("window.nbvplanViewer.cameraNames()")
    for camera in (inputs.view_sets[0].planned[1].camera, inputs.initial[0].camera):
        index = names.index(camera.name)
        position = page.evaluate(f"window.nbvplanViewer.cameraScreenPosition({index})")
        assert position["visible"], position
        page.mouse.click(position["x"], position["y"])
        panel = page.inner_text("#nbvplan-info")
        assert camera.name in panel
        for value in camera.position_m:
            assert f"{value:.2f} m" in panel
        assert page.evaluate("window.nbvplanViewer.selectedCamera()") == index


def test_clicking_a_table_row_selects_its_camera(page):
    page.click('#nbvplan-cameras tr[data-camera="2"]')
    assert "nbv_01" in page.inner_text("#nbvplan-info")
    assert page.locator("#nbvplan-info-render").is_visible()  # its render is shown
    assert page.locator('#nbvplan-cameras tr.selected').get_attribute("data-camera") == "2"
