"""Dataset preparation: filtering, filling, windows, normalisation, bins, fingerprint.

`write_synthetic_session` is shared with the other ML tests: a small session whose
target RSSI follows a log-distance law of a slowly sweeping distance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support.sessions import write_synthetic_session

from host.core.session import SessionError
from host.learning.dataset import (
    DistanceBins,
    Normaliser,
    fingerprint,
    forward_fill,
    load_sessions,
    make_windows,
    median_filter,
    prepare_session,
)


def test_median_filter_removes_a_camera_glitch_and_keeps_gaps() -> None:
    x = np.full(30, 2.0)
    x[10] = 9.0  # a one-frame glitch
    x[20] = np.nan  # a camera gap
    out = median_filter(x, 11)
    assert out[10] == 2.0
    assert np.isnan(out[20])
    assert np.all(out[np.arange(30) != 20] == 2.0)
    with pytest.raises(ValueError):
        median_filter(x, 4)


def test_forward_fill_holds_the_last_reading_and_leaves_leading_gaps() -> None:
    x = np.array([[np.nan, 1.0], [2.0, np.nan], [np.nan, np.nan], [3.0, 4.0]])
    out = forward_fill(x)
    assert np.isnan(out[0, 0])
    np.testing.assert_array_equal(out[1:, 0], [2.0, 2.0, 3.0])
    np.testing.assert_array_equal(out[:, 1], [1.0, 1.0, 1.0, 4.0])


def test_windows_drop_incomplete_ones_and_label_the_last_tick(tmp_path: Path) -> None:
    session = load_sessions(write_synthetic_session(tmp_path / "s"))[0]
    series = prepare_session(session)
    ws = make_windows([series], window=20)
    assert ws.x_dbm.shape[1:] == (20, 5)
    assert ws.end_tick[0] == 3 + 19  # node 2's first report is tick 3
    assert len(ws) == 600 - 19 - 3
    np.testing.assert_allclose(ws.y_m, series.distance_m[ws.end_tick])
    np.testing.assert_array_equal(ws.x_dbm[5, -1], series.rssi_dbm[ws.end_tick[5]])
    assert series.node_ids == (0, 1, 2, 3, 4) and series.node_roles[0] == "target"


def test_normaliser_and_bins_come_from_the_training_part_only() -> None:
    rng = np.random.default_rng(1)
    train = rng.normal(-60, 3, (50, 20, 5)).astype(np.float32)
    norm = Normaliser.fit(train)
    z = norm.apply(train).reshape(-1, 5)
    np.testing.assert_allclose(z.mean(axis=0), 0, atol=1e-4)
    np.testing.assert_allclose(z.std(axis=0), 1, atol=1e-3)
    bins = DistanceBins.fit(np.array([1.0, 4.0]), 30)
    assert len(bins.edges) == 31 and bins.width_m == pytest.approx(0.1)
    np.testing.assert_array_equal(bins.label(np.array([0.5, 1.0, 1.05, 3.99, 4.0, 9.0])),
                                  [0, 0, 0, 29, 29, 29])
    assert bins.centre(np.array([0]))[0] == pytest.approx(1.05)


@pytest.mark.parametrize("windows", [1, 3277, 9000])  # one chunk, a partial and several
def test_normaliser_is_the_same_bits_as_numpy_on_the_whole_float64_array(
        windows: int, monkeypatch: pytest.MonkeyPatch) -> None:
    import host.learning.dataset as dataset

    monkeypatch.setattr(dataset, "NORMALISE_CHUNK_ROWS", 4096)  # several chunks of 9000 x 20
    x = np.random.default_rng(7).normal(-60, 5, (windows, 20, 5)).astype(np.float32)
    flat = x.reshape(-1, 5).astype(np.float64)
    norm = Normaliser.fit(x)
    np.testing.assert_array_equal(norm.mean, flat.mean(axis=0))
    np.testing.assert_array_equal(norm.std, np.maximum(flat.std(axis=0), dataset.STD_FLOOR_DB))
    np.testing.assert_array_equal(norm.apply(x),
                                  ((x - norm.mean) / norm.std).astype(np.float32))


def test_constant_node_does_not_divide_by_zero() -> None:
    x = np.full((4, 20, 5), -50.0, np.float32)
    assert np.all(np.isfinite(Normaliser.fit(x).apply(x)))


def test_fingerprint_tracks_the_data(tmp_path: Path) -> None:
    a = prepare_session(load_sessions(write_synthetic_session(tmp_path / "a", seed=0))[0])
    b = prepare_session(load_sessions(write_synthetic_session(tmp_path / "a", seed=1))[0])
    assert fingerprint([a]) == fingerprint([a])
    assert fingerprint([a]) != fingerprint([b])


def test_authors_csv_is_imported_on_the_fly(tmp_path: Path) -> None:
    csv = tmp_path / "day_sorted.csv"
    lines = [",distance,dt,T,rssi_0,rssi_1,rssi_2,rssi_3,rssi_4"]
    lines += [f"{i},{200 + i},0.12,{0.12 * i:.2f},{50 + i % 3},55,63,61,57" for i in range(40)]
    csv.write_text("\n".join(lines) + "\n")
    sessions = load_sessions(csv)
    assert len(sessions) == 1
    series = prepare_session(sessions[0])
    assert series.rssi_dbm[0, 0] == -50.0  # the authors' positive −dBm, negated
    assert series.distance_m[20] == pytest.approx(2.20)


def test_bad_data_path_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SessionError, match="no such file"):
        load_sessions(tmp_path / "missing")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(SessionError, match="expected a session directory"):
        load_sessions(tmp_path / "notes.txt")
