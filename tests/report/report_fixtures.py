"""Report inputs the page tests and the browser test share."""

import numpy as np
from conftest import toy_forest

from nbvplan.camera import Camera, Intrinsics
from nbvplan.coverage import view_counts
from nbvplan.flight import plan_route
from nbvplan.report.html import ReportCamera, ReportInputs, ViewSet

K = Intrinsics.from_hfov(160, 120, 70.0)


def report_inputs(scene=None, max_faces=150_000, render=True, **overrides) -> ReportInputs:
    """Two nadir initial cameras and two planned oblique views over the toy forest."""
    scene = toy_forest() if scene is None else scene
    initial_cameras = [Camera((5.0, 5.0, 15.0), -90.0, 0.0, K, name="init_0"),
                       Camera((15.0, 15.0, 15.0), -90.0, 0.0, K, name="init_1")]
    planned_cameras = [Camera((-4.0, 10.0, 9.0), -35.0, 90.0, K, name="nbv_01"),
                       Camera((24.0, 10.0, 9.0), -35.0, 270.0, K, name="nbv_02")]
    image = np.zeros((6, 8, 3), dtype=np.uint8)
    image[:, :4] = (200, 30, 30)
    initial = tuple(ReportCamera(c, "initial") for c in initial_cameras)
    planned = tuple(ReportCamera(c, "planned", step=i + 1, fitness=100.0 - i,
                                 n_newly_seen=50 - i, render_rgb=image if render else None)
                    for i, c in enumerate(planned_cameras))
    route = plan_route([c.name for c in planned_cameras],
                       np.array([c.position_m for c in planned_cameras]), np.ones(2),
                       np.random.default_rng(0))
    fields = dict(
        title="toy report", source="toy/", vertices_m=scene.vertices_m, faces=scene.faces,
        initial=initial, initial_counts=view_counts(scene, initial_cameras),
        view_sets=(ViewSet("plan", planned, view_counts(scene, initial_cameras
                                                        + planned_cameras), route),),
        ground_vertex_ids=np.arange(10), max_faces=max_faces)
    fields.update(overrides)
    return ReportInputs(**fields)
