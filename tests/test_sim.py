"""The simulator: determinism, physical sanity, the ESP8266's beacon hold, the CLI."""

import csv
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from host.core.camera_file import read_camera
from host.core.session import load_session
from host.sim.__main__ import main
from host.sim.crb import range_crb_m, scenario_bounds
from host.sim.generate import build_world, rng_for, simulate
from host.sim.motion import make_trajectory
from host.sim.radio import RSSI_FAILURE, body_block_loss
from host.sim.scenario import ScenarioError, load_scenario, scenario_from_dict
from host.sim.session_files import write_sim_session
from host.sim.stats import link_stats

DEFAULT_SCENARIO = Path(__file__).resolve().parents[1] / "host/sim/scenarios/default.json"
SESSION_FILES = ("session.json", "ticks.csv", "camera.csv", "traces.csv", "truth.csv")


def _with_radio(**changes):
    s = load_scenario()
    return dataclasses.replace(s, radio=dataclasses.replace(s.radio, **changes))


def _traces(path: Path) -> dict[int, list[tuple[float, int]]]:
    out: dict[int, list[tuple[float, int]]] = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            out.setdefault(int(row["node_id"]), []).append((float(row["t_s"]),
                                                            int(row["rssi_dbm"])))
    return out


@pytest.mark.slow
def test_same_seed_gives_byte_identical_files_and_another_seed_does_not(tmp_path):
    for parent in ("a", "b"):
        assert main(["session", "--out", str(tmp_path / parent / "s"), "--minutes", "3",
                     "--seed", "7", "--day", "2"]) == 0
    assert main(["session", "--out", str(tmp_path / "c" / "s"), "--minutes", "3",
                 "--seed", "8", "--day", "2"]) == 0
    for name in SESSION_FILES:
        a = (tmp_path / "a" / "s" / name).read_bytes()
        assert a == (tmp_path / "b" / "s" / name).read_bytes(), name
    assert (tmp_path / "a/s/ticks.csv").read_bytes() != (tmp_path / "c/s/ticks.csv").read_bytes()


def test_session_reads_back_through_the_session_format(tmp_path):
    out = write_sim_session(simulate(load_scenario(), day_index=1, minutes=2, seed=3), tmp_path)
    session = load_session(out)
    meta = session.meta
    assert meta.source == "sim" and meta.tick_s == 0.05
    assert meta.extra["day"] == 1 and meta.extra["seed"] == 3
    assert meta.node_ids == (0, 1, 2, 3, 4) and meta.target_ids == (0,)
    ticks = session.ticks
    assert len(ticks) == 2 * 60 * 20
    assert np.allclose(np.diff(ticks.t_s), 0.05)
    assert np.nanmax(ticks.rssi_dbm) < 0  # dBm, negative, never the failure value
    camera = read_camera(out / "camera.csv")
    assert abs(len(camera) - 2 * 60 * 20) <= 1
    assert any(s.quality == 0 for s in camera) or len(camera) < 3000


def test_simulated_camera_csv_carries_the_true_heading(tmp_path):
    """The marker's heading in camera.csv is the path's heading (detector noise 0.7 deg),
    empty in gaps and on frames locked onto a distractor."""
    result = simulate(load_scenario(), day_index=0, minutes=2, seed=5)
    out = write_sim_session(result, tmp_path)
    camera = read_camera(out / "camera.csv")
    meta = load_session(out).meta
    assert meta.camera["marker"]["followed"] == 7
    trajectory = make_trajectory(load_scenario().motion, 120.0, rng_for(5, "motion", 0))
    seen = [s for s in camera if s.heading_source == "marker"]
    assert len(seen) > 0.9 * len(camera) and all(s.marker_id == 7 for s in seen)
    true = trajectory.heading_deg(np.array([s.t_s for s in seen]))
    error = (np.array([s.heading_deg for s in seen]) - true + 180.0) % 360.0 - 180.0
    assert 0.4 < float(np.sqrt(np.mean(error ** 2))) < 1.0
    glitches = {round(float(t), 4) for t in result.camera.t_s[result.camera.glitch]}
    for s in camera:
        if s.quality == 0 or round(s.t_s, 4) in glitches:
            assert s.heading_source == "none" and np.isnan(s.heading_deg)


