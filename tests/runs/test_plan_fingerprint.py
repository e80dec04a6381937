"""The resume fingerprint is the options tree: each field of ``PlanOptions`` (the planner's
settings and the pose box's nested in it) changed in turn
changes plan.json exactly where the fingerprint holds the field, and resume refuses exactly
those changes. Runs are called directly (no command line), 2 views on the toy forest."""

import dataclasses
import json
import shutil

import numpy as np
import pytest
from conftest import combine, grid_plane, write_toy_inputs

from nbvplan.errors import InputError
from nbvplan.fitness import PriorDiscount
from nbvplan.io.checkpoint import CHECKPOINT_NAME, FILE, options_fields, options_record
from nbvplan.io.frames import GeoOrigin, MeshFrame
from nbvplan.io.prior import parse_ipp
from nbvplan.optimize import EvolutionConfig
from nbvplan.planner_config import PlannerConfig
from nbvplan.planning_scene import CanopyModel
from nbvplan.pose_box import PoseBoxOptions
from nbvplan.runs.coverage import GroundOptions
from nbvplan.runs.inputs import CameraSource, SceneModel, SearchAreaOptions
from nbvplan.runs.plan import DERIVED_FIELDS, NOT_IN_FINGERPRINT, PlanOptions, run_plan
from nbvplan.runs.prior import PriorOptions
from nbvplan.runs.select import SelectOptions
from nbvplan.scene import FaceLabel

ORIGIN = GeoOrigin(47.37, 8.54, 410.0)
ENU = MeshFrame.enu(ORIGIN)


def ipp(x, y):
    """``ipp:LAT,LON`` of a point of the mesh frame."""
    lat, lon, _ = ENU.geodetic_from_local(np.array([[x, y, 0.0]]))
    return f"ipp:{lat[0]:.8f},{lon[0]:.8f}"


def polygon_file(path, x0, y0, x1, y1):
    """A GeoJSON polygon of a mesh-frame rectangle."""
    corners = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0], [x0, y0, 0]], float)
    lat, lon, _ = ENU.geodetic_from_local(corners)
    ring = [[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "area"},
         "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
    return path


def write_tents(path):
    """The toy forest's ground with crowns of four 70 degree faces (the box crowns' walls are
    vertical, dropped by any wall slope): where the slab's wall slope counts."""
    from nbvplan.io.mesh import write_ply

    parts = [(*grid_plane(0, 0, 20, 20, 1.0), FaceLabel.GROUND)]
    for cx, cy in ((5, 5), (15, 5), (5, 15), (14, 14)):
        top = 2.0 + 1.5 * np.tan(np.radians(70.0))
        vertices = np.array([[cx - 1.5, cy - 1.5, 2], [cx + 1.5, cy - 1.5, 2],
                             [cx + 1.5, cy + 1.5, 2], [cx - 1.5, cy + 1.5, 2], [cx, cy, top]])
        faces = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 2, 1], [0, 3, 2]])
        parts.append((vertices, faces, FaceLabel.FOLIAGE))
    vertices, faces, labels = combine(*parts)
    write_ply(path, vertices, faces, face_labels=labels)
    return path


# With a prior weighted by detection, so that the prior's fields and p_view count.
BASE = PlanOptions(views=2, planner=PlannerConfig(evolution=EvolutionConfig(population=6,
                                                                            generations=2)),
                   prior=PriorOptions(prior=ipp(10, 10), prior_rings_m=(3.0, 6.0, 9.0, 15.0)))
SLAB = SceneModel(ground="auto", canopy="slab")


def change(path: str, value, files):
    """``BASE`` with the field at the dotted ``path`` set to ``value`` (a callable: of the
    test's file folder)."""
    value = value(files) if callable(value) else value

    def replace(tree, names):
        head, *rest = names
        inner = value if not rest else replace(getattr(tree, head), rest)
        return dataclasses.replace(tree, **{head: inner})

    return lambda base: replace(base, path.split("."))


def SEGMENTS(files):  # noqa: N802 (a value of VARIANTS, as the constants there)
    """Search segments over the toy forest, so that the segment table's fields are used."""
    return polygon_file(files / "segments.geojson", 0, 0, 20, 20)


