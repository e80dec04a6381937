"""Checkpoints of long commands: what is done, and what is needed to go on exactly as before.

A command that plans view after view (``plan``, ``select``) or run after run (``simulate``)
writes its outputs so far and ``checkpoint.json`` into its output folder after every step, each
atomically. ``--resume`` reads the checkpoint back, checks that it was made by the same command
with the same inputs and options (a fingerprint of the input files' bytes and the options), and
goes on after the last finished step. The checkpoint holds what the outputs cannot: the state
of the random generator after that step, so the resumed run draws what the uninterrupted run
would have drawn and ends with the same plan.

The options count through :func:`options_record`: every field of a run's options tree (nested
dataclasses), but those the run declares never change its result (threads, where the outputs
go), and those an options class declares of no effect in its present configuration or records
otherwise (:data:`UNUSED`, :data:`FILE`: see :func:`options_record`). A checkpoint records
the format it was written in (:data:`FORMAT_VERSION`); one of an older format, whose
fingerprint was computed otherwise, is refused rather than read.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path

import numpy as np

from nbvplan.errors import InputError
from nbvplan.io.atomic import write_text_atomic

CHECKPOINT_NAME = "checkpoint.json"
FORMAT_VERSION = 4
"""4: the options tree nested as one configuration (the planner's settings under
``planner``, the pose box's under ``pose_box``, the resolution rule in metres); 3: the options
tree less the fields of no effect as configured, files and the IPP by what
they hold (:func:`options_record`); 2: the whole tree, paths as typed; 1: a hand-kept list of
keys, which left out some of the search's settings."""
_READ_CHUNK = 1 << 20


def input_fingerprint(command: str, inputs: Sequence[str | os.PathLike],
                      options: Mapping[str, object]) -> str:
    """SHA-256 (hex) of the command, each input and the options.

    An input file counts by its bytes; an input folder (photos, a COLMAP model) by the
    relative path, size and modification time of every file in it, which tells a changed
    folder without reading gigabytes of photos. ``options`` must be JSON types; options that
    do not change the result (thread counts) should be left out, so a run may resume with
    another.
    """
    digest = hashlib.sha256(command.encode())
    for path in inputs:
        path = Path(path)
        try:
            if path.is_dir():
                digest.update(b"\0folder\0")
                for member in sorted(p for p in path.rglob("*") if p.is_file()):
                    stat = member.stat()
                    digest.update(f"{member.relative_to(path)}\0{stat.st_size}\0"
                                  f"{stat.st_mtime_ns}\0".encode())
                continue
            digest.update(b"\0file\0")
            with open(path, "rb") as handle:
                while chunk := handle.read(_READ_CHUNK):
                    digest.update(chunk)
        except OSError as exc:
            raise InputError(str(path), "", f"cannot read ({exc.strerror})") from None
    digest.update(json.dumps(options, sort_keys=True).encode())
    return digest.hexdigest()


UNUSED = object()
"""What an options class's ``fingerprint_values`` gives a field that cannot change the result
in the options' present configuration (a prior's settings without a prior): left out."""
FILE = "(a file: counts by its bytes)"
"""What the record holds for a field naming an input file, however the path is spelled: the
file's bytes count through the run's input files, not its name."""


def options_record(options: object, ignored: Collection[str] = ()) -> object:
    """``options`` as JSON types for :func:`input_fingerprint`: a dataclass as an object of
    its fields (nested dataclasses the same way), tuples as lists, paths as :data:`FILE`.
    ``ignored``: the dotted paths of the fields left out (``"n_threads"``,
    ``"ground_cells.cell_m"``), those that never change the result.

    A dataclass of the tree may declare, for its present values, a method
    ``fingerprint_values()`` giving some fields (dotted paths below it) what the record holds
    for them instead: :data:`UNUSED` (left out: its value cannot change the result, as the
    slab's settings of a canopy that is not a slab), or another value (:data:`FILE` for a text
    field naming a file, a parsed value for text that may be typed several ways). A path-valued
    field must name one of the run's input files (its bytes count there)."""
    return _record(options, frozenset(ignored), "", {})


def options_fields(options: object, ignored: Collection[str] = ()) -> list[str]:
    """The dotted paths of the leaf fields of a dataclass tree (nested dataclasses opened),
    less ``ignored``: what :func:`options_record` holds at most."""
    paths = []
    for item in dataclasses.fields(options):
        value = getattr(options, item.name)
        if item.name in ignored:
            continue
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            inner = {p.removeprefix(item.name + ".") for p in ignored
                     if p.startswith(item.name + ".")}
            paths += [f"{item.name}.{p}" for p in options_fields(value, inner)]
        else:
            paths.append(item.name)
    return paths


def _record(value: object, ignored: frozenset[str], prefix: str,
            instead: Mapping[str, object]) -> object:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        declared = getattr(value, "fingerprint_values", None)
        if declared is not None:
            # The outer classes' declarations win: they see more of the configuration.
            instead = {**{prefix + k: v for k, v in declared().items()}, **instead}
        record = {}
        for item in dataclasses.fields(value):
            path = prefix + item.name
            if path in ignored or instead.get(path, None) is UNUSED:
                continue
            record[item.name] = (_record(instead[path], ignored, path + ".", {})
                                 if path in instead else
                                 _record(getattr(value, item.name), ignored, path + ".",
                                         instead))
        return record
    if isinstance(value, Mapping):
        return {str(k): _record(v, ignored, prefix, {}) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_record(v, ignored, prefix, {}) for v in value]
    if isinstance(value, os.PathLike):
        return FILE
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    raise TypeError(f"{prefix.rstrip('.')}: {type(value).__name__} is not an option value")


def write_checkpoint(out_dir: str | os.PathLike, command: str, fingerprint: str,
                     state: Mapping[str, object], complete: bool) -> None:
    """Write ``checkpoint.json`` atomically: the command, the fingerprint, ``complete`` and
    the command's own ``state`` (JSON types)."""
    payload = {"format": FORMAT_VERSION, "command": command, "fingerprint": fingerprint,
               "complete": bool(complete), "state": dict(state)}
    write_text_atomic(Path(out_dir) / CHECKPOINT_NAME, json.dumps(payload, indent=1))


def read_checkpoint(out_dir: str | os.PathLike, command: str, fingerprint: str) -> dict:
    """The ``state`` of the checkpoint in ``out_dir``, after checking where it came from.

    Raises
    ------
    InputError
        Naming the checkpoint file: missing, unreadable, malformed, or made by another
        command or with other inputs or options.
    """
    path = Path(out_dir) / CHECKPOINT_NAME
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(source, "resume", "no checkpoint in this folder; run without "
                         "`resume` to start") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(source, "", f"cannot read the checkpoint ({exc})") from None
    try:
        payload = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(source, "", f"not a checkpoint (invalid JSON: {exc.msg})") from None
    if not isinstance(payload, dict):
        raise InputError(source, "", "not a checkpoint (not a JSON object)")
    version = payload.get("format")
    if isinstance(version, int) and not isinstance(version, bool) and version < FORMAT_VERSION:
        raise InputError(source, "format", f"a checkpoint of format {version}, from an older "
                         f"nbvplan (this one reads format {FORMAT_VERSION}): its options "
                         "cannot be checked, so it is not continued; start over without "
                         "resuming")
    if version != FORMAT_VERSION:
        raise InputError(source, "format", f"not a version-{FORMAT_VERSION} checkpoint")
    if payload.get("command") != command:
        raise InputError(source, "command", f"made by 'nbvplan {payload.get('command')}', "
                         f"not 'nbvplan {command}'; use another `out`")
    if payload.get("fingerprint") != fingerprint:
        raise InputError(source, "fingerprint", "made with other inputs or options; resume "
                         "with the same ones, or run without `resume` to start over")
    state = payload.get("state")
    if not isinstance(state, dict):
        raise InputError(source, "state", "must be an object")
    return state


def rng_state(rng: np.random.Generator) -> dict:
    """The generator's state as JSON types."""
    return rng.bit_generator.state


def restore_rng(rng: np.random.Generator, state: object, source: str) -> None:
    """Put ``rng`` back into a state saved by :func:`rng_state`."""
    try:
        if not isinstance(state, dict) or state.get("bit_generator") != type(
                rng.bit_generator).__name__:
            raise ValueError("another generator")
        rng.bit_generator.state = state
    except (TypeError, ValueError, KeyError, OverflowError) as exc:
        raise InputError(source, "state.rng", f"not a saved generator state ({exc})") from None
