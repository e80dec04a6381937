"""Each run called directly, without the command line: it reads, computes, writes and returns
what it did, and bad input is an InputError that names the field (never an option)."""

import json

import pytest
from conftest import write_toy_inputs

from nbvplan.errors import InputError
from nbvplan.io.cameras import read_camera_file
from nbvplan.io.frames import GeoOrigin
from nbvplan.optimize import EvolutionConfig
from nbvplan.planner_config import PlannerConfig
from nbvplan.pose_box import PoseBoxOptions
from nbvplan.runs.coverage import CoverageOptions, run_coverage
from nbvplan.runs.export import ExportOptions, run_export
from nbvplan.runs.inputs import CameraSource, SceneModel, SearchAreaOptions
from nbvplan.runs.plan import PlanOptions, run_plan
from nbvplan.runs.prior import PriorOptions
from nbvplan.runs.report import run_report
from nbvplan.runs.select import SelectOptions, run_select
from nbvplan.runs.study import run_study_folder
from nbvplan.sim.study import StudyConfig

ORIGIN = GeoOrigin(47.37, 8.54, 410.0)
SMALL = EvolutionConfig(population=6, generations=1)


def no_option_named(error: InputError):
    """Neither the source nor the field of a run's error is a command-line option."""
    assert not error.source.startswith("--") and not error.field.startswith("--"), error


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    folder = tmp_path_factory.mktemp("toy")
    mesh, cams = write_toy_inputs(folder)
    return mesh, CameraSource(cams, origin=ORIGIN), folder


@pytest.fixture(scope="module")
def planned(toy):
    mesh, source, folder = toy
    return run_plan(mesh, source, PlanOptions(views=2, planner=PlannerConfig(evolution=SMALL)),
                    folder / "plan")


def test_plan_writes_its_views_and_returns_them(planned):
    assert len(planned.plan.views) == 2
    assert planned.out_dir / "plan.json" in planned.written
    records = read_camera_file(planned.out_dir / "plan.json").cameras
    assert [r.camera.name for r in records if r.role == "planned"] == ["nbv_01", "nbv_02"]


def test_select_picks_from_the_candidates(toy, planned, tmp_path):
    mesh, source, _ = toy
    candidates = CameraSource(planned.out_dir / "plan.json")
    initial = CameraSource(source.path)
    run = run_select(mesh, initial, candidates, SelectOptions(views=1), tmp_path / "sel")
    assert len(run.plan.views) == 1 and run.seen_share_selected >= run.seen_share_initial
    assert (tmp_path / "sel" / "ranking.csv").is_file()


def test_coverage_writes_the_layer_its_suffix_names(toy, tmp_path):
    mesh, source, _ = toy
    run = run_coverage(mesh, source, tmp_path / "c.ply", CoverageOptions())
    assert run.written[0] == tmp_path / "c.ply" and (tmp_path / "c.ply").is_file()


def test_export_and_report_of_the_plan(toy, planned, tmp_path):
    mesh, _, _ = toy
    run = run_export(planned.out_dir / "plan.json", tmp_path / "m.plan",
                     ExportOptions(fmt="qgc", home_m=(10.0, 10.0, 0.0)))
    assert (tmp_path / "m.plan").is_file() and run.route.order
    report = run_report(planned.out_dir, tmp_path / "r.html", mesh)
    assert report.n_views == 2 and (tmp_path / "r.html").is_file()


def test_a_tiny_study(tmp_path):
    config = StudyConfig(runs=1, views=1, methods=("random", "visibility"), models=("truth",),
                         planner=PlannerConfig(evolution=EvolutionConfig(population=4,
                                                                         generations=0)),
                         seed=0)
    run = run_study_folder(config, tmp_path / "s")
    results = json.loads((tmp_path / "s" / "results.json").read_text())
    assert len(results["runs"]) == 1 and run.summary_md


def field_error(call) -> InputError:
    with pytest.raises(InputError) as error:
        call()
    no_option_named(error.value)
    return error.value


