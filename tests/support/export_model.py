"""A synthetic session, its raw.bin stream, and a tiny trained and exported model."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from filelock import FileLock

from export.__main__ import export
from host.core.camera_file import CameraSample, write_camera
from host.core.session import NodeInfo, Point, SessionMeta, TickTable, write_meta, write_ticks
from host.link.protocol import FLAG_ASSOCIATED, Reading, encode_frame
from host.link.rawlog import RawLogWriter

TICK_S = 0.05
WAP = Point(0.0, 1.376)
REFS = {1: (2.28, -1.476), 2: (2.28, 1.376), 3: (-1.868, -1.476), 4: (-1.868, 1.376)}
TINY_MODEL = ["--set", "cells=[8,8]", "--set", "hidden=[8]"]


def robot_path(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A slow figure that sweeps distances of about 0.5 to 3 m from the WAP."""
    return 1.6 * np.sin(2 * math.pi * t / 40.0), 0.2 + 1.2 * np.cos(2 * math.pi * t / 29.0)


def path_loss_dbm(x: np.ndarray, y: np.ndarray, at: tuple[float, float]) -> np.ndarray:
    d = np.hypot(x - at[0], y - at[1]) + 0.3
    return -38.0 - 22.0 * np.log10(d)


def node_rssi(t: np.ndarray, rng: np.random.Generator) -> dict[int, np.ndarray]:
    """Integer dBm per node: the target sees the WAP, each reference the robot's shadow."""
    x, y = robot_path(t)
    out = {0: path_loss_dbm(x, y, (WAP.x_m, WAP.y_m))}
    for node, pos in REFS.items():
        out[node] = -55.0 + 0.3 * path_loss_dbm(x, y, pos)
    return {k: np.round(v + rng.normal(0, 1.0, len(t))) for k, v in out.items()}


def write_synthetic_session(directory: Path, seconds: float = 90.0, seed: int = 0,
                            extra_targets: tuple[int, ...] = ()) -> Path:
    """session.json, ticks.csv and camera.csv of a robot on `robot_path`."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds / TICK_S)) * TICK_S
    x, y = robot_path(t)
    rssi = node_rssi(t, rng)
    ids = (0, 1, 2, 3, 4)
    nodes = [NodeInfo(0, "target")] + [NodeInfo(i, "reference", *REFS[i]) for i in REFS]
    nodes += [NodeInfo(i, "target") for i in extra_targets]
    meta = SessionMeta(name=directory.name, source="sim", tick_s=TICK_S, wap=WAP, nodes=nodes,
                       extra={"truth_target": 0})
    write_meta(directory, meta)
    table = TickTable(t_s=t, node_ids=ids,
                      rssi_dbm=np.stack([rssi[i] for i in ids], axis=1).astype(np.float32),
                      age_s=np.zeros((len(t), 5), np.float32),
                      distance_m=np.hypot(x - WAP.x_m, y - WAP.y_m), x_m=x, y_m=y)
    write_ticks(directory / "ticks.csv", table)
    write_camera(directory / "camera.csv",
                 [CameraSample(float(a), float(b), float(c), 1.0) for a, b, c in zip(t, x, y,
                                                                                    strict=True)])
    return directory


def reading_frames(t_s: float, rssi: dict[int, float], seq: int) -> bytes:
    return b"".join(
        encode_frame(Reading(node_id=n, role="target" if n == 0 or n >= 5 else "reference",
                             seq=seq & 0xFFFF, node_ms=int(t_s * 1000), rssi_dbm=int(v),
                             flags=FLAG_ASSOCIATED, coord_ms=int(t_s * 1000)))
        for n, v in rssi.items())


def stream_chunks(seconds: float, seed: int = 1, silent: dict[int, float] | None = None,
                  extra_targets: tuple[int, ...] = ()) -> list[tuple[float, bytes]]:
    """(host time, bytes) per tick: every node's READING, 3 ms after the tick.

    `silent` maps a node to the time from which it says nothing more."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds / TICK_S)) * TICK_S
    rssi = node_rssi(t, rng)
    for k, extra in enumerate(extra_targets):
        rssi[extra] = np.roll(rssi[0], 37 * (k + 1))
    silent = silent or {}
    chunks = []
    for k, tk in enumerate(t):
        values = {n: float(v[k]) for n, v in rssi.items() if tk < silent.get(n, math.inf)}
        chunks.append((float(tk) + 0.003, reading_frames(float(tk), values, k)))
    return chunks


def write_recording(directory: Path, seconds: float = 20.0, **kwargs: object) -> Path:
    """A session directory with raw.bin (the stream above) and the camera's truth."""
    extra = tuple(kwargs.get("extra_targets", ()))  # type: ignore[arg-type]
    write_synthetic_session(directory, seconds, seed=3, extra_targets=extra)
    with RawLogWriter(directory / "raw.bin") as log:
        for t_s, data in stream_chunks(seconds, **kwargs):  # type: ignore[arg-type]
            log.write_serial(t_s, data)
    return directory


def train_tiny_run(base: Path) -> tuple[Path, Path]:
    """(run directory, data directory) of an LSTM trained for a few iterations."""
    from host.train.__main__ import main as train_main

    data = write_synthetic_session(base / "data" / "synthetic")
    run = base / "run"
    rc = train_main(["--data", str(data), "--model", "lstm", "--protocol", "paper",
                     "--iterations", "30", "--batch-size", "64", "--eval-every", "30",
                     "--threads", "1", "--no-plots", "--out", str(run), *TINY_MODEL])
    assert rc == 0
    return run, data


def shared_directory(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory every test process of this run shares: the session's base temporary
    directory, or under pytest-xdist the one above the workers' own (xdist's recipe)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny exported model, built once per test run and shared by the test modules
    (and by pytest-xdist's workers: the first to get the lock trains it)."""
    base = shared_directory(tmp_path_factory) / "tiny-model"
    onnx_path = base / "tiny.onnx"
    base.mkdir(parents=True, exist_ok=True)
    with FileLock(str(base) + ".lock"):
        if not onnx_path.is_file():
            run, data = train_tiny_run(base)
            export(run, onnx_path, data)  # written whole or not at all (export renames)
    return onnx_path
