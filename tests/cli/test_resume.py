"""Checkpoint and resume: a run killed at a random moment and resumed ends as if never killed."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import FAST, run

from nbvplan.io.cameras import read_camera_file


def planned(path):
    return [r.camera for r in read_camera_file(path).cameras if r.role == "planned"]


def plan_command(mesh, cams, out, views, *extra):
    return [sys.executable, "-m", "nbvplan.cli", "plan", str(mesh), "--cameras", str(cams),
            "--views", str(views), "--out", str(out), "--seed", "3", *FAST, *extra]


def views_in_checkpoint(out):
    try:
        return len(json.loads((out / "checkpoint.json").read_text())["state"]["views"])
    except (OSError, ValueError, KeyError):
        return 0  # not written yet (the rename makes it appear whole or not at all)


def test_plan_killed_mid_run_resumes_to_the_uninterrupted_plan(inputs, tmp_path):  # noqa: F811
    mesh, cams = inputs
    views = 10
    whole = tmp_path / "whole"
    subprocess.run(plan_command(mesh, cams, whole, views), check=True, capture_output=True)
    rng = np.random.default_rng()
    killed = tmp_path / "killed"
    for _attempt in range(5):
        kill_after = int(rng.integers(1, views - 2))
        process = subprocess.Popen(plan_command(mesh, cams, killed, views),
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while views_in_checkpoint(killed) < kill_after and process.poll() is None:
            time.sleep(0.005)
        time.sleep(rng.uniform(0, 0.05))  # somewhere inside the next view's search
        process.send_signal(signal.SIGKILL)
        process.wait()
        if views_in_checkpoint(killed) < views:
            break
    done = views_in_checkpoint(killed)
    assert 1 <= done < views, "the run was not caught mid-way"
    # What is on disk is whole: plan.json is written before the checkpoint, so a kill between
    # the two leaves it one view ahead, which the resumed run plans again.
    assert len(planned(killed / "plan.json")) in (done, done + 1)
    resumed = subprocess.run(plan_command(mesh, cams, killed, views, "--resume"),
                             capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert planned(killed / "plan.json") == planned(whole / "plan.json")
    assert json.loads((killed / "checkpoint.json").read_text())["complete"] is True


def test_resume_refuses_other_inputs_and_a_missing_checkpoint(inputs, tmp_path):  # noqa: F811
    mesh, cams = inputs
    out = tmp_path / "out"
    missing = run("plan", mesh, "--cameras", cams, "--views", 2, "--out", out, "--resume", *FAST)
    assert missing.exit_code == 2 and "checkpoint.json" in missing.output
    assert "Traceback" not in missing.output
    assert run("plan", mesh, "--cameras", cams, "--views", 2, "--out", out, *FAST).exit_code == 0
    other = run("plan", mesh, "--cameras", cams, "--views", 2, "--out", out, "--resume",
                "--seed", "9", *FAST)
    assert other.exit_code == 2 and "other inputs or options" in other.output
    # Resuming a finished run rewrites the same plan.
    before = planned(out / "plan.json")
    again = run("plan", mesh, "--cameras", cams, "--views", 2, "--out", out, "--resume", *FAST)
    assert again.exit_code == 0, again.output
    assert planned(out / "plan.json") == before


def test_ctrl_c_says_how_to_resume(inputs, tmp_path):  # noqa: F811
    mesh, cams = inputs
    out = tmp_path / "out"
    process = subprocess.Popen(plan_command(mesh, cams, out, 40), stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True)
    while views_in_checkpoint(out) < 1 and process.poll() is None:
        time.sleep(0.005)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    if process.returncode == 0:
        pytest.skip("the run finished before the interrupt arrived")
    assert process.returncode == 130
    assert "--resume" in stderr and "Traceback" not in stderr
    done = views_in_checkpoint(out)
    assert done >= 1 and len(planned(out / "plan.json")) in (done, done + 1)


def test_select_resumes_after_its_first_pick(inputs, tmp_path):  # noqa: F811
    from conftest import K

    from nbvplan.camera import Camera
    from nbvplan.io.cameras import CameraFile, CameraRecord, write_camera_file

    mesh, cams = inputs
    candidates = tmp_path / "cands.json"
    records = [CameraRecord(Camera((x, y, 9), -40, yaw, K, name=f"photo_{i}.jpg"), "candidate")
               for i, (x, y, yaw) in enumerate([(-2, 10, 90), (22, 10, 270), (10, -2, 0),
                                                (10, 22, 180)])]
    write_camera_file(candidates, CameraFile(intrinsics=K, cameras=tuple(records)))
    args = ["select", mesh, "--cameras", cams, "--candidates", candidates, "--views", 3]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert run(*args, "--out", whole).exit_code == 0
    assert run(*args, "--out", cut).exit_code == 0
    # As if killed after the first pick: the checkpoint lists one view.
    checkpoint = json.loads((cut / "checkpoint.json").read_text())
    checkpoint["state"]["views"] = checkpoint["state"]["views"][:1]
    checkpoint["complete"] = False
    (cut / "checkpoint.json").write_text(json.dumps(checkpoint))
    resumed = run(*args, "--out", cut, "--resume")
    assert resumed.exit_code == 0, resumed.output
    assert planned(cut / "plan.json") == planned(whole / "plan.json")
    assert (cut / "ranking.csv").read_text() == (whole / "ranking.csv").read_text()