@pytest.mark.slow
def test_rssi_falls_with_distance_on_average():
    # Pooled over the four furniture layouts the shadowing averages out and the
    # fitted slope comes back close to the model's -10 n dB per decade.
    base = load_scenario()
    scenario = dataclasses.replace(base, motion=dataclasses.replace(
        base.motion, pattern="random", speed_mps=0.3, step_m=0.0))
    logd, rssi = [], []
    for day in range(4):
        r = simulate(scenario, day_index=day, minutes=10, seed=day)
        x = r.ticks.rssi_dbm[:, 0]
        ok = np.isfinite(x)
        d = np.hypot(r.truth_xy[0][:, 0] - base.wap[0], r.truth_xy[0][:, 1] - base.wap[1])
        logd.append(np.log10(d[ok]))
        rssi.append(x[ok])
    logd, rssi = np.concatenate(logd), np.concatenate(rssi)
    slope = np.polyfit(logd, rssi, 1)[0]
    expected = -10.0 * base.radio.path_loss_exponent
    assert expected - 10.0 < slope < expected + 10.0
    near, far = rssi[logd < np.log10(1.5)].mean(), rssi[logd > np.log10(2.5)].mean()
    assert near > far + 3.0


def test_values_change_only_on_beacons():
    # Noisy readings change on nearly every beacon, so the share of 50 ms ticks
    # that change is bounded by 50 ms / 102.4 ms and equals the trace's changes.
    scenario = _with_radio(target_measurement_sigma_db=3.0, reference_measurement_sigma_db=3.0)
    r = simulate(scenario, minutes=5, seed=1)
    for j, node_id in enumerate(r.ticks.node_ids):
        x = r.ticks.rssi_dbm[:, j]
        x = x[np.isfinite(x)]
        tick_changes = np.mean(np.diff(x) != 0)
        assert 0.35 < tick_changes <= 0.05 / 0.1024 + 0.01
        trace = r.traces[node_id]
        valid = trace.rssi[trace.rssi != RSSI_FAILURE]
        trace_changes = np.count_nonzero(np.diff(valid)) / len(x)
        assert abs(tick_changes - trace_changes) < 0.03
        gaps = np.diff(trace.t_s)
        assert abs(np.median(gaps) - 0.1024) < 1e-6  # one row per heard beacon


def test_failed_reads_reach_the_trace_as_31_but_never_a_tick(tmp_path):
    scenario = _with_radio(failure_prob=0.05)
    out = write_sim_session(simulate(scenario, minutes=1, seed=2), tmp_path)
    traces = _traces(out / "traces.csv")
    assert all(any(v == RSSI_FAILURE for _, v in rows) for rows in traces.values())
    ticks = load_session(out).ticks
    assert not np.any(ticks.rssi_dbm == RSSI_FAILURE)
    for j, node_id in enumerate(ticks.node_ids):
        seen = {v for _, v in traces[node_id]}
        values = ticks.rssi_dbm[:, j]
        assert set(values[np.isfinite(values)].astype(int)) <= seen
    age = ticks.age_s[np.isfinite(ticks.age_s)]
    assert np.median(age) < 0.05 and age.max() > 0.06  # failures make values older


def test_robot_body_blocks_a_reference_link():
    robots = np.array([[[1.14, 1.376], [1.14, 1.10], [1.14, 0.0]]])  # on, near, far
    loss = body_block_loss((2.28, 1.376), (0.0, 1.376), robots, 0.17, 4.0, 0.123)
    assert loss[0] == pytest.approx(4.0)
    assert 0.0 < loss[1] < 4.0
    assert loss[2] == 0.0