# Each field: (the context both runs share, beyond BASE; the changed value).
VARIANTS = {
    "views": (None, 1),
    "planner.fitness": (None, "geometry"),
    # alpha(m) weighs J_v's terms without a prior discounted by detection.
    "planner.weights.threshold": ({"prior": PriorOptions()}, 1.0),
    "planner.weights.slope": ({"prior": PriorOptions()}, 3.0),
    "planner.prior.eps": ({"planner.fitness": "geometry"}, 20.0),
    "planner.segment_epsilon": (None, 0.05),
    "planner.finalists": (None, 1),
    # On a small sample the best of the sampled scores is not always the best exactly.
    "planner.exact_finalists": ({"planner.search_vertices": 20}, 1),
    "planner.evolution.population": (None, 5),
    "planner.evolution.generations": (None, 3),
    "planner.evolution.tournament_size": (None, 2),
    "planner.evolution.crossover_prob": (None, 0.3),
    "planner.evolution.mutation_prob": (None, 0.7),
    "planner.evolution.mutation_gene_prob": (None, 0.4),
    "planner.evolution.mutation_sigma_fraction": (None, 0.2),
    "planner.n_threads": (None, 1),
    "planner.exact": (None, True),
    "planner.search_vertices": (None, 50),
    "planner.table_grid": (None, 8),
    "planner.robust": (None, (1.0, 2.0)),
    "planner.robust_copies": ({"planner.robust": (1.0, 2.0)}, 3),
    "planner.max_gsd_m": (None, 0.11),
    "pose_box.area_m": (None, (2.0, 2.0, 18.0, 18.0)),
    "pose_box.margin_m": (None, 4.0),
    "pose_box.z_range_m": (None, (6.0, 14.0)),
    "pose_box.agl_range_m": (None, (6.0, 16.0)),
    "pose_box.clearance_m": (None, 3.0),
    "pose_box.max_agl_m": (None, 14.0),
    "pose_box.unknown_clearance_m": (None, 2.0),
    "pose_box.column_clearance_m": (None, 1.0),
    "pose_box.pitch_range_deg": (None, (-90.0, -50.0)),
    "search_area.box_m": (None, (0.0, 0.0, 12.0, 20.0)),
    "search_area.path": (None, lambda files: polygon_file(files / "area.geojson", 0, 0, 12, 20)),
    "roi": (None, "ground"),
    "model.ground": (None, "auto"),
    "model.canopy": ({"model.ground": "auto"}, "slab"),
    "model.canopy_model.wall_slope_deg": ({"model": SLAB, "mesh": "tents"}, 80.0),
    "model.canopy_model.crown_base_fraction": ({"model": SLAB}, 0.9),
    "model.canopy_model.min_canopy_m": ({"model": SLAB}, 5.0),
    "camera": (None, "m30t-thermal"),
    "seed": (None, 1),
    "segments": (None, SEGMENTS),
    "ground_cells.cell_m": ({"segments": SEGMENTS}, 1.0),
    "ground_cells.p_view": (None, 0.9),
    "prior.prior": (None, ipp(4, 16)),
    "prior.prior_rings_m": (None, (1.0, 2.0, 4.0, 8.0)),
    "prior.discount": (None, "alpha"),
}


def test_every_field_of_the_tree_has_a_variant():
    assert sorted(VARIANTS) == sorted(options_fields(BASE, DERIVED_FIELDS))
    assert NOT_IN_FINGERPRINT - DERIVED_FIELDS <= set(VARIANTS)


def test_a_derived_field_is_refused_where_given():
    """The planner's prior discount is the prior's (``prior.discount``, ``p_view``): given in
    the planner it would be a second setting of one thing."""
    planner = PlannerConfig(prior_discount=PriorDiscount("alpha"))
    for options in (PlanOptions, SelectOptions):
        with pytest.raises(InputError) as error:
            options(planner=planner)
        assert error.value.field == "planner.prior_discount"
    assert BASE.planner_config().prior_discount == PriorDiscount("detection", 0.5)
    alpha = dataclasses.replace(BASE, prior=dataclasses.replace(BASE.prior, discount="alpha"))
    assert alpha.planner_config().prior_discount.kind == "alpha"


def test_select_leaves_the_search_settings_out_of_its_fingerprint():
    """Brute force reads none of the evolutionary search's settings: a selection resumes
    with other ones; its fitness and resolution rule count."""
    def record(**planner):
        return options_record(SelectOptions(planner=PlannerConfig(**planner)),
                              NOT_IN_FINGERPRINT)

    assert record(exact=True, robust=(1.0, 1.0), search_vertices=9, finalists=2) == record()
    assert "exact" not in record()["planner"] and "n_threads" not in record()["planner"]
    assert record(max_gsd_m=0.05) != record() != record(fitness="geometry")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("toy")
    mesh, cams = write_toy_inputs(folder)
    write_tents(folder / "tents.ply")
    return mesh, CameraSource(cams, origin=ORIGIN), folder


