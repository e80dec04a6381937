"""The study runner, its ceiling and the views it does not count, on small forests."""

import dataclasses
import json

import numpy as np
import pytest

from nbvplan.camera import Camera
from nbvplan.errors import InputError
from nbvplan.fitness import PriorDiscount, VisibilityWeights
from nbvplan.optimize import EvolutionConfig
from nbvplan.planner_config import PlannerConfig
from nbvplan.pose_box import PoseBoxOptions
from nbvplan.scene import FaceLabel
from nbvplan.sim.forest import (
    ForestConfig,
    generate_forest,
    initial_nadir_cameras,
)
from nbvplan.sim.forest_config import ISLAND_FIELDS, island
from nbvplan.sim.study import (
    ALL_METHODS,
    CEILING_STREAM,
    StudyConfig,
    ceiling_seed,
    cumulative_detection,
    cumulative_extent_detection,
    flyable_views,
    make_forest,
    method_of,
    planning_model,
    run_once,
    run_seeds,
    run_study,
    summarize,
)

# The island (no surround, no understory): these tests are about the study's machinery, and the
# island keeps its forests small and flat.
SMALL_FOREST = island(ForestConfig(area_size_m=(12.0, 12.0), n_targets=8, ground_spacing_m=1.0))
TINY = StudyConfig(runs=2, views=2, forest=SMALL_FOREST, models=("truth",),
                   planner=PlannerConfig(evolution=EvolutionConfig(population=6, generations=1)))


def planned(config: StudyConfig, **changes) -> StudyConfig:
    """``config`` with these fields of its planner template changed."""
    return dataclasses.replace(config, planner=dataclasses.replace(config.planner, **changes))


def test_cumulative_detection_by_hand():
    initial = np.array([[0, 3, 0, 0], [0, 1, 0, 0]])
    added = np.array([[5, 0, 0, 0], [0, 0, 0, 2], [1, 0, 0, 0]])
    seen, pixels = cumulative_detection(initial, added)
    assert seen == (1, 2, 3, 3)
    assert pixels == (4, 9, 11, 12)


def test_a_study_on_both_models_plans_each_method_on_each_and_runs_baselines_once():
    config = dataclasses.replace(TINY, runs=1, methods=("visibility", "ground-visibility",
                                                        "oblique-grid"),
                                 models=("truth", "reconstruction"))
    result = run_once(config, 0)
    assert list(result.methods) == ["visibility", "ground-visibility", "oblique-grid",
                                    "visibility on reconstruction",
                                    "ground-visibility on reconstruction"]
    assert [method_of(name) for name in result.methods][-1] == ("ground-visibility",
                                                                 "reconstruction")
    # Planning on the truth is what it was before: the same seed, the same views.
    truth_only = run_once(dataclasses.replace(config, models=("truth",)), 0)
    assert truth_only.methods["visibility"].cameras == result.methods["visibility"].cameras
    # On the reconstruction the views differ, and are judged in the true forest all the same.
    on_reconstruction = result.methods["visibility on reconstruction"]
    assert on_reconstruction.cameras != result.methods["visibility"].cameras
    assert len(on_reconstruction.targets_seen) == config.views + 1


def test_the_reconstruction_model_plans_on_a_labelled_ground_model():
    forest = generate_forest(SMALL_FOREST, np.random.default_rng(3))
    initial = initial_nadir_cameras(forest)
    scene = planning_model(forest, initial, "reconstruction")
    labels = scene.face_labels
    assert set(np.unique(labels)) == {FaceLabel.UNKNOWN, FaceLabel.GROUND, FaceLabel.FOLIAGE}
    assert planning_model(forest, initial, "truth") is forest.scene
    with pytest.raises(InputError, match="model"):
        planning_model(forest, initial, "dream")


@pytest.mark.parametrize(("field", "value"), [("models", ()), ("models", ("truth", "truth")),
                                              ("models", ("photo",)),
                                              ("reconstruction_canopy", "foam")])
def test_bad_models_are_refused(field, value):
    with pytest.raises(InputError, match=field):
        StudyConfig(**{field: value})


