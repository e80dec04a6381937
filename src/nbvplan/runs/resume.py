"""Progress on disk and resume, for the runs that place view after view (plan, select).

After every view the run rewrites ``plan.json`` (the views so far) and ``checkpoint.json``
(their names, the random generator's state and a fingerprint of the inputs and options), each
atomically; ``resume`` checks the fingerprint and gives back the finished views, with the
generator put back into the state it had after the last of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from nbvplan.errors import InputError
from nbvplan.io.cameras import CameraFile, CameraRecord, read_camera_file, write_camera_file
from nbvplan.io.checkpoint import (
    CHECKPOINT_NAME,
    read_checkpoint,
    restore_rng,
    rng_state,
    write_checkpoint,
)
from nbvplan.io.plan_file import plan_camera_file, planned_view
from nbvplan.optimize import SearchBounds
from nbvplan.planner_config import PlannedView

PLAN_NAME = "plan.json"


def free_view_names(taken: set[str], first_step: int, views: int) -> list[str]:
    """``nbv_NN`` for each new step, with a suffix where a camera already has that name."""
    names = []
    for step in range(first_step, first_step + views):
        name, k = f"nbv_{step:02d}", 1
        while name in taken:
            name, k = f"nbv_{step:02d}_{k}", k + 1
        taken.add(name)
        names.append(name)
    return names


class PlanProgress:
    """What ``plan`` and ``select`` keep on disk as they go (see the module docstring)."""

    def __init__(self, out_dir: Path, command: str, fingerprint: str, camera_file: CameraFile,
                 placed: Sequence[CameraRecord], done: Sequence[PlannedView], total: int,
                 rng: np.random.Generator | None = None, prior: dict | None = None,
                 robust: tuple[float, float, int] | None = None,
                 bounds: SearchBounds | None = None):
        self.out_dir, self.command, self.fingerprint = out_dir, command, fingerprint
        self.camera_file, self.placed = camera_file, list(placed)
        self.finished = list(done)
        self.total = total
        self.rng = rng
        self.prior = prior
        self.robust = robust
        self.bounds = bounds

    def save(self, view: PlannedView) -> None:
        self.finished.append(view)
        write_camera_file(self.out_dir / PLAN_NAME, plan_camera_file(
            self.finished, self.camera_file.intrinsics, self.placed, self.camera_file.frame,
            self.prior, self.robust, self.bounds))
        state: dict = {"views": [v.camera.name for v in self.finished]}
        if self.rng is not None:
            state["rng"] = rng_state(self.rng)
        write_checkpoint(self.out_dir, self.command, self.fingerprint, state,
                         complete=len(self.finished) == self.total)


def resume_views(out_dir: Path, command: str, fingerprint: str,
                 rng: np.random.Generator | None, names: list[str]) -> list[PlannedView]:
    """The views an interrupted run in ``out_dir`` finished, with ``rng`` put back into the
    state it had after the last of them (``rng`` None: brute force draws nothing). For
    ``plan``, ``names`` are the names this run gives its views, checked against the
    checkpoint's."""
    state = read_checkpoint(out_dir, command, fingerprint)
    source = str(out_dir / CHECKPOINT_NAME)
    done_names = state.get("views")
    if not isinstance(done_names, list) or not all(isinstance(n, str) for n in done_names):
        raise InputError(source, "state.views", "must be a list of view names")
    if command == "plan" and done_names != names[:len(done_names)]:
        raise InputError(source, "state.views", "does not match the views this run plans")
    if rng is not None:
        restore_rng(rng, state.get("rng"), source)
    if not done_names:
        return []
    plan_path = out_dir / PLAN_NAME
    by_name = {r.camera.name: r for r in read_camera_file(plan_path).cameras}
    missing = [n for n in done_names if n not in by_name]
    if missing:
        raise InputError(str(plan_path), "cameras", f"lacks the checkpoint's views "
                         f"{', '.join(missing)}; run without `resume` to start over")
    return [planned_view(by_name[n], str(plan_path)) for n in done_names]
