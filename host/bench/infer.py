"""`python -m host.bench infer`: how fast the CCU turns RSSI into distance estimates.

Four measurements, one table:
- batch-1 latency (p50/p99) of the exported model in onnxruntime against the same
  network in PyTorch eager (normalisation, softmax and arg-max included in both),
  measured in the same run, at 1 thread and at all cores;
- batched throughput (windows/s) of both at batch 1000;
- end-to-end latency from a frame's arrival on a real pty (pyserial) to its
  printed estimate, through the same TickLoop `host.infer` runs;
- tracker: the forward filter's cost (host.estimation.tracker: motion prior, evidence,
  median, interval) per tick and per target-tick, for growing numbers of targets, on
  the model's own bins and tracking settings (the capacity figures include it too);
- capacity: per-tick latency through host.infer's own TickLoop (decode the tick's
  frames from every coordinator link, hand each reading to the estimator, assemble
  every target's window, one onnxruntime call, JSON lines out) for growing numbers
  of targets, and the most targets whose p99 stays within one 50 ms tick.
"""

from __future__ import annotations

import io
import os
import platform
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from host.core.cli import make_parser
from host.core.roles import ROLE_REFERENCE, ROLE_TARGET
from host.link.protocol import FLAG_ASSOCIATED, Reading, encode_frame
from host.link.serial_port import SerialSource
from host.link.source import Chunk, monotonic_clock
from host.runtime.estimator import LiveEstimator, has_estimate
from host.runtime.onnx_model import DistanceModel, default_threads, load_model
from host.runtime.output import JsonLinesWriter
from host.runtime.runner import LINK_ID_STRIDE, TickLoop, settle_heap

DEFAULT_TARGETS = (1, 10, 100, 250, 500, 750, 1000, 1250, 1500, 2000)
TICK_BUDGET_S = 0.05
PARTS = ("latency", "e2e", "capacity", "tracker")
TRACKER_TARGETS = (1, 10, 100, 1000)


def _percentiles_ms(samples: list[float]) -> tuple[float, float]:
    a = np.asarray(samples) * 1e3
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def _time_calls(fn: Callable[[], object], repeats: int, warmup: int = 20) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _torch_network(model: DistanceModel, run: Path | None):  # noqa: ANN202 - torch module
    """The PyTorch side: the training run's weights, or the same architecture freshly built
    (timing does not depend on the weights' values)."""
    import torch

    from export.graph import RawRssiNetwork
    from host.learning.models import build_model

    if run is not None:
        from host.learning.checkpoint import load_checkpoint

        network, _ = load_checkpoint(run)
    else:
        network = build_model(model.meta.model_name, **model.meta.model_kwargs)
    m = model.meta
    wrapped = RawRssiNetwork(network, m.norm_mean, m.norm_std, m.bin_edges_m).eval()

    def run_torch(x: np.ndarray) -> object:
        with torch.inference_mode():
            return wrapped(torch.from_numpy(x))

    return run_torch


def _windows(model: DistanceModel, batch: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-80, -35, (batch, model.meta.window, model.meta.n_nodes)).astype(
        np.float32)


