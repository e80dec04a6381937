"""The ``simulate`` and ``demo`` run: the simulated study into a folder, run by run.

Writes ``results.json`` and ``summary.md`` after every finished run (an interrupted study
keeps what it measured; ``resume`` runs only the runs not finished), then the figures.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from nbvplan.io.atomic import ensure_writable_dir, write_text_atomic
from nbvplan.io.study_file import read_results_json, summary_markdown, write_results_json
from nbvplan.sim.study import RunResult, StudyConfig, make_forest, run_study


@dataclass(frozen=True)
class StudyRun:
    """What a study run computed and wrote."""

    results: tuple[RunResult, ...]
    summary_md: str
    wall_s: float
    out_dir: Path
    written: tuple[Path, ...]


def run_study_folder(config: StudyConfig, out: Path, jobs: int | None = None,
                     scheduler: str | None = None, command: str | None = None,
                     resume: bool = False,
                     on_run: Callable[[RunResult, int], None] | None = None,
                     on_start: Callable[[int], None] | None = None) -> StudyRun:
    """Run the study ``config`` into the folder ``out``.

    ``command`` is the command line recorded in summary.md; ``on_start(n_done)`` is called
    once with the runs already finished (resume), ``on_run(result, n_finished)`` after every
    run, in the order runs finish.
    """
    from nbvplan.report.study import write_study_figures

    out_dir = ensure_writable_dir(out)
    start = time.perf_counter()
    finished = read_results_json(out_dir / "results.json", config) if resume else []
    todo = sorted(set(range(config.runs)) - {r.run for r in finished})
    if on_start is not None:
        on_start(config.runs - len(todo))

    def finished_run(result: RunResult) -> None:
        # Every finished run is on disk at once: an interrupted study keeps what it measured.
        finished.append(result)
        finished.sort(key=lambda r: r.run)
        write_results_json(out_dir / "results.json", config, finished, None)
        write_text_atomic(out_dir / "summary.md",
                          summary_markdown(config, finished, None, command))
        if on_run is not None:
            on_run(result, len(finished))

    run_study(config, jobs=jobs, scheduler=scheduler, runs=todo, on_run=finished_run)
    wall_s = time.perf_counter() - start
    write_results_json(out_dir / "results.json", config, finished, wall_s)
    summary = summary_markdown(config, finished, wall_s, command)
    write_text_atomic(out_dir / "summary.md", summary)
    figures = write_study_figures(out_dir, config, finished, make_forest(config, finished[0].run))
    return StudyRun(tuple(finished), summary, wall_s, out_dir,
                    (out_dir / "results.json", out_dir / "summary.md", *figures))