def test_days_have_different_shadowing_and_the_field_has_its_sigma():
    scenario = load_scenario()
    fields = [build_world(scenario, k).shadowing.grid_db for k in range(4)]
    for f in fields:
        assert f.std() == pytest.approx(scenario.radio.shadowing_sigma_db, rel=1e-6)
    for a in range(4):
        for b in range(a + 1, 4):
            assert abs(np.corrcoef(fields[a].ravel(), fields[b].ravel())[0, 1]) < 0.2
    # Gudmundson: neighbours a decorrelation distance apart correlate about e^-1.
    g, step = fields[0], scenario.radio.shadowing_grid_m
    lag = int(round(scenario.radio.shadowing_decorrelation_m / step))
    rho = np.corrcoef(g[:, :-lag].ravel(), g[:, lag:].ravel())[0, 1]
    assert 0.15 < rho < 0.6


def test_extra_targets_get_ids_from_5_and_their_own_truth(tmp_path):
    out = tmp_path / "multi"
    assert main(["session", "--out", str(out), "--minutes", "1", "--targets", "2"]) == 0
    meta = load_session(out).meta
    assert meta.target_ids == (0, 5, 6)
    assert (out / "truth_5.csv").is_file() and (out / "truth_6.csv").is_file()
    assert set(_traces(out / "traces.csv")) == {0, 1, 2, 3, 4, 5, 6}
    main_xy = (out / "truth.csv").read_text().splitlines()[1:]
    other_xy = (out / "truth_5.csv").read_text().splitlines()[1:]
    assert len(main_xy) == len(other_xy) and main_xy[0] != other_xy[0]  # robots apart


def test_cramer_rao_bound():
    assert range_crb_m(2.0, 4.0, 2.0) == pytest.approx(np.log(10) / 10 * 2.0 * 2.0)
    assert range_crb_m(2.0, 4.0, 2.0, samples=4) == pytest.approx(range_crb_m(2.0, 4.0, 2.0) / 2)
    bounds = scenario_bounds(load_scenario(), [1.0, 2.0])
    assert bounds[1].crb_m == pytest.approx(2 * bounds[0].crb_m)
    assert {b.node_id for b in bounds if b.role == "reference"} == {1, 2, 3, 4}


