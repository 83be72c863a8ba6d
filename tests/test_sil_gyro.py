"""The gyro path of issue 24 in the SIL: the real node firmware (WITH_GYRO's
GyroHeading on a simulated MPU-6050 with a bias of 1 deg/s, the bias wandering
0.01 deg/s per minute, white noise) and the real coordinator, their serial bytes
decoded by host.link.protocol and compared with the true heading. Ten simulated
minutes take about a second."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support.firmware import build_sil

from host.link import protocol
from host.link.protocol import FrameDecoder, Heading, Reading
from host.link.rawlog import KIND_SERIAL, read_raw_log

pytestmark = pytest.mark.slow  # the firmware SIL build

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
SIL = FIRMWARE / "build" / "sil" / "rssi_sil"
MAKE_TRACE = FIRMWARE / "sil" / "make_trace.py"
TEN_MINUTES = 600.0


@pytest.fixture(scope="module")
def sil() -> Path:
    return build_sil()


def make_traces(directory: Path, seconds: float, seed: int) -> tuple[Path, Path]:
    rssi, headings = directory / "trace.csv", directory / "headings.csv"
    subprocess.run([sys.executable, str(MAKE_TRACE), "--out", str(rssi), "--seconds",
                    str(seconds), "--seed", str(seed), "--headings", str(headings)],
                   check=True, capture_output=True)
    return rssi, headings


def run_gyro_sil(sil: Path, directory: Path, seconds: float, seed: int,
                 *extra: str) -> tuple[Path, dict, Path]:
    rssi, headings = make_traces(directory, seconds, seed)
    out, summary = directory / "raw.bin", directory / "summary.json"
    proc = subprocess.run([str(sil), "--trace", str(rssi), "--gyro", str(headings),
                           "--duration", str(seconds), "--seed", str(seed), "--out", str(out),
                           "--summary-json", str(summary), *extra],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(summary.read_text()), headings


def timed_messages(raw: Path) -> list[tuple[float, object]]:
    decoder = FrameDecoder()
    return [(rec.t_s, msg) for rec in read_raw_log(raw).records if rec.kind == KIND_SERIAL
            for msg in decoder.feed(rec.payload)]


def true_heading(headings: Path, node_id: int, t_s: np.ndarray) -> np.ndarray:
    with headings.open() as f:
        rows = [(float(r["t_s"]), float(r["heading_deg"])) for r in csv.DictReader(f)
                if int(r["node_id"]) == node_id]
    t, deg = np.array(rows).T
    return np.interp(t_s, t, deg)  # continuous degrees, as the SIL reads them


def wrapped(deg: np.ndarray) -> np.ndarray:
    return (deg + 180.0) % 360.0 - 180.0


def error_after_offset(t_s: np.ndarray, est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Heading error once the best constant offset (the circular mean) is taken out."""
    err = np.radians(wrapped(est - truth))
    offset = math.atan2(np.sin(err).mean(), np.cos(err).mean())
    return np.abs(wrapped(np.degrees(err - offset)))


# "A residual bias wandering by 0.01 deg/s per minute", read both ways: a random walk
# whose std after a minute is 0.01 deg/s, or a steady ramp of 0.01 deg/s each minute
# (0.1 deg/s after ten). Integrated without the rest windows the ramp alone costs 19-23
# degrees over the ten minutes (a build with DEFAULT_GYRO_REST_RATE_CDPS=-1, seeds 1-3).
WANDER = {"walk": (), "ramp": ("--gyro-wander", "0", "--gyro-drift", "0.01")}