def test_detection_at_more_than_one_pixel():
    config = dataclasses.replace(TINY, runs=1, methods=("visibility", "oblique-grid"),
                                 detect_extent_px=(1, 4, 15))
    result = run_once(config, 0)
    for method in result.methods.values():
        one, four, fifteen = (method.targets_detected[e] for e in (1, 4, 15))
        assert one == method.targets_seen             # one pixel: the paper's rule
        assert all(a >= b >= c for a, b, c in zip(one, four, fifteen, strict=True))
        assert list(four) == sorted(four)
        assert len(method.extents_per_camera) == config.views
    assert cumulative_extent_detection([[0.0, 5.0]], [[3.0, 0.0], [4.5, 0.0]], 4) == (1, 1, 2)
    with pytest.raises(InputError, match="detect_extent_px"):
        StudyConfig(detect_extent_px=(4, 1))
    with pytest.raises(InputError, match="detect_extent_px"):
        StudyConfig(detect_extent_px=(0,))


def test_the_study_judges_views_as_flown_with_pose_errors():
    config = dataclasses.replace(TINY, runs=1, methods=("visibility", "oblique-grid"))
    exact = run_once(dataclasses.replace(config, pose_noise=(0.0, 0.0)), 0)
    for method in exact.methods.values():
        assert method.targets_seen_flown == method.targets_seen
    noisy = run_once(dataclasses.replace(config, pose_noise=(3.0, 2.0)), 0)
    assert len(noisy.methods["visibility"].targets_seen_flown) == config.views + 1
    assert noisy.methods["visibility"].cameras == exact.methods["visibility"].cameras
    with pytest.raises(InputError, match="pose_noise"):
        StudyConfig(pose_noise=(-1.0, 1.0))


def test_run_once_is_deterministic_and_complete():
    a = run_once(TINY, 1)
    b = run_once(TINY, 1)
    assert set(a.methods) == set(ALL_METHODS)
    for method, result in a.methods.items():
        assert result.cameras == b.methods[method].cameras
        assert result.targets_seen == b.methods[method].targets_seen
        assert len(result.targets_seen) == TINY.views + 1
        assert np.all(np.diff(result.targets_seen) >= 0)
        assert result.targets_seen[-1] <= a.n_targets
    planned = a.methods["visibility"]
    assert len(planned.fitness) == 2 and len(planned.histories[0]) == 2
    assert run_once(TINY, 0).methods["visibility"].cameras != planned.cameras
    # The forest a report regenerates is the one the run used.
    assert make_forest(TINY, 1).scene.n_faces == a.n_faces


def test_study_results_do_not_depend_on_parallelism():
    serial = run_study(TINY, jobs=1)
    parallel = run_study(TINY, jobs=2)
    assert [r.run for r in parallel] == [0, 1]
    for s, p in zip(serial, parallel, strict=True):
        assert s.methods["geometry"].cameras == p.methods["geometry"].cameras
        assert s.methods["random"].targets_seen == p.methods["random"].targets_seen
    table = summarize(serial, (0, 2))
    seen = [r.methods["nadir"].targets_seen[2] for r in serial]
    assert table["nadir"][2] == (sum(seen) / 2, min(seen), max(seen))


def test_study_on_a_dask_local_cluster():
    distributed = pytest.importorskip("dask.distributed")
    config = dataclasses.replace(TINY, methods=("visibility", "random"))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        results = run_study(config, scheduler=cluster.scheduler_address)
    local = run_study(config, jobs=1)
    assert [r.run for r in results] == [0, 1]
    for remote, here in zip(results, local, strict=True):
        assert remote.methods["visibility"].cameras == here.methods["visibility"].cameras


@pytest.mark.parametrize("kwargs", [dict(runs=0), dict(methods=("nope",)),
                                    dict(methods=("random", "random")), dict(methods=()),
                                    dict(seed=-1)])
def test_bad_study_config(kwargs):
    with pytest.raises(InputError):
        StudyConfig(**kwargs)


def test_unreachable_scheduler_is_an_input_error():
    pytest.importorskip("dask.distributed")
    with pytest.raises(InputError, match="scheduler"):
        run_study(dataclasses.replace(TINY, runs=1), scheduler="tcp://127.0.0.1:9")