@pytest.fixture(scope="module")
def base_runs(inputs):
    """The plan folder of ``BASE`` in each context, made once."""
    mesh, source, folder = inputs
    runs = {}

    def base_run(context):
        key = json.dumps(context, sort_keys=True, default=repr)
        if key not in runs:
            options, scene = BASE, mesh
            for path, value in (context or {}).items():
                if path == "mesh":  # not a field: the mesh of both runs
                    scene = folder / f"{value}.ply"
                    continue
                options = change(path, value, folder)(options)
            out = folder / f"base_{len(runs)}"
            run_plan(scene, source, options, out)
            runs[key] = (options, out, scene)
        return runs[key]

    return base_run


def check_variant(path, context, value, fingerprinted, inputs, base_runs, tmp_path):
    """The field at ``path`` changed to ``value`` (both runs in ``context``) changes plan.json
    and is refused on resume exactly when ``fingerprinted``; else the resumed run ends with
    the base's plan.json."""
    mesh, source, folder = inputs
    base, base_out, mesh = base_runs(context)
    options = change(path, value, folder)(base)
    assert options != base
    out = tmp_path / "variant"
    run_plan(mesh, source, options, out)
    plan_changed = (out / "plan.json").read_bytes() != (base_out / "plan.json").read_bytes()
    assert plan_changed == fingerprinted, f"{path}: plan.json changed: {plan_changed}"
    # The variant resumed in the base's folder: refused exactly when fingerprinted.
    resumed = tmp_path / "resumed"
    shutil.copytree(base_out, resumed)
    if fingerprinted:
        with pytest.raises(InputError) as error:
            run_plan(mesh, source, options, resumed, resume=True)
        assert error.value.field == "fingerprint"
    else:
        run_plan(mesh, source, options, resumed, resume=True)
        assert (resumed / "plan.json").read_bytes() == (base_out / "plan.json").read_bytes()
    return base_out, out


@pytest.mark.parametrize("path", sorted(VARIANTS))
def test_a_changed_field_changes_the_plan_and_is_refused_exactly_when_fingerprinted(
        path, inputs, base_runs, tmp_path):
    context, value = VARIANTS[path]
    base_out, out = check_variant(path, context, value, path not in NOT_IN_FINGERPRINT, inputs,
                                  base_runs, tmp_path)
    if path == "ground_cells.cell_m":  # used: it changes the segment table, not the plan
        assert (out / "segments.csv").read_bytes() != (base_out / "segments.csv").read_bytes()


NO_PRIOR = PriorOptions()
# Fields of no effect in a configuration (each options class's fingerprint_values): (the
# field, the context, the changed value). They resume, and the plan is the same.
UNUSED_HERE = [
    ("ground_cells.p_view", {"prior": NO_PRIOR}, 0.9),
    ("prior.discount", {"prior": NO_PRIOR}, "alpha"),
    ("ground_cells.p_view", {"prior.discount": "alpha"}, 0.9),
    ("model.canopy_model.wall_slope_deg", {"model.ground": "auto", "mesh": "tents"}, 80.0),
    ("model.canopy_model.min_canopy_m", {"model.ground": "auto"}, 5.0),
]


@pytest.mark.parametrize(("path", "context", "value"), UNUSED_HERE,
                         ids=[f"{p}-{i}" for i, (p, _, _) in enumerate(UNUSED_HERE)])
def test_a_field_of_no_effect_in_its_configuration_resumes(path, context, value, inputs,
                                                           base_runs, tmp_path):
    check_variant(path, context, value, False, inputs, base_runs, tmp_path)


def write_raster_prior(path):
    """A 1 m probability raster over the toy forest and 2 m around it, in its UTM zone."""
    import rasterio
    from rasterio.transform import Affine

    easting, northing = ENU.map_from_local(np.array([[0.0, 20.0, 0.0]]))[0]
    values = np.array([[float(c > 12) + 0.1 for c in range(24)] for _ in range(24)])
    with rasterio.open(path, "w", driver="GTiff", width=24, height=24, count=1,
                       dtype="float64", crs="EPSG:32632", nodata=None,
                       transform=Affine(1.0, 0, easting - 2, 0, -1.0, northing + 2)) as out:
        out.write(values, 1)
    return path