@pytest.mark.parametrize("wander", sorted(WANDER))
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_heading_stays_within_10_degrees_over_10_minutes(sil, tmp_path, seed, wander) -> None:
    raw, summary, headings = run_gyro_sil(sil, tmp_path, TEN_MINUTES, seed, *WANDER[wander])
    chip = summary["gyro"]["per_node"]["0"]
    assert abs(chip["initial_bias_dps"]) == 1.0  # the worst case of "up to 1 deg/s"
    firmware = summary["gyro_last_boot"]["0"]
    assert firmware["calibrated"] and firmware["read_failures"] == 0
    # >= 100 Hz: 200 reads a second, from the calibration at boot (4 s before t = 0) on.
    assert firmware["reads"] >= 200 * TEN_MINUTES
    # The at-rest calibration removed the initial bias; the rest windows followed its wander.
    assert abs(firmware["bias_dps"] - chip["final_bias_dps"]) < 0.02

    messages = timed_messages(raw)
    readings = [m for _, m in messages if isinstance(m, Reading) and m.node_id == 0]
    fixes = [(t, m) for t, m in messages if isinstance(m, Heading)]
    assert len(fixes) == len(readings) >= 20 * TEN_MINUTES - 20  # one per reading, 20 Hz
    assert all(m.usable for _, m in fixes)  # calibrated before the port opened, no faults
    t = np.array([t for t, _ in fixes])
    est = np.array([m.heading_deg for _, m in fixes])
    truth = true_heading(headings, 0, t)
    turned = np.abs(np.diff(truth)).sum()
    assert turned > 3000  # the robot really turned: many full turns' worth
    err = error_after_offset(t, est, truth)
    print(f"{wander} seed {seed}: max heading error {err.max():.2f} deg after offset, "
          f"p95 {np.percentile(err, 95):.2f} deg, {turned:.0f} deg turned, "
          f"bias true {chip['final_bias_dps']:+.4f} estimated {firmware['bias_dps']:+.4f} deg/s")
    assert err.max() <= 10.0


def test_an_old_decoder_keeps_every_reading(sil, tmp_path, monkeypatch) -> None:
    """A CCU of firmware 2.0 (no HEADING type) skips each HEADING as an unknown type."""
    raw, _, _ = run_gyro_sil(sil, tmp_path, 30.0, 4)
    new = timed_messages(raw)
    monkeypatch.delitem(protocol._BODY_DECODERS, protocol.MSG_HEADING)
    decoder = FrameDecoder()
    old = [m for rec in read_raw_log(raw).records if rec.kind == KIND_SERIAL
           for m in decoder.feed(rec.payload)]
    headings = sum(isinstance(m, Heading) for _, m in new)
    assert headings > 500
    assert [m for m in old if isinstance(m, Reading)] == \
        [m for _, m in new if isinstance(m, Reading)]
    assert decoder.stats.unknown_type == headings
    assert decoder.stats.crc_failures == decoder.stats.malformed == 0


def test_an_i2c_outage_is_flagged_and_survived(sil, tmp_path) -> None:
    raw, summary, headings = run_gyro_sil(sil, tmp_path, 40.0, 5, "--gyro-outage", "10:12")
    firmware = summary["gyro_last_boot"]["0"]
    assert firmware["read_failures"] == 1 and firmware["setups_failed"] >= 1
    fixes = [(t, m) for t, m in timed_messages(raw) if isinstance(m, Heading)]
    during = [m for t, m in fixes if 10.05 < t < 12.0]
    assert during and not any(m.usable for m in during)
    after = [(t, m) for t, m in fixes if t > 14.0]
    assert after and all(m.usable for _, m in after)  # set up again, still calibrated


def test_a_simulated_session_through_the_sil_carries_the_gyro(sil, tmp_path) -> None:
    """host.sim session --sil --gyro: the simulator's robot, its travel heading as the
    simulated gyro's truth, raw.bin with a HEADING per target reading."""
    from host.sim.sil_recording import GYRO_TRUTH_FILE, simulate_recording

    out = simulate_recording(tmp_path / "session", day=0, minutes=3.0, seed=5, gyro=True)
    messages = timed_messages(out / "raw.bin")
    readings = [m for _, m in messages if isinstance(m, Reading) and m.node_id == 0]
    fixes = [(t, m) for t, m in messages if isinstance(m, Heading)]
    assert len(fixes) == len(readings) > 3500 and all(m.usable for _, m in fixes)
    t = np.array([t for t, _ in fixes])
    truth = true_heading(out / GYRO_TRUTH_FILE, 0, t)
    err = error_after_offset(t, np.array([m.heading_deg for _, m in fixes]), truth)
    assert np.abs(np.diff(truth)).sum() >= 45  # the path turned at a corner at least
    assert err.max() <= 10.0


def test_gyro_without_sil_is_refused(tmp_path) -> None:
    proc = subprocess.run([sys.executable, "-m", "host.sim", "session", "--out",
                           str(tmp_path / "s"), "--gyro"], cwd=ROOT, capture_output=True,
                          text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "host.sim: error: --gyro needs --sil (the gyro is simulated in the firmware's SIL)"]