def _latency_rows(onnx: Path, run: Path | None, threads: int, repeats: int
                  ) -> list[tuple[str, str, str]]:
    import torch

    model = load_model(onnx, threads=threads)
    torch.set_num_threads(threads)
    run_torch = _torch_network(model, run)
    x1 = _windows(model, 1)
    ort50, ort99 = _percentiles_ms(_time_calls(lambda: model.predict(x1), repeats))
    pt50, pt99 = _percentiles_ms(_time_calls(lambda: run_torch(x1), repeats))
    xb = _windows(model, 1000)
    n = max(5, repeats // 50)
    ort_t = float(np.median(_time_calls(lambda: model.predict(xb), n, warmup=2)))
    pt_t = float(np.median(_time_calls(lambda: run_torch(xb), n, warmup=2)))
    return [(f"batch-1 latency, {threads} thread(s)",
             f"p50 {ort50:.3f} ms, p99 {ort99:.3f} ms",
             f"p50 {pt50:.3f} ms, p99 {pt99:.3f} ms (ORT/eager p50 = {ort50 / pt50:.2f})"),
            (f"throughput at batch 1000, {threads} thread(s)",
             f"{1000 / ort_t:,.0f} windows/s", f"{1000 / pt_t:,.0f} windows/s")]


def bench_latency(onnx: Path, run: Path | None, repeats: int) -> list[tuple[str, str, str]]:
    rows = []
    for threads in sorted({1, default_threads()}):
        rows += _latency_rows(onnx, run, threads, repeats)
    return rows


# Node ids are one byte on the wire and a coordinator serves at most 10 ESP-NOW peers,
# so a thousand targets means many coordinator links; the benchmark puts up to
# IDS_PER_LINK targets on each (the CCU's work per frame does not depend on how they
# are spread). host.infer knows link k's targets as k * 256 + id (runner.LINK_ID_STRIDE).
IDS_PER_LINK = 250
FIRST_TARGET_ID = 5


def _global_ids(k: int) -> np.ndarray:
    """Target ids for k targets, as host.infer numbers them: link * 256 + the id on the wire."""
    n = np.arange(k)
    return (n // IDS_PER_LINK) * LINK_ID_STRIDE + FIRST_TARGET_ID + n % IDS_PER_LINK


def _tick_streams(k: int, refs: list[int], rssi: np.ndarray, seq: int) -> list[bytes]:
    """One tick's bytes from each coordinator link; the reference nodes are on link 0."""
    streams = []
    for link in range((k + IDS_PER_LINK - 1) // IDS_PER_LINK):
        local = range(link * IDS_PER_LINK, min(k, (link + 1) * IDS_PER_LINK))
        frames = [encode_frame(Reading(FIRST_TARGET_ID + i % IDS_PER_LINK, ROLE_TARGET,
                                       seq & 0xFFFF, seq * 50, int(rssi[i]),
                                       FLAG_ASSOCIATED, seq * 50)) for i in local]
        if link == 0:
            frames += [encode_frame(Reading(r, ROLE_REFERENCE, seq & 0xFFFF, seq * 50, -60,
                                            FLAG_ASSOCIATED, seq * 50)) for r in refs]
        streams.append(b"".join(frames))
    return streams


def _capacity_point(model: DistanceModel, k: int, ticks: int, rng: np.random.Generator
                    ) -> tuple[int, float, float, float, float, float]:
    """host.infer's own TickLoop, fed each tick's chunks (one per link), then made to tick."""
    tick_s = model.meta.tick_s
    estimator = LiveEstimator(model, target_ids=_global_ids(k).tolist())
    sink = JsonLinesWriter(io.StringIO(), model.meta.bin_edges_m)
    marks: list[float] = []
    estimated: list[int] = []

    def on_tick(result) -> None:  # noqa: ANN001 - TickResult
        marks.append(time.perf_counter())  # the estimates are ready; now the output
        estimated.append(int(has_estimate(result.status).sum()))
        sink.write(result)
        sink.stream.seek(0)
        sink.stream.truncate()

    loop = TickLoop(estimator, on_tick)
    # Pre-encoded: producing the bytes is the coordinators' work, not the CCU's.
    ticks_bytes = [_tick_streams(k, model.meta.reference_ids, rng.integers(-80, -35, k), s)
                   for s in range(8)]
    total, dec, inf, outp = [], [], [], []
    settle_heap()  # as host.infer does before its loop
    for s in range(model.meta.window + ticks):
        t0 = time.perf_counter()
        for link, data in enumerate(ticks_bytes[s % len(ticks_bytes)]):
            loop.feed(Chunk(s * tick_s - 0.003, data, link))
        t1 = time.perf_counter()
        loop.emit_tick()  # the tick at s * tick_s: assemble, one ORT call, JSON lines
        t3 = time.perf_counter()
        if s >= model.meta.window:  # windows full: every target gets an estimate
            total.append(t3 - t0)
            dec.append(t1 - t0)
            inf.append(marks[-1] - t1)
            outp.append(t3 - marks[-1])
    if min(estimated[model.meta.window:]) != k:  # a smaller batch would time less work
        raise RuntimeError(f"capacity at {k} targets: only {min(estimated[model.meta.window:])}"
                           " got an estimate in some tick")
    p50, p99 = _percentiles_ms(total)
    return (k, p50, p99, float(np.median(dec)) * 1e3, float(np.median(inf)) * 1e3,
            float(np.median(outp)) * 1e3)


def bench_capacity(model: DistanceModel, targets: tuple[int, ...], ticks: int
                   ) -> list[tuple[int, float, float, float, float, float]]:
    """(targets, p50 ms, p99 ms, decode ms, assemble+infer ms, output ms) per target count."""
    rng = np.random.default_rng(1)
    return [_capacity_point(model, k, ticks, rng) for k in targets]


@dataclass(frozen=True)
class EndToEnd:
    """Latencies in ms: frame arrival to its printed line, and tick instant to printed line."""

    arrival_p50: float
    arrival_p99: float
    arrival_max: float
    reads: int
    tick_p50: float
    tick_p99: float


def bench_end_to_end(model: DistanceModel, seconds: float) -> EndToEnd:
    """A real pty read by pyserial and host.infer's TickLoop, as `host.infer --port`.

    Arrival is the time the serial read returned the chunk (on the reader thread), so
    the hand-over to the tick loop, the wait for the tick and the work are all in it;
    frames arrive uniformly over the tick, so about half a tick of it is waiting. The
    tick figure is the CCU's own delay: from the tick's instant to its lines written."""
    master, slave = os.openpty()
    tty.setraw(slave)
    source = SerialSource(os.ttyname(slave), clock=monotonic_clock(), reconnect=False)
    source.open()
    pending: list[float] = []
    latencies: list[float] = []
    after_tick: list[float] = []
    sink = JsonLinesWriter(open(os.devnull, "w"), model.meta.bin_edges_m)

    def on_tick(result) -> None:  # noqa: ANN001
        sink.write(result)
        now = source.clock()  # the clock that stamped each chunk as pyserial returned it
        latencies.extend(now - a for a in pending)
        after_tick.append(now - result.t_s)
        pending.clear()

    loop = TickLoop(LiveEstimator(model), on_tick, on_arrival=pending.append)
    settle_heap()
    stop = threading.Event()
    refs = model.meta.reference_ids

    def feed() -> None:
        start = time.monotonic()
        rng = np.random.default_rng(2)
        for s in range(int(seconds / model.meta.tick_s)):
            # Frames of one tick come spread out, as nodes' clocks are not aligned.
            dues = np.sort(start + (s + rng.uniform(0, 1, 1 + len(refs))) * model.meta.tick_s)
            for n, due in zip([0, *refs], dues, strict=True):
                time.sleep(max(0.0, due - time.monotonic()))
                os.write(master, encode_frame(Reading(n, ROLE_TARGET if n == 0 else ROLE_REFERENCE,
                                                      s, s * 50, int(rng.integers(-80, -40)),
                                                      FLAG_ASSOCIATED, s * 50)))
        stop.set()

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    loop.run_paced(source.items, stop, start_t_s=source.clock())
    feeder.join()
    source.close()
    os.close(master)
    os.close(slave)
    a, t = np.asarray(latencies) * 1e3, np.asarray(after_tick) * 1e3
    return EndToEnd(float(np.percentile(a, 50)), float(np.percentile(a, 99)), float(a.max()),
                    len(a), float(np.percentile(t, 50)), float(np.percentile(t, 99)))


def _load_text() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} (1 min), {five:.2f} (5 min), {fifteen:.2f} (15 min)"


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def bench_tracker(model: DistanceModel, targets: tuple[int, ...] = TRACKER_TARGETS,
                  ticks: int = 400) -> list[tuple[int, float, float]]:
    """(targets, p50 µs per tick, p50 µs per target-tick) of BinTracker.step."""
    from host.estimation.tracker import BinTracker
    from host.runtime.track_settings import track_settings

    settings, _ = track_settings(model.meta)
    rng = np.random.default_rng(0)
    out = []
    for k in targets:
        tracker = BinTracker(model.meta.bin_edges_m, settings)
        rows = np.arange(k)
        evidence = rng.dirichlet(np.ones(model.meta.n_classes), size=(16, k))
        times = []
        for i in range(ticks):
            t0 = time.perf_counter()
            tracker.step(i * model.meta.tick_s, rows, evidence[i % 16])
            times.append(time.perf_counter() - t0)
        p50 = float(np.percentile(np.asarray(times[20:]) * 1e6, 50))
        out.append((k, p50, p50 / k))
    return out


def main(argv: list[str]) -> int:
    p = make_parser("host.bench infer", __doc__)
    p.add_argument("--onnx", type=Path, default=Path("models/lstm.onnx"))
    p.add_argument("--run", type=Path, default=None,
                   help="training run for PyTorch's weights (default: same architecture, "
                        "fresh weights)")
    p.add_argument("--repeats", type=int, default=2000, help="batch-1 calls per runtime")
    p.add_argument("--targets", type=int, nargs="+", default=list(DEFAULT_TARGETS))
    p.add_argument("--ticks", type=int, default=200, help="ticks per capacity point")
    p.add_argument("--e2e-seconds", type=float, default=10.0)
    p.add_argument("--threads", type=int, default=None,
                   help="onnxruntime intra-op threads for end-to-end and capacity "
                        "(default: all cores, as host.infer)")
    p.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS),
                   help="which measurements to run")
    args = p.parse_args(argv)

    import onnxruntime
    import torch

    print(f"machine: {machine()}")
    # Other processes on a 2-core machine change every figure: say how busy it was.
    print("load average before: " + _load_text())
    print(f"onnxruntime {onnxruntime.__version__}, torch {torch.__version__}, "
          f"model {args.onnx}")
    rows = bench_latency(args.onnx, args.run, args.repeats) if "latency" in args.parts else []
    threads = args.threads or default_threads()
    model = load_model(args.onnx, threads=threads)  # host.infer's own settings by default
    if "e2e" in args.parts:
        e = bench_end_to_end(model, args.e2e_seconds)
        rows.append(("frame arrival -> printed estimate",
                     f"p50 {e.arrival_p50:.1f} ms, p99 {e.arrival_p99:.1f} ms",
                     f"max {e.arrival_max:.1f} ms over {e.reads} serial reads (real pty)"))
        rows.append(("tick instant -> its lines written", f"p50 {e.tick_p50:.1f} ms, "
                     f"p99 {e.tick_p99:.1f} ms", "(the CCU's own delay; same run)"))
    capacity = (bench_capacity(model, tuple(args.targets), args.ticks)
                if "capacity" in args.parts else [])

    print()
    if rows:
        print(f"| {'measurement':<40} | {'onnxruntime':<28} | {'PyTorch eager':<48} |")
        print(f"|{'-' * 42}|{'-' * 30}|{'-' * 50}|")
        for name, ort_text, pt_text in rows:
            print(f"| {name:<40} | {ort_text:<28} | {pt_text:<48} |")
        print()
    if capacity:
        _print_capacity(capacity, args.ticks, threads)
    if "tracker" in args.parts:
        print("forward filter (host.estimation.tracker), one step for every target at once:")
        print(f"| {'targets':>7} | {'p50 us/tick':>11} | {'p50 us/target-tick':>18} |")
        print(f"|{'-' * 9}|{'-' * 13}|{'-' * 20}|")
        for k, per_tick, per_target in bench_tracker(model):
            print(f"| {k:>7} | {per_tick:>11.1f} | {per_target:>18.2f} |")
        print()
    print("load average after: " + _load_text())
    return 0