def test_runs_name_fields_not_options(toy, planned, tmp_path):
    mesh, source, folder = toy
    plan_json = planned.out_dir / "plan.json"
    # export: a take-off point of x, y needs a mesh; a folder is no mission file
    assert field_error(lambda: run_export(plan_json, tmp_path / "m.plan",
                                          ExportOptions(fmt="qgc", home_m=(1.0, 1.0)))
                       ).field == "home_m"
    assert field_error(lambda: run_export(plan_json, tmp_path, ExportOptions(fmt="qgc"))
                       ).field == "out"
    # report: a plan folder does not record its mesh
    assert field_error(lambda: run_report(planned.out_dir, tmp_path / "r.html")).field == "mesh"
    # coverage: an output kind it does not write
    assert field_error(lambda: run_coverage(mesh, source, tmp_path / "c.txt", CoverageOptions())
                       ).field == "out"
    # plan: resume without a checkpoint, a missing ground file, an area holding no vertex
    assert field_error(lambda: run_plan(mesh, source, PlanOptions(views=1), tmp_path / "empty",
                                        resume=True)).field == "resume"
    missing = PlanOptions(views=1, model=SceneModel(ground=str(folder / "missing.tif")))
    assert field_error(lambda: run_plan(mesh, source, missing, tmp_path / "p")).field == "ground"
    far = PlanOptions(views=1, search_area=SearchAreaOptions(box_m=(100, 100, 110, 110)))
    assert field_error(lambda: run_plan(mesh, source, far, tmp_path / "p")).field == "search_area"
    # a prior about a point needs the mesh frame
    prior = PlanOptions(views=1, prior=PriorOptions(prior="ipp:47.37,8.54",
                                                   prior_rings_m=(1.0, 2.0, 3.0, 4.0)))
    error = field_error(lambda: run_plan(mesh, CameraSource(source.path), prior, tmp_path / "p"))
    assert error.field == "prior"


def test_the_command_line_names_the_option_of_a_runs_field(toy, planned, tmp_path):
    from conftest import one_line_error, run

    mesh, _, _ = toy
    one_line_error(run("export", planned.out_dir / "plan.json", "--format", "qgc", "--out",
                       tmp_path / "m.plan", "--home", "1,1"), "--home", "--mesh")
    one_line_error(run("report", planned.out_dir, "--out", tmp_path / "r.html"), "--mesh")
    # a pose box off the mesh: the run's area_m is --area
    one_line_error(run("plan", mesh, "--cameras", toy[1].path, "--origin", "47.37,8.54,410",
                       "--views", 1, "--out", tmp_path / "far", "--area", "100,100,110,110"),
                   "--area")


def test_a_runs_messages_name_fields_and_the_command_line_names_their_options(toy, planned,
                                                                               tmp_path):
    """A run's message names what to give as a field (in backquotes), never as an option;
    the command line shows the same message with each field named as its option."""
    from conftest import one_line_error, run

    mesh, source, folder = toy
    plan_json = planned.out_dir / "plan.json"

    def message(call) -> str:
        error = field_error(call)
        assert "--" not in error.message, error
        return error.message

    cases = [
        # a take-off point of x, y needs the mesh
        (lambda: run_export(plan_json, tmp_path / "m.plan",
                            ExportOptions(fmt="qgc", home_m=(1.0, 1.0))), "`mesh`",
         ("export", plan_json, "--format", "qgc", "--out", tmp_path / "m.plan", "--home",
          "1,1"), ("--home", "give --mesh, or X,Y,Z")),
        # simultaneous sorties need a home per drone
        (lambda: ExportOptions(fmt="qgc", drones=2, sorties="simultaneous"), "`homes_m`",
         ("export", plan_json, "--format", "qgc", "--drones", 2, "--sorties", "simultaneous",
          "--out", tmp_path / "d"), ("give --home:", "(--sorties sequential)")),
        # resume without a checkpoint
        (lambda: run_plan(mesh, source, PlanOptions(views=1), tmp_path / "empty",
                          resume=True), "`resume`",
         ("plan", mesh, "--cameras", source.path, "--origin", "47.37,8.54,410", "--views", 1,
          "--out", tmp_path / "empty", "--resume"), ("--resume", "run without --resume")),
        # a height band given twice
        (lambda: PoseBoxOptions(z_range_m=(2.0, 5.0), agl_range_m=(2.0, 5.0)), "`z_range_m`",
         ("plan", mesh, "--cameras", source.path, "--out", tmp_path / "p", "--z-range", "2,5",
          "--agl-range", "2,5"), ("give --z-range or --agl-range, not both",)),
        # the slab canopy needs a ground model
        (lambda: SceneModel(canopy="slab"), "`ground`",
         ("plan", mesh, "--cameras", source.path, "--out", tmp_path / "p", "--canopy", "slab"),
         ("--canopy", "give --ground auto")),
        # rings without a point
        (lambda: PriorOptions(prior_rings_m=(1.0, 2.0, 3.0, 4.0)), "`prior`",
         ("plan", mesh, "--cameras", source.path, "--out", tmp_path / "p", "--prior-rings",
          "1,2,3,4"), ("--prior-rings", "give --prior ipp:LAT,LON")),
        # a plan folder does not record its mesh
        (lambda: run_report(planned.out_dir, tmp_path / "r.html"), "`mesh`",
         ("report", planned.out_dir, "--out", tmp_path / "r.html"), ("give --mesh",)),
    ]
    for call, field, args, needles in cases:
        assert field in message(call)
        result = run(*args)
        one_line_error(result, *needles)
        assert "`" not in result.output, result.output