def test_the_same_files_named_otherwise_and_the_same_ipp_typed_otherwise_resume(
        inputs, tmp_path, monkeypatch):
    """Files count by their bytes, not by how their path is spelled; the IPP by its point."""
    mesh, source, folder = inputs
    files = tmp_path / "files"
    files.mkdir()
    polygon_file(files / "area.geojson", 0, 0, 14, 20)
    write_raster_prior(files / "prior.tif")
    shutil.copy(folder / "tents.ply", files / "ground.ply")  # a ground mesh
    monkeypatch.chdir(files)

    def options(spell, prior):
        return dataclasses.replace(
            BASE, search_area=SearchAreaOptions(path=spell("area.geojson")),
            model=SceneModel(ground=str(spell("ground.ply")), canopy="slab"), prior=prior)

    raster = PriorOptions(prior=str(files / "prior.tif"))
    for prior, other_prior in ((raster, PriorOptions(prior="./prior.tif")),
                               (BASE.prior, dataclasses.replace(BASE.prior, prior=BASE.prior.prior
                                                                .replace(":", ": ")
                                                                .replace(",", " , ")))):
        out = tmp_path / f"plan_{prior.is_ipp}"
        run_plan(mesh, source, options(lambda name: files / name, prior), out)
        planned = (out / "plan.json").read_bytes()
        # Relative, and ./ before the name: the same files, resumed (the run is complete).
        for spell in (lambda name: name, lambda name: f"./{name}"):
            run_plan(mesh, source, options(spell, other_prior), out, resume=True)
            assert (out / "plan.json").read_bytes() == planned
        # Another file's bytes are refused.
        polygon_file(files / "area2.geojson", 0, 0, 13, 20)
        with pytest.raises(InputError) as error:
            run_plan(mesh, source, dataclasses.replace(options(str, prior), search_area=(
                SearchAreaOptions(path="area2.geojson"))), out, resume=True)
        assert error.value.field == "fingerprint"


def test_a_checkpoint_of_the_older_format_is_refused_with_one_line(inputs, base_runs, tmp_path):
    mesh, source, _ = inputs
    options, base_out, mesh = base_runs(None)
    old = tmp_path / "old"
    shutil.copytree(base_out, old)
    checkpoint = json.loads((old / CHECKPOINT_NAME).read_text())
    (old / CHECKPOINT_NAME).write_text(json.dumps({**checkpoint, "format": 1}))
    with pytest.raises(InputError) as error:
        run_plan(mesh, source, options, old, resume=True)
    assert error.value.field == "format"
    assert "format 1" in str(error.value) and "\n" not in str(error.value)
    # The base itself resumes (its checkpoint is complete: nothing is planned again).
    run_plan(mesh, source, options, base_out, resume=True)


def test_the_fingerprint_is_every_field_but_the_declared_ones():
    record = BASE.fingerprint_options(16)
    assert record["prior"]["prior"] == {"ipp_deg": list(parse_ipp(BASE.prior.prior))}
    plain = PlanOptions().fingerprint_options(16)
    assert plain["ground_cells"] == {} and "discount" not in plain["prior"]
    assert "canopy_model" not in plain["model"]
    files = PlanOptions(search_area=SearchAreaOptions(path="a.geojson"),
                        model=SceneModel(ground="g.tif"),
                        prior=PriorOptions(prior="p.tif")).fingerprint_options(16)
    assert files["search_area"]["path"] == files["model"]["ground"] == FILE
    assert files["prior"]["prior"] == FILE
    record = dataclasses.replace(BASE, model=SLAB).fingerprint_options(16)
    assert "n_threads" not in record["planner"] and "segments" not in record
    assert "prior_discount" not in record["planner"]
    assert "cell_m" not in record["ground_cells"]
    assert set(record["planner"]["evolution"]) == {f.name for f in
                                                   dataclasses.fields(EvolutionConfig)}
    assert record["planner"]["table_grid"] == 16
    assert set(record["pose_box"]) == {f.name for f in dataclasses.fields(PoseBoxOptions)}
    assert record["model"]["canopy_model"] == dataclasses.asdict(CanopyModel())
    assert record["ground_cells"] == {"p_view": GroundOptions().p_view}
    assert record["search_area"] == dataclasses.asdict(SearchAreaOptions())