def _print_capacity(capacity: list[tuple[int, float, float, float, float, float]],
                    ticks: int, threads: int) -> None:
    print(f"capacity: one tick = decode + assemble + one ORT call + JSON lines, "
          f"through host.infer's TickLoop "
          f"({ticks} ticks each, ORT {threads} thread(s))")
    print(f"| {'targets':>7} | {'p50 ms':>7} | {'p99 ms':>7} | {'decode':>7} | "
          f"{'asm+ORT':>7} | {'output':>7} | {'20 Hz?':<6} |")
    print(f"|{'-' * 9}|{'-' * 9}|{'-' * 9}|{'-' * 9}|{'-' * 9}|{'-' * 9}|{'-' * 8}|")
    best = 0
    for k, p50, p99, dec, inf, out in capacity:
        ok = p99 <= TICK_BUDGET_S * 1e3
        best = k if ok and k > best else best
        print(f"| {k:>7} | {p50:>7.1f} | {p99:>7.1f} | {dec:>7.1f} | {inf:>7.1f} | "
              f"{out:>7.1f} | {'yes' if ok else 'no':<6} |")
    print(f"\ncapacity: {best} targets at 20 Hz with p99 tick latency <= "
          f"{TICK_BUDGET_S * 1e3:.0f} ms")