@pytest.mark.slow
def test_cli_help_runs_as_a_module():
    for sub in ([], ["session"], ["frames"], ["stats"], ["crb"]):
        done = subprocess.run([sys.executable, "-m", "host.sim", *sub, "--help"],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 0 and "usage:" in done.stdout


@pytest.mark.parametrize("text, message", [
    ("{", "not valid JSON"),
    ('{"name": "x"}', "missing"),
    (None, "unknown key(s) rician_kdb"),
    ("[]", "expected an object"),
])
def test_bad_scenario_is_a_one_line_error(tmp_path, capsys, text, message):
    if text is None:
        raw = json.loads(DEFAULT_SCENARIO.read_text())
        raw["radio"] = {"rician_kdb": 3}
        text = json.dumps(raw)
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    assert main(["session", "--out", str(tmp_path / "s"), "--scenario", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("host.sim: error: ") and "\n" not in err and message in err
    assert not (tmp_path / "s").exists()


def test_impossible_worlds_are_rejected():
    raw = json.loads(DEFAULT_SCENARIO.read_text())
    raw["nodes"].append({"node_id": 1, "role": "reference", "x_m": 0.0, "y_m": 0.0})
    with pytest.raises(ScenarioError, match="unique"):
        scenario_from_dict(raw)
    days = len(load_scenario().days)
    with pytest.raises(ScenarioError, match=f"day {days}"):
        simulate(load_scenario(), day_index=days, minutes=1)


def test_existing_session_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["session", "--out", str(out), "--minutes", "0.5"]) == 0
    before = (out / "ticks.csv").read_bytes()
    assert main(["session", "--out", str(out), "--minutes", "0.5", "--seed", "4"]) == 2
    assert "already holds a session" in capsys.readouterr().err
    assert (out / "ticks.csv").read_bytes() == before


@pytest.mark.slow
def test_stats_json_and_frames(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["session", "--out", str(out), "--minutes", "2"]) == 0
    capsys.readouterr()
    assert main(["stats", str(out), "--interval", "0.12", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    node0 = doc["sessions"][0]["nodes"][0]
    assert doc["sessions"][0]["row_interval_s"] == pytest.approx(0.12, abs=1e-6)
    assert node0["node_id"] == 0 and 0 < node0["change_fraction"] < 1
    frames = tmp_path / "frames"
    assert main(["frames", "--out", str(frames), "--count", "3"]) == 0
    assert len(list(frames.glob("frame_*.png"))) == 3
    rows = (frames / "frames.csv").read_text().splitlines()
    assert rows[0] == "frame,t_s,x_m,y_m,heading_deg,u_px,v_px" and len(rows) == 4
    assert "pixel_to_metre" in json.loads((frames / "homography.json").read_text())
    marked = tmp_path / "marked"
    assert main(["frames", "--out", str(marked), "--count", "3", "--marker", "7"]) == 0
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(
        cv2.aruco.DICT_4X4_50))
    _, ids, _ = detector.detectMarkers(cv2.imread(str(marked / "frame_00002.png")))
    assert ids is not None and ids.ravel().tolist() == [7]


SIL = Path(__file__).resolve().parents[1] / "firmware/build/sil/rssi_sil"


@pytest.mark.skipif(not SIL.is_file(), reason="firmware SIL not built (make sil)")
def test_traces_drive_the_firmware_sil_and_its_readings_carry_trace_values(tmp_path):
    from host.link.protocol import Reading, decode_all
    from host.link.rawlog import read_raw_log, serial_bytes

    out = write_sim_session(simulate(load_scenario(), minutes=0.5, seed=5), tmp_path / "s")
    raw = tmp_path / "raw.bin"
    done = subprocess.run([str(SIL), "--trace", str(out / "traces.csv"), "--out", str(raw),
                           "--seed", "1"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    messages, stats = decode_all(serial_bytes(read_raw_log(raw)))
    assert stats.crc_failures == 0
    readings = [m for m in messages if isinstance(m, Reading) and m.valid]
    traces = _traces(out / "traces.csv")
    assert {r.node_id for r in readings} == set(traces)
    held = {node: {v for _, v in rows} for node, rows in traces.items()}
    for r in readings:  # every value the firmware forwarded is one the chip held
        assert r.rssi_dbm in held[r.node_id]
    assert len(readings) > 0.9 * 5 * 30 * 20  # five nodes at 20 Hz for 30 s


def test_fading_decorrelates_within_a_wavelength():
    # Rayleigh-like scatter (K = -20 dB): the complex gain along a line follows
    # Clarke's J0(2 pi d / lambda): ~1 at 1 mm, ~0 at 0.38 lambda (J0's first zero).
    from host.sim.radio import draw_fading, wavelength_m

    params = dataclasses.replace(load_scenario().radio, rician_k_db=-20.0)
    lam = wavelength_m(params.frequency_ghz)
    rng = np.random.default_rng(0)
    s = np.arange(0.0, 20 * lam, 0.001)
    xy = np.column_stack([s, np.zeros_like(s)])

    def corr(lag_m: float) -> float:
        k = int(round(lag_m / 0.001))
        values = []
        for _ in range(40):
            f = draw_fading(params, rng)
            g = 10 ** (f.gain_db(xy, (0.0, 50.0)) / 20)  # amplitude; WAP far away
            values.append(np.corrcoef(g[:-k], g[k:])[0, 1])
        return float(np.mean(values))

    assert corr(0.001) > 0.95
    assert abs(corr(0.383 * lam)) < 0.25


def test_lawnmower_stays_in_its_region_stops_and_goes_and_turns_at_the_edge():
    from host.sim.generate import rng_for
    from host.sim.motion import make_trajectory

    p = load_scenario().motion
    traj = make_trajectory(p, 600.0, rng_for(0, "motion", 0))
    t = np.arange(0.0, 600.0, 0.05)
    xy = traj.position(t)
    r = p.region
    assert (xy[:, 0] >= r.x_min - 1e-9).all() and (xy[:, 0] <= r.x_max + 1e-9).all()
    assert (xy[:, 1] >= r.y_min - 1e-9).all() and (xy[:, 1] <= r.y_max + 1e-9).all()
    speed = np.hypot(*np.diff(xy, axis=0).T) / 0.05
    assert speed.max() <= p.speed_mps + 1e-6
    assert np.mean(speed < 1e-6) > 0.7  # parked most of the time, as the authors' robot
    # The authors' pace on their rows' true times: a 1.8 m pass in about 2.2 minutes
    # (docs/simulator.md).
    pace = np.sum(speed) * 0.05 / 600.0  # mean speed over the session, m/s
    assert 0.011 < pace < 0.016
    # Passes run along y and reverse only at the region's edge.
    vy = np.diff(xy[:, 1])
    moving = np.abs(vy) > 1e-9
    flips = np.flatnonzero(np.sign(vy[moving][1:]) != np.sign(vy[moving][:-1]))
    ys = xy[1:, 1][moving][flips]
    assert len(flips) >= 1
    assert np.all(np.minimum(abs(ys - r.y_min), abs(ys - r.y_max)) < 0.05)


def test_every_lane_is_driven_both_ways_and_the_camera_reports_the_heading():
    """The heading is not a function of place (issue 22): each lane is driven up and down
    in turn, and the camera's heading is the direction of travel, to its noise."""
    from host.sim.generate import rng_for
    from host.sim.motion import make_trajectory

    p = load_scenario().motion
    traj = make_trajectory(p, 7200.0, rng_for(0, "motion", 0))
    t = np.arange(0.0, 7200.0, 0.5)
    xy, heading = traj.position(t), traj.heading_deg(t)
    along = np.abs(np.abs(heading) - 90.0) < 1.0  # on a lane, not between lanes
    directions = {}
    for x, h in zip(np.round(xy[along, 0], 2), np.sign(heading[along]), strict=True):
        directions.setdefault(x, set()).add(h)
    assert len(directions) == 5 and all(d == {-1.0, 1.0} for d in directions.values())
    r = simulate(load_scenario(), minutes=10, seed=4)
    cam = r.camera
    seen = np.isfinite(cam.heading_deg)
    assert not seen[cam.quality == 0].any() and seen.mean() > 0.9
    # The session's own trajectory (the motion stream of session seed 4, target 0).
    path = make_trajectory(p, 600.0, rng_for(4, "motion", 0))
    error = (cam.heading_deg[seen] - path.heading_deg(cam.t_s[seen]) + 180.0) % 360.0 - 180.0
    assert 0.4 < np.sqrt(np.mean(error ** 2)) < 1.0  # camera.heading_noise_deg 0.7


def test_camera_track_has_mm_noise_glitch_jumps_and_gaps():
    r = simulate(load_scenario(), minutes=10, seed=4)
    cam = r.camera
    truth = np.column_stack([np.interp(cam.t_s, r.truth_t, r.truth_xy[0][:, k]) for k in (0, 1)])
    err = np.hypot(cam.x_m - truth[:, 0], cam.y_m - truth[:, 1])
    good = (cam.quality > 0) & ~cam.glitch
    assert 0.0003 < np.sqrt(np.mean(err[good] ** 2)) < 0.003  # millimetres
    assert cam.glitch.any() and (err[cam.glitch] > 0.3).all()  # jumps onto the distractor
    gaps = cam.quality == 0
    assert gaps.any() and np.isnan(cam.x_m[gaps]).all()


@pytest.mark.slow
def test_one_mount_for_every_session_can_be_asked_for_in_a_scenario():
    """`radio.target_mount_per_session: false` brings back one mount (the old simulator);
    a value that is not true or false is refused by name."""
    raw = json.loads(DEFAULT_SCENARIO.read_text())
    raw["radio"] = {"target_mount_per_session": False}
    fixed = scenario_from_dict(raw)
    assert fixed.radio.target_mount_per_session is False
    assert load_scenario().radio.target_mount_per_session is True
    # one mount: every session's RSSI runs the same way against the camera (all ahead)
    lags = [link_stats(simulate(fixed, 0, 20.0, seed=s).ticks, 0).peak_lag_s for s in range(6)]
    assert all(lag < 0 for lag in lags), lags
    raw["radio"] = {"target_mount_per_session": "no"}
    with pytest.raises(ScenarioError, match="target_mount_per_session: expected true or false"):
        scenario_from_dict(raw)
