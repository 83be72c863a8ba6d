"""Per-tick distance estimates for every target node, in one onnxruntime call per tick.

Readings arrive one at a time (`add`); every tick (`tick`) the latest value and
age of every node is sampled into a short history of W ticks, each target's
window (the target's column, then the model's reference nodes) is gathered
from it with one numpy fancy-index, and all windows that can be trusted go to
the model in a single batch. The reference nodes are shared by every target,
so their readings are stored once, not once per target.

Trust rules, checked per target and tick:
- a window that holds a node never heard gets no estimate, unless its newest
  WARM_UP_S seconds or more hold every node (the start of a run, before the window is
  full): then the older rows are filled with each column's mean over the rows it has
  (so a running mean over the window is the mean over what it holds), the estimate is
  marked degraded ("warming up: ..."), and the filter weighs its evidence by
  sqrt(rows held / W) and its interval grows by WARM_UP_WIDEN_M * (1 - rows held /
  W)^2 a side, so the stated interval starts wide and narrows as the window fills
  (host.runtime.warm_up);
- a window holding any value older than `max_age_s` gets no estimate (not a guess);
- an estimate while some node has been silent longer than `stale_after_s` is
  marked degraded, naming the node;
- a window whose raw RSSI the references cannot show gets no estimate and the status
  `implausible` with its reason (the rules: host.runtime.plausibility).

Garbage never enters a window: a reading outside the chip's range
(RSSI_MIN_DBM..RSSI_MAX_DBM, so never 0 or the failure value +31) is rejected
whatever its flags, and readings from nodes the model has no column for (a
reference id not in its layout, a target not among `only_targets` when the
recording names its targets) are ignored; both are counted.
The estimate a target gets is the forward filter's (host.estimation.tracker): the model's
bin probabilities are its evidence, the model's metadata gives the motion prior (a
random walk's diffusion, smeared or composing, or an older file's box speed) and the
calibration fitted on held-out folds; `distance_m` is the posterior
median, `interval_lo_m`/`interval_hi_m` its stated central interval and `confidence`
the posterior probability of the bin holding it. The model's own arg-max stays in
`raw_distance_m`. A model whose metadata carries no calibration (exported before it
was stored) is tracked uncalibrated (T = 1, speed 0.5 m/s): `calibrated` says so.
The window is made as training made it, by the streaming form of the model's
ModelInput (host.estimation.model_input: running centre, the references' level,
zeroed references), the same code as training's and the held replay's batch form.
With a heading in force for a target, the target's reading minus the pattern
g(heading) is evidence of its own, through the path-loss law of the corrected reading
(host.runtime.heading_evidence holds both, per target). The network reads the
corrected reading only where its metadata says it was trained on one
(`heading_corrected`); a network trained on readings with g in them reads them as they
come, as it was calibrated. Each result's `pattern` says, per target, how settled the
pattern is and whether the law is warm.
Boards grouped as one target (`target_groups`, the first id naming it) are fused into
that target's reading as they arrive (host.estimation.boards).
The filter takes a target's evidence only at ticks that bring a new reading of it: a
held reading (a coordinator or a recording slower than the tick) repeats evidence the
filter has, and counting it again would make one held second as sure as twenty readings.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from host.core.defaults import (
    HEADING_MAX_AGE_S,
    MAX_AGE_S,
    STALE_AFTER_S,
    WARM_UP_S,
)
from host.core.roles import ROLE_TARGET
from host.estimation.antenna import HeadingPattern
from host.estimation.boards import BoardGroups
from host.estimation.model_input import column_order
from host.estimation.path_loss import PathLossSettings
from host.estimation.tracker import BinTracker, TrackEstimate
from host.link.heading_input import (
    SOURCE_GYRO,
    HeadingRecord,
    HeadingSource,
    HeadingSources,
    HeadingStore,
    HeadingWatch,
)
from host.link.protocol import RSSI_MAX_DBM, RSSI_MIN_DBM
from host.link.ticks import TickAssembler
from host.runtime.heading_evidence import PATH_LOSS, HeadingEvidence
from host.runtime.onnx_model import DistanceModel
from host.runtime.plausibility import PlausibleLevels
from host.runtime.tick_result import (
    STATUS_DEGRADED,
    STATUS_IMPLAUSIBLE,
    STATUS_NONE,
    STATUS_OK,
    TickResult,
    has_estimate,
)
from host.runtime.track_settings import track_settings
from host.runtime.warm_up import rows_held, warm_up_interval, warm_up_weight


class LiveEstimator:
    """Readings in, `TickResult`s out; targets are learned from the stream."""

    def __init__(self, model: DistanceModel, stale_after_s: float = STALE_AFTER_S,
                 max_age_s: float = MAX_AGE_S, target_ids: Sequence[int] = (),
                 only_targets: Sequence[int] | None = None, track: bool = True,
                 interval: float | None = None, headings: Sequence[HeadingSource] = (),
                 heading_max_age_s: float = HEADING_MAX_AGE_S,
                 antenna: HeadingPattern | None = None,
                 target_groups: Sequence[Sequence[int]] = (),
                 path_loss: PathLossSettings | None = PATH_LOSS) -> None:
        if not 0 < stale_after_s <= max_age_s:
            raise ValueError(f"need 0 < --stale-after ({stale_after_s}) <= --max-age "
                             f"({max_age_s})")
        self.model = model
        self.window = model.meta.window
        self.stale_after_s = stale_after_s
        self.max_age_s = max_age_s
        self.reference_ids = tuple(model.meta.reference_ids)
        self._target_col = model.meta.target_column
        self.target_ids: list[int] = []
        self._known_targets: set[int] = set()
        self.node_ids: tuple[int, ...] = self.reference_ids
        self.assembler = TickAssembler(self.node_ids)
        self._rssi_hist = np.full((self.window, len(self.node_ids)), np.nan, np.float32)
        self._raw_hist = np.full_like(self._rssi_hist, np.nan)  # dBm as read (the gates)
        self._age_hist = np.full_like(self._rssi_hist, np.nan)
        self._settled = PlausibleLevels(len(self.reference_ids))
        self.implausible_ticks = 0  # target rows flagged implausible
        self._pos = 0  # next history row to write
        self._filled = 0  # ticks recorded so far (saturates at W)
        # rows a window must hold (every node) for a warming-up estimate
        self._warm_rows = min(self.window, max(1, math.ceil(WARM_UP_S / model.meta.tick_s)))
        self._columns = np.zeros((0, model.meta.n_nodes), dtype=np.int64)
        self._ignored_before = 0  # unknown-node readings counted by replaced assemblers
        # None: any node with the target role becomes a target on sight (a live port);
        # else only these (a recording whose session.json names its targets).
        self.only_targets = None if only_targets is None else {int(t) for t in only_targets}
        self.rejected_readings = 0  # outside the chip's range: never used
        self.ignored_targets = 0  # readings of targets not in only_targets
        self.ignored_target_ids: set[int] = set()  # those targets' ids
        self.settings, self.calibrated = track_settings(model.meta, interval)
        self.tracker = BinTracker(model.meta.bin_edges_m, self.settings) if track else None
        # The model's input, tick by tick: node_ids start with the references, whose
        # level it keeps; in a window the references are every column but the target's.
        self.model_input = model.meta.model_input.stream(len(self.node_ids),
                                                    range(len(self.reference_ids)))
        self._window_refs = [j for j in range(model.meta.n_nodes) if j != self._target_col]
        self._heard_at = np.zeros(0)  # per target: receive time of the evidence last used
        # Headings: any outside source first, the boards' gyros (HEADING frames,
        # add_heading) when it has none within its limit.
        self.gyro_headings = HeadingStore(SOURCE_GYRO, heading_max_age_s)
        self.headings = HeadingSources([*headings, self.gyro_headings])
        self._external_headings = bool(headings)
        self._heading_watch = HeadingWatch()
        self.heading_notes: list[str] = []  # changes of use since the last take_heading_notes
        # Per target, from its first heading: the pattern removed from its readings and
        # the path-loss law of what that leaves (host.runtime.heading_evidence).
        self.heading_evidence = HeadingEvidence(antenna, path_loss)
        # The network reads the corrected reading only if it was trained on one (a model
        # file from before the field has none: readings with g in them).
        self._input_corrected = bool(getattr(model.meta, "heading_corrected", False))
        # Boards on one robot fused as one target (host.estimation.boards).
        self.boards = BoardGroups(target_groups, max_age_s) if target_groups else None
        self.add_targets(target_ids)

    # --- readings ---------------------------------------------------------------------

    def add(self, t_s: float, node_id: int, rssi_dbm: float, is_target: bool = False) -> None:
        """One valid reading received at t_s (host clock); new targets join on sight
        (only those in `only_targets`, when given). Implausible RSSI is rejected."""
        if not (math.isfinite(rssi_dbm) and RSSI_MIN_DBM <= rssi_dbm <= RSSI_MAX_DBM):
            self.rejected_readings += 1
            return
        if self.boards is not None and self.boards.target_of(node_id) is not None:
            node_id, rssi_dbm = self.boards.fuse(t_s, node_id, rssi_dbm)
            is_target = True
        if is_target and node_id not in self._known_targets:
            if self.only_targets is not None and node_id not in self.only_targets:
                self.ignored_targets += 1
                self.ignored_target_ids.add(node_id)
                return
            self.add_targets([node_id])
        self.assembler.add(t_s, node_id, rssi_dbm)  # it counts ids it does not know

    def add_heading(self, t_s: float, node_id: int, heading_deg: float) -> None:
        """A target board's gyro heading received at t_s (host clock)."""
        self.gyro_headings.put(HeadingRecord(t_s, node_id, heading_deg))

    def take_heading_notes(self) -> list[str]:
        """Lines saying which targets' headings started or stopped being used, and why."""
        notes, self.heading_notes = self.heading_notes, []
        return notes

    def add_targets(self, target_ids: Sequence[int]) -> None:
        """Give new targets a column; their history starts empty (no estimate until full)."""
        # A reference id claiming to be a target is a misconfigured node: it stays a reference.
        new = [int(t) for t in dict.fromkeys(target_ids)
               if t not in self._known_targets and t not in self.reference_ids]
        if not new:
            return
        self.target_ids += new
        self._known_targets.update(new)
        self._grow(tuple(new))

    @property
    def ignored_readings(self) -> int:
        """Readings from nodes that are neither a target nor a reference the model uses."""
        return self._ignored_before + self.assembler.unknown_node_readings + \
            self.ignored_targets

    def target_heard(self) -> bool:
        """Whether any target has given a reading yet."""
        rssi, _ = self.assembler.sample(0.0)
        return any(np.isfinite(rssi[j]) for j, n in enumerate(self.node_ids)
                   if n in self._known_targets)

    def unheard_references(self) -> list[int]:
        """The model's reference nodes with no reading yet."""
        rssi, _ = self.assembler.sample(0.0)
        return [r for j, r in enumerate(self.node_ids)
                if r in self.reference_ids and not np.isfinite(rssi[j])]

    def _grow(self, new: tuple[int, ...]) -> None:
        old = self.assembler
        self._ignored_before += old.unknown_node_readings
        self.node_ids = self.node_ids + new
        self.assembler = TickAssembler(self.node_ids)
        # Carry each known node's latest reading over with its receive time intact.
        if old.node_ids:
            rssi, age = old.sample(0.0)
            for j, node_id in enumerate(old.node_ids):
                if np.isfinite(rssi[j]):
                    self.assembler.add(float(-age[j]), node_id, float(rssi[j]))
        pad = np.full((self.window, len(new)), np.nan, np.float32)
        self._rssi_hist = np.concatenate([self._rssi_hist, pad], axis=1)
        self._age_hist = np.concatenate([self._age_hist, pad.copy()], axis=1)
        self._raw_hist = np.concatenate([self._raw_hist, pad.copy()], axis=1)
        self.model_input.grow(len(new))
        self._heard_at = np.concatenate([self._heard_at, np.full(len(new), np.nan)])
        self._columns = self._window_columns()

    def _window_columns(self) -> np.ndarray:
        """(K, N): for each target, the history columns in the model's input order (the
        model's own target id stands for each target in turn)."""
        meta = self.model.meta
        rows = [column_order(self.node_ids, [target if j == self._target_col else n
                                             for j, n in enumerate(meta.node_ids)])
                for target in self.target_ids]
        return np.array(rows, dtype=np.int64).reshape(len(rows), meta.n_nodes)

    # --- ticks ------------------------------------------------------------------------

    def tick(self, t_s: float) -> TickResult:
        rssi, age = self.assembler.sample(t_s)
        heading, heading_age, heading_source = self._headings_at(t_s)
        corrected = self.heading_evidence.corrected(rssi, age, t_s, heading, self.node_ids,
                                                    self.target_ids, self.tracker)
        sample, level = self.model_input.step(t_s, corrected if self._input_corrected
                                              else rssi)
        self._rssi_hist[self._pos] = sample
        self._raw_hist[self._pos] = rssi
        self._age_hist[self._pos] = age
        self._settled.update(t_s, rssi[:len(self.reference_ids)])
        self._pos = (self._pos + 1) % self.window
        self._filled = min(self._filled + 1, self.window)

        order = (self._pos + np.arange(self.window)) % self.window  # oldest row first
        x = self._rssi_hist[order][:, self._columns].transpose(1, 0, 2)  # (K, W, N)
        ages = self._age_hist[order][:, self._columns].transpose(1, 0, 2)
        now_age = ages[:, -1, :]  # (K, N): how old each column's latest reading is now

        k = len(self.target_ids)
        status = np.full(k, STATUS_OK, dtype=np.int8)
        reasons: dict[int, str] = {}
        unheard = np.asarray(np.isnan(x).any(axis=(1, 2)))  # (K,) a window with a gap
        held = rows_held(x)  # (K,) newest rows with every column heard
        warming = unheard & (held >= self._warm_rows)
        for warm in np.flatnonzero(warming).tolist():  # the rows it lacks: columns' means
            gap = self.window - int(held[warm])
            x[warm, :gap] = x[warm, gap:].mean(axis=0)
        unheard &= ~warming
        with np.errstate(invalid="ignore"):
            too_old: np.ndarray = ~unheard & (np.nanmax(ages, axis=(1, 2), initial=0.0)
                                              > self.max_age_s)
            stale = now_age > self.stale_after_s
        status[stale.any(axis=1) | warming] = STATUS_DEGRADED
        status[unheard | too_old] = STATUS_NONE
        for row in np.flatnonzero(status != STATUS_OK).tolist():
            reasons[row] = self._reason(row, x[row], ages[row], now_age[row],
                                        bool(unheard[row]), bool(too_old[row]),
                                        int(held[row]) if warming[row] else 0)
        self._gate_implausible(order, status, reasons)

        distance = np.full(k, np.nan, dtype=np.float32)
        confidence = np.full(k, np.nan, dtype=np.float32)
        chosen = np.full(k, -1, dtype=np.int64)
        raw = np.full(k, np.nan, dtype=np.float32)
        lo, hi = raw.copy(), raw.copy()
        probabilities = np.full((k, self.model.meta.n_classes), np.nan, dtype=np.float32)
        usable = np.flatnonzero(has_estimate(status))
        if len(usable):
            # the tick's one onnxruntime call
            pred = self.model.predict(self.model_input.finish(x[usable], level, self._window_refs))
            raw[usable] = pred.distance_m
            probabilities[usable] = pred.probabilities
            if self.tracker is None:
                distance[usable] = pred.distance_m
                confidence[usable] = pred.confidence
                chosen[usable] = pred.bin
            else:
                weight = warm_up_weight(held[usable], self.window)
                est = self._track(t_s, usable, pred.probabilities, now_age, weight)
                distance[usable] = est.distance_m
                confidence[usable] = est.probability
                chosen[usable] = est.bin
                lo[usable], hi[usable] = warm_up_interval(
                    est.lo_m, est.hi_m, held[usable], self.window, self.model.meta.bin_edges_m)
        return TickResult(t_s=t_s, target_ids=np.array(self.target_ids, dtype=np.int64),
                          node_labels=self.node_labels, status=status, distance_m=distance,
                          confidence=confidence, bin=chosen, ages_s=now_age, reasons=reasons,
                          raw_distance_m=raw, interval_lo_m=lo, interval_hi_m=hi,
                          probabilities=probabilities, rssi_dbm=self._latest(rssi),
                          interval_level=self.settings.interval,
                          heading_deg=heading, heading_age_s=heading_age,
                          heading_source=heading_source,
                          pattern=self.heading_evidence.patterns(self.target_ids))

    def _headings_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """Every target's heading fix at t_s; notes each change of use."""
        k = len(self.target_ids)
        heading = np.full(k, np.nan, dtype=np.float32)
        age = np.full(k, np.nan, dtype=np.float32)
        if not self._external_headings and not self.gyro_headings.accepted:
            return heading, age, ("",) * k  # no heading anywhere: skip the per-target work
        sources = []
        for row, target in enumerate(self.target_ids):
            fix = self.headings.latest(target, t_s)
            if fix.heading_deg is not None:
                heading[row] = fix.heading_deg
            age[row] = fix.age_s
            sources.append(fix.source)
            note = self._heading_watch.changes(target, fix)
            if note is not None:
                self.heading_notes.append(note)
        return heading, age, tuple(sources)

    def _latest(self, rssi: np.ndarray) -> np.ndarray:
        """(K, N) each target's window columns' latest reading in dBm (not centred)."""
        return rssi[self._columns] if len(self._columns) else \
            np.zeros((0, self.model.meta.n_nodes), np.float32)

    def _track(self, t_s: float, usable: np.ndarray, probabilities: np.ndarray,
               now_age: np.ndarray, weight: np.ndarray) -> TrackEstimate:
        """The filter's estimate for `usable` targets, fed only those whose own reading is
        new since their last update (module doc); the others keep their posterior.
        `weight` (per usable row, 1 for a full window) weakens a warming-up window's
        evidence: its temperature is divided by it."""
        tracker = self.tracker
        assert tracker is not None
        heard_at = t_s - now_age[usable, self._target_col].astype(np.float64)
        new = ~(np.abs(heard_at - self._heard_at[usable]) < 1e-6)  # NaN (never): new
        fresh = usable[new]
        if len(fresh):
            temperature = (None if (weight[new] >= 1).all()
                           else self.settings.temperature / weight[new])
            evidence = self.heading_evidence
            laws, dts, likelihood = evidence.likelihoods(t_s, fresh, self.target_ids, tracker)
            post = tracker.update(t_s, fresh, probabilities[new], temperature, likelihood)
            evidence.learn(laws, dts, fresh, post)  # the EM step, with the posterior it gave
            self._heard_at[fresh] = heard_at[new]
        tracker.resize(int(usable.max()) + 1)
        return tracker.summary(tracker.post[usable])

    def describe_tracking(self) -> str:
        """One line: how estimates are filtered and whether the calibration is fitted."""
        if self.tracker is None:
            return "unfiltered: the model's arg-max per window"
        st = self.settings
        motion = {"composing-walk": f"composing random-walk prior q = {st.walk_m2ps:.2g} m²/s",
                  "random-walk": f"random-walk prior q = {st.diffusion_m2ps:.2g} m²/s",
                  "box": f"max speed {st.max_speed_mps:.2f} m/s"}[st.motion_prior]
        how = f"forward filter ({motion}, {st.interval:.0%} interval)"
        if self.calibrated and self.model.meta.tracking.get("tracked"):
            return how + (f", calibrated on held-out folds: T = {st.temperature:g}, "
                          f"spread {st.output_spread_m * 100:.1f} cm")
        if self.calibrated:
            return how + (f", window probabilities calibrated on held-out folds (T = "
                          f"{st.temperature:g}); the filtered interval is not (the model "
                          "was trained without host.train --track, which fits it)")
        return how + ", UNCALIBRATED: the model carries no calibration (T = 1)"

    @property
    def node_labels(self) -> tuple[str, ...]:
        labels = [str(r) for r in self.reference_ids]
        labels.insert(self._target_col, ROLE_TARGET)
        return tuple(labels)

    def _column_names(self, row: int) -> list[str]:
        names = [f"node {r}" for r in self.reference_ids]
        names.insert(self._target_col, f"node {self.target_ids[row]}")
        return names

    def _gate_implausible(self, order: np.ndarray, status: np.ndarray,
                          reasons: dict[int, str]) -> None:
        """Flag windows whose raw RSSI no radio in this room could give (module doc)."""
        raw = self._raw_hist[order][:, self._columns].transpose(1, 0, 2)  # (K, W, N)
        refs = [j for j in range(raw.shape[2]) if j != self._target_col]
        names = [str(r) for r in self.reference_ids]
        for row in np.flatnonzero(has_estimate(status)):
            why = self._settled.implausible(raw[row][:, refs], raw[row][-1], names)
            if why is not None:
                status[row] = STATUS_IMPLAUSIBLE
                reasons[int(row)] = "implausible: " + why
                self.implausible_ticks += 1

    def _reason(self, row: int, x: np.ndarray, ages: np.ndarray, now_age: np.ndarray,
                unheard: bool, too_old: bool, warm_rows: int = 0) -> str:
        names = self._column_names(row)
        if warm_rows and not too_old:
            tick = self.model.meta.tick_s
            return (f"warming up: the window holds {warm_rows * tick:.1f} s of its "
                    f"{self.window * tick:.0f} s (estimate from what it holds, wider "
                    "interval)")
        if unheard:
            missing = [names[j] for j in np.flatnonzero(np.isnan(x).any(axis=0))]
            if self._filled < self.window:
                return f"filling the window ({self._filled}/{self.window} ticks)"
            return "no reading yet in the window from " + ", ".join(missing)
        if too_old:
            oldest = np.nanmax(ages, axis=0)
            old = [f"{names[j]} {oldest[j]:.1f} s" for j in np.flatnonzero(
                oldest > self.max_age_s)]
            return f"data older than --max-age {self.max_age_s:g} s: " + ", ".join(old)
        silent = [f"{names[j]} silent {now_age[j]:.2f} s"
                  for j in np.flatnonzero(now_age > self.stale_after_s)]
        return "degraded: " + ", ".join(silent)
