"""Each option that sets a field of a run's options tree takes its default from the field's
default in the tree (in the option's unit) and its help from the one text of that field
(:data:`nbvplan.cli.fields.FIELD_HELP`)."""

import dataclasses
import inspect
import typing

import pytest

from nbvplan.cli import app
from nbvplan.cli.fields import FIELD_HELP, TreeField, cm_of_m, list_text, numbers_text
from nbvplan.planner_config import PlannerConfig
from nbvplan.pose_box import PoseBoxOptions
from nbvplan.runs.plan import PlanOptions
from nbvplan.sim.study import StudyConfig


def tree_options():
    """(command, parameter, its default, its typer option) of every option made from a field."""
    found = []
    for command in app.registered_commands:
        function = inspect.unwrap(command.callback)
        hints = typing.get_type_hints(function, include_extras=True)
        for name, parameter in inspect.signature(function).parameters.items():
            for meta in getattr(hints.get(name), "__metadata__", ()):
                if getattr(meta, "tree_field", None) is not None:
                    found.append((function.__name__, name, parameter.default, meta))
    return found


TREE_OPTIONS = tree_options()


@pytest.mark.parametrize(("command", "name", "default", "option"), TREE_OPTIONS,
                         ids=[f"{c}-{n}" for c, n, _, _ in TREE_OPTIONS])
def test_an_option_has_its_fields_default_and_help(command, name, default, option):
    field: TreeField = option.tree_field
    assert default == field.default(), f"{command} --{name}: default {default!r}"
    assert option.help == FIELD_HELP[field.owner()]
    owner, field_name = field.owner()
    assert field_name in {f.name for f in dataclasses.fields(owner)}


def test_the_commands_take_their_tree_options_from_it():
    """The commands that run on an options tree build their options of it, and one field's
    text is the same in each command that sets it."""
    by_command = {}
    for command, _name, _, option in TREE_OPTIONS:
        by_command.setdefault(command, set()).add(option.tree_field.path)
    assert {"pose_box.margin_m", "planner.max_gsd_m", "planner.exact", "planner.robust",
            "planner.evolution.population", "prior.discount"} <= by_command["plan"]
    assert {"planner.fitness", "planner.max_gsd_m", "ground_cells.p_view"} <= by_command["select"]
    assert {"max_gsd_m", "ground.cell_m"} <= by_command["coverage"]
    # The study's planner template and pose box are the plan's classes: one field, one text.
    assert {"planner.max_gsd_m", "planner.exact", "planner.prior_discount.p_view",
            "planner.robust_copies", "planner.evolution.generations",
            "pose_box.column_clearance_m", "methods", "robust", "ceiling_poses",
            "forest.area_size_m", "trees_per_hectare"} <= by_command["simulate"]
    assert {"views", "planner.exact", "seed", "surround_m"} <= by_command["demo"]
    assert {"trees_per_hectare", "terrain_relief_m", "surround_m"} <= by_command["forest"]
    helps = {}
    for _, _, _, option in TREE_OPTIONS:
        # typer keeps an Annotated option's first name where a default would stand.
        helps.setdefault(option.default, set()).add(option.help)
    for name in ("--max-gsd", "--exact", "--p-view", "--robust-copies", "--prior-discount",
                 "--column-clearance", "--population", "--surround"):
        assert len(helps[name]) == 1, name


SIMULATE_OWN_OPTIONS = {"out", "crowns", "crown_base", "understory", "search_area", "jobs",
                        "scheduler", "resume"}
"""simulate's options that set no one field of its StudyConfig: where the study goes and how
it runs, the forest's kinds (presets of several fields) and --search-area (a box, a file or
none: the search area's WKT and whether it cuts the region)."""


def test_every_other_simulate_option_is_made_from_the_tree():
    from nbvplan.cli.sim import simulate

    made = {name for command, name, _, _ in TREE_OPTIONS if command == "simulate"}
    options = set(inspect.signature(inspect.unwrap(simulate)).parameters)
    assert options - made == SIMULATE_OWN_OPTIONS


def test_the_option_units_are_converted_back_to_the_fields():
    """The option's unit to the tree's: --max-gsd in centimetres, the core in metres."""
    assert cm_of_m(PlannerConfig(max_gsd_m=0.07).max_gsd_m) == pytest.approx(7.0)
    assert numbers_text(PoseBoxOptions().pitch_range_deg) == "-90,-20"
    assert TreeField(PlanOptions, "pose_box.pitch_range_deg", numbers_text).default() == \
        "-90,-20"
    assert TreeField(PlanOptions, "planner.max_gsd_m").owner() == (PlannerConfig, "max_gsd_m")
    assert TreeField(StudyConfig, "planner.max_gsd_m", cm_of_m).owner() == \
        (PlannerConfig, "max_gsd_m")
    assert list_text(StudyConfig().models) == "truth,reconstruction"
    assert list_text(StudyConfig().detect_extent_px) == "1,4"