def test_a_study_with_a_prior_runs_each_planned_method_with_and_without_it(tmp_path):
    from nbvplan.io.study_file import (
        read_results_json,
        study_json,
        summary_markdown,
        write_results_json,
    )
    from nbvplan.sim.study import uses_prior

    config = dataclasses.replace(TINY, runs=1, methods=("visibility", "oblique-grid"),
                                 prior_rings_m=(2.0, 4.0, 6.0, 8.0))
    result = run_once(config, 0)
    assert list(result.methods) == ["visibility", "oblique-grid", "visibility with prior"]
    assert method_of("visibility with prior") == ("visibility", "truth")
    assert uses_prior("ground-visibility with prior on reconstruction")
    assert not uses_prior("visibility on reconstruction")
    with_prior = result.methods["visibility with prior"]
    # Scored with the prior's weights (the tiny search may still pick the same poses).
    assert with_prior.fitness != result.methods["visibility"].fitness
    assert len(with_prior.targets_seen) == config.views + 1
    # Recorded in results.json, which a study without the prior does not resume from.
    write_results_json(tmp_path / "results.json", config, [result])
    recorded = study_json(config, [result])["config"]
    assert recorded["prior_rings_m"] == [2.0, 4.0, 6.0, 8.0]
    assert (recorded["prior_discount"], recorded["p_view"]) == ("detection", 0.5)
    # The summary states the template's discount.
    assert "p = 0.5" in summary_markdown(config, [result])
    assert "by alpha" in summary_markdown(planned(config, prior_discount=PriorDiscount("alpha")),
                                          [result])
    from nbvplan.io.study_file import read_study_config
    assert read_study_config(tmp_path / "results.json") == config
    with pytest.raises(InputError, match="other options"):
        read_results_json(tmp_path / "results.json",
                          planned(config, prior_discount=PriorDiscount("alpha")))
    assert read_results_json(tmp_path / "results.json", config)[0].methods.keys() \
        == result.methods.keys()
    with pytest.raises(InputError, match="other options"):
        read_results_json(tmp_path / "results.json",
                          dataclasses.replace(config, prior_rings_m=None))
    assert "prior_rings_m" not in study_json(TINY, [])["config"]
    with pytest.raises(InputError, match="prior_rings_m"):
        StudyConfig(prior_rings_m=(3.0, 2.0, 4.0, 5.0))


def test_max_gsd_changes_the_planned_views_only_and_is_kept_with_the_results(tmp_path):
    from nbvplan.io.study_file import read_results_json, read_study_config, write_results_json

    config = planned(dataclasses.replace(TINY, runs=1, methods=("visibility", "oblique-grid")),
                     max_gsd_m=0.03)
    ruled, free = run_once(config, 0), run_once(planned(config, max_gsd_m=None), 0)
    assert ruled.methods["visibility"].cameras != free.methods["visibility"].cameras
    assert ruled.methods["oblique-grid"].cameras == free.methods["oblique-grid"].cameras
    path = tmp_path / "results.json"
    write_results_json(path, config, [ruled])
    # In centimetres per pixel in the file, as before the options tree; metres in the core.
    assert json.loads(path.read_text())["config"]["max_gsd_cm"] == 3.0
    assert read_study_config(path) == config
    assert read_results_json(path, config)[0].methods["visibility"].cameras == \
        ruled.methods["visibility"].cameras
    with pytest.raises(InputError, match="other options"):
        read_results_json(path, planned(config, max_gsd_m=0.04))


def test_the_planner_template_fills_in_only_what_the_study_sets():
    config = planned(dataclasses.replace(TINY, robust=(1.0, 2.0)), search_vertices=500,
                     robust_copies=3)
    plain = config.method_planner("ground-visibility", n_threads=2)
    assert (plain.fitness, plain.robust, plain.n_threads) == ("visibility", None, 2)
    assert dataclasses.replace(plain, fitness="visibility", n_threads=None) == config.planner
    robust = config.method_planner("geometry", robust=True)
    assert (robust.fitness, robust.robust, robust.robust_copies) == ("geometry", (1.0, 2.0), 3)
    for name, value in (("fitness", "geometry"), ("robust", (1.0, 1.0)), ("n_threads", 1)):
        with pytest.raises(InputError, match=f"planner.{name}"):
            planned(TINY, **{name: value})


# results.json's config as the studies before the options tree wrote it: the planner's and
# the pose box's settings flat, the resolution rule in centimetres.
OLD_CONFIG = {
    "prior_rings_m": [2.0, 4.0, 6.0, 8.0], "prior_discount": "alpha", "p_view": 0.3,
    "robust": [2.0, 1.5], "robust_copies": 4, "runs": 2, "views": 3,
    "methods": ["visibility", "random"], "models": ["truth"], "reconstruction_canopy": "slab",
    "detect_extent_px": [1, 4], "camera": "default", "pose_noise": None, "seed": 7,
    "nadir_altitude_m": 25.0, "pitch_range_deg": [-90.0, -30.0], "area_margin_m": 10.0,
    "resolution_scale": 1.0, "exact": True, "max_gsd_cm": 7.0, "column_clearance_m": 5.0,
    "search_area_roi": True, "flyable_only": True,
    "forest": {**{k: v for k, v in dataclasses.asdict(SMALL_FOREST).items()
                  if k not in ISLAND_FIELDS}, "n_targets": 8},
    "evolution": dataclasses.asdict(EvolutionConfig(population=6, generations=1))}


def test_an_old_results_json_reads_back_into_the_tree_and_is_written_as_it_was(tmp_path):
    from nbvplan.io.study_file import read_results_json, read_study_config, study_json

    path = tmp_path / "results.json"
    path.write_text(json.dumps({"config": OLD_CONFIG, "runs": []}))
    assert not {"planner", "pose_box", "max_gsd_m", "margin_m"} & set(OLD_CONFIG)
    config = read_study_config(path)
    assert config.planner == PlannerConfig(
        exact=True, max_gsd_m=0.07, robust_copies=4, prior_discount=PriorDiscount("alpha", 0.3),
        evolution=EvolutionConfig(population=6, generations=1))
    assert config.pose_box == PoseBoxOptions(margin_m=10.0, pitch_range_deg=(-90.0, -30.0),
                                             column_clearance_m=5.0)
    assert (config.robust, config.seed, config.forest.n_targets) == ((2.0, 1.5), 7, 8)
    written = study_json(config, [])["config"]
    assert written == json.loads(json.dumps(OLD_CONFIG))
    assert list(written) == list(OLD_CONFIG)  # the same keys in the same order
    assert read_results_json(path, config) == []  # and it resumes


def test_other_template_settings_are_kept_only_where_not_the_defaults(tmp_path):
    from nbvplan.io.study_file import read_study_config, study_json

    assert not {"planner", "pose_box"} & set(study_json(TINY, [])["config"])
    config = dataclasses.replace(
        planned(TINY, search_vertices=500, weights=VisibilityWeights(threshold=0.5, slope=3.0)),
        pose_box=PoseBoxOptions(clearance_m=3.0, agl_range_m=(10.0, 30.0)))
    recorded = study_json(config, [])["config"]
    assert recorded["planner"] == {"weights": {"threshold": 0.5, "slope": 3.0},
                                   "search_vertices": 500}
    assert recorded["pose_box"] == {"agl_range_m": [10.0, 30.0], "clearance_m": 3.0}
    path = tmp_path / "results.json"
    path.write_text(json.dumps(study_json(config, [])))
    assert read_study_config(path) == config


def test_island_studies_record_their_forest_as_before_and_read_back_as_the_island(tmp_path):
    from nbvplan.io.study_file import read_study_config, study_json
    from nbvplan.sim.forest_config import ISLAND_FIELDS

    # An island study's results.json holds no field of the surround or the understory, as every
    # study before them did; such a file reads back as the island (resume and report agree).
    on_island = study_json(TINY, [])["config"]["forest"]
    assert not set(ISLAND_FIELDS) & set(on_island)
    path = tmp_path / "results.json"
    path.write_text(json.dumps(study_json(TINY, [])))
    assert read_study_config(path) == TINY
    # A study in the forest that goes on records it, and reads back the same.
    honest = dataclasses.replace(TINY, forest=dataclasses.replace(
        TINY.forest, surround_m=5.0, shrub_cover=0.25, shrub_height_m=(0.2, 1.5)))
    recorded = study_json(honest, [])["config"]["forest"]
    assert recorded["surround_m"] == 5.0 and recorded["shrub_height_m"] == [0.2, 1.5]
    path.write_text(json.dumps(study_json(honest, [])))
    assert read_study_config(path) == honest


def test_a_view_inside_a_true_crown_or_too_low_is_not_flyable():
    forest = make_forest(TINY, 0)
    tree = max(forest.trees, key=lambda t: t.crown_radius_m)
    x, y, _ = tree.base_m
    top = float(forest.scene.bounds_m[1, 2])
    clear = [(x, y, top + 30.0)]                                     # high above it all
    crown = [(x, y, tree.crown_base_z_m + tree.crown_height_m / 2)]  # among the leaves
    # Over the most open ground of the area, 2 m up: clear of every face, under 5 m.
    grid = np.array([(u, v) for u in np.linspace(1, 11, 21) for v in np.linspace(1, 11, 21)])
    trunks = np.array([t.base_m[:2] for t in forest.trees])
    open_xy = grid[np.argmax(np.min(np.linalg.norm(grid[:, None] - trunks[None], axis=2),
                                    axis=1))]
    ground = float(forest.terrain.height_m(open_xy[None])[0])
    low = [(*open_xy, ground + 2.0)]
    intrinsics = initial_nadir_cameras(forest)[0].intrinsics
    cameras = [Camera(p, -90.0, 0.0, intrinsics) for p in (clear + crown + low)]
    assert list(flyable_views(forest.scene, cameras)) == [True, False, False]
    assert flyable_views(forest.scene, []).shape == (0,)


def test_views_the_drone_cannot_fly_detect_nothing_and_are_reported(monkeypatch):
    config = dataclasses.replace(TINY, runs=1, methods=("visibility", "oblique-grid",
                                                        "perimeter-ring"))
    counted = run_once(config, 0)
    kept = run_once(dataclasses.replace(config, flyable_only=False), 0)
    assert all(m.unflyable_views == () for m in counted.methods.values())
    assert {name: m.targets_detected for name, m in kept.methods.items()} == {
        name: m.targets_detected for name, m in counted.methods.items()}
    # As if every method's first view stood inside a crown.
    import nbvplan.sim.study as study

    def first_fails(scene, cameras, safety=study.FLIGHT_SAFETY):
        return np.arange(len(cameras)) > 0

    monkeypatch.setattr(study, "flyable_views", first_fails)
    dropped = run_once(config, 0)
    for name, method in dropped.methods.items():
        before = counted.methods[name]
        assert method.unflyable_views == (0,)
        assert method.cameras == before.cameras        # planned as before, kept in the record
        assert method.pixels_per_camera[0] == (0,) * counted.n_targets
        assert method.extents_per_camera[0] == (0.0,) * counted.n_targets
        assert method.pixels_per_camera[1:] == before.pixels_per_camera[1:]
        assert method.extents_per_camera[1:] == before.extents_per_camera[1:]
        initial = np.asarray(dropped.initial_pixels)
        assert method.targets_seen == cumulative_detection(
            initial, np.asarray(method.pixels_per_camera))[0]
        for extent, counts in method.targets_detected.items():
            assert counts == cumulative_extent_detection(
                dropped.initial_extents, method.extents_per_camera, extent)
            assert counts[-1] <= before.targets_detected[extent][-1]
    # Without the check the same views count, and are still reported.
    unchecked = run_once(dataclasses.replace(config, flyable_only=False), 0)
    for name, method in unchecked.methods.items():
        assert method.unflyable_views == (0,)
        assert method.pixels_per_camera == counted.methods[name].pixels_per_camera


def test_the_ceilings_stream_is_its_own():
    config = dataclasses.replace(TINY, runs=3)
    # As if the run's sequence had spawned that far, without moving the methods' seeds.
    spawned = run_seeds(config)[2].spawn(CEILING_STREAM + 1)[CEILING_STREAM]
    assert np.array_equal(ceiling_seed(config, 2).generate_state(4), spawned.generate_state(4))
    methods = run_seeds(config)[2].spawn(1 + len(ALL_METHODS))
    assert not any(np.array_equal(ceiling_seed(config, 2).generate_state(4),
                                  s.generate_state(4)) for s in methods)
    with pytest.raises(InputError, match="ceiling_poses"):
        StudyConfig(ceiling_poses=2999)
    with pytest.raises(InputError, match="flyable_only"):
        StudyConfig(flyable_only="yes")


# The ceiling at its floor of 3000 poses, on the tiny island at a tenth of the resolution
# (about 12 s; at full resolution two minutes).
CEILING = dataclasses.replace(TINY, runs=1, methods=("visibility", "perimeter-ring"),
                              resolution_scale=0.1, ceiling_poses=3000)


@pytest.fixture(scope="module")
def with_ceiling():
    return run_once(CEILING, 0)


def test_the_ceiling_is_read_per_forest_and_changes_no_method(with_ceiling):
    without = run_once(dataclasses.replace(CEILING, ceiling_poses=None), 0)
    assert without.ceiling is None
    def measured(run):
        return {name: dataclasses.replace(m, seconds=0.0) for name, m in run.methods.items()}

    assert measured(with_ceiling) == measured(without)
    ceiling = with_ceiling.ceiling
    assert ceiling.n_poses == 3000 and ceiling.n_drawn >= 3000
    assert set(ceiling.ceiling) == set(ceiling.oracle) == set(CEILING.detect_extent_px)
    for extent in CEILING.detect_extent_px:
        oracle, informed = ceiling.oracle[extent], ceiling.informed[extent]
        assert len(oracle) == len(informed) == CEILING.views + 1
        # From the same nadir grid as every method.
        start = with_ceiling.methods["visibility"].targets_detected[extent][0]
        assert oracle[0] == informed[0] == start
        assert informed[-1] <= oracle[-1] <= ceiling.ceiling[extent] <= with_ceiling.n_targets
    # Its time is its own, not the run's.
    assert ceiling.seconds > 0 and with_ceiling.seconds < ceiling.seconds


def test_the_ceiling_is_recorded_read_back_and_summarised(with_ceiling, tmp_path):
    from nbvplan.io.study_file import (
        read_results_json,
        read_study_config,
        study_json,
        summary_markdown,
        write_results_json,
    )

    path = tmp_path / "results.json"
    write_results_json(path, CEILING, [with_ceiling])
    recorded = json.loads(path.read_text())
    assert recorded["config"]["ceiling_poses"] == 3000
    assert recorded["runs"][0]["ceiling"]["n_poses"] == 3000
    assert read_study_config(path) == CEILING
    (back,) = read_results_json(path, CEILING)
    assert back.ceiling == with_ceiling.ceiling
    assert back.methods["visibility"].unflyable_views == ()
    # A study without the ceiling records none and is not continued by one with it.
    assert "ceiling_poses" not in study_json(TINY, [])["config"]
    with pytest.raises(InputError, match="other options"):
        read_results_json(path, dataclasses.replace(CEILING, ceiling_poses=None))
    summary = summary_markdown(CEILING, [with_ceiling], 20.0)
    ceiling = with_ceiling.ceiling
    four = ceiling.oracle[4]
    # The summary's N (0 and the last, 2, here): the forest's row, then the mean's.
    assert (f"| 0 | {four[0]} | {ceiling.ceiling[4]} | {four[2]} | "
            f"{ceiling.informed[4][2]} |") in summary
    assert "| method | N = 2: ceiling, oracle |" in summary
    assert f"ceiling: {ceiling.seconds:.0f} s per forest, outside the study's time" in summary
    assert "Wall time: 20 s (the ceiling's included)" in summary


def test_the_summary_heads_at_4_px_and_keeps_the_paper_s_1_px(with_ceiling):
    from nbvplan.io.study_file import summary_markdown

    assert StudyConfig().detect_extent_px == (1, 4)
    # A team plans on what it has: the study plans on the reconstruction as well by default.
    assert StudyConfig().models == ("truth", "reconstruction")
    summary = summary_markdown(CEILING, [with_ceiling])
    first, paper = (summary.index("Targets seen with at least 4 pixels"),
                    summary.index("Targets seen by at least one camera (one pixel"))
    assert first < paper
    # At N = 0 and 2 (one run: its mean, min and max are its count).
    def row(counts):
        return "| perimeter-ring | " + " | ".join(
            f"{counts[v]:.1f} [{counts[v]}, {counts[v]}]" for v in (0, 2)) + " |"

    ring = with_ceiling.methods["perimeter-ring"]
    assert summary.index(row(ring.targets_detected[4])) < paper
    assert summary.index(row(ring.targets_seen), paper) > paper
    assert "| perimeter-ring | 0.0 |" in summary     # views not counted
    # A study of the paper's rule only heads with it, as before.
    one_only = summary_markdown(dataclasses.replace(CEILING, detect_extent_px=(1,),
                                                    ceiling_poses=None), [dataclasses.replace(
        with_ceiling, ceiling=None)])
    assert "with at least 4 pixels" not in one_only


def test_a_results_json_from_before_the_flyable_check_reads_back_as_counting_every_view(
        tmp_path):
    from nbvplan.io.study_file import read_results_json, read_study_config, study_json

    config = dataclasses.replace(TINY, runs=1, methods=("oblique-grid",))
    result = run_once(config, 0)
    payload = study_json(config, [result])
    assert payload["config"].pop("flyable_only") is True
    for method in payload["runs"][0]["methods"].values():
        del method["unflyable_views"]
    path = tmp_path / "results.json"
    path.write_text(json.dumps(payload))
    # As written then: every view counted; report reads it, and the check does not resume it.
    before = read_study_config(path)
    assert before == dataclasses.replace(config, flyable_only=False)
    (back,) = read_results_json(path, before)
    assert back.methods["oblique-grid"].unflyable_views == ()
    assert back.methods["oblique-grid"].targets_seen == result.methods["oblique-grid"].targets_seen
    with pytest.raises(InputError, match="other options"):
        read_results_json(path, config)
