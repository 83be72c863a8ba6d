"""Ctrl-C as a stop request (host.runtime.interrupt): wherever in host.infer's run it
lands, the outputs are closed and the summary printed; a second one interrupts at once."""

from __future__ import annotations

import os
import re
import signal
import socket
import threading
import time

import pytest

from host.infer.__main__ import main as infer_main
from host.runtime import inference
from host.runtime.interrupt import stop_requests


def _ctrl_c() -> None:
    """SIGINT to this process, as a terminal's Ctrl-C; its handler has run on return."""
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.01)  # the handler runs in the main thread at its next bytecode


def test_the_first_ctrl_c_sets_stop_and_the_second_interrupts() -> None:
    before = signal.getsignal(signal.SIGINT)
    stop = threading.Event()
    with pytest.raises(KeyboardInterrupt), stop_requests(stop) as asked:
        _ctrl_c()
        assert asked.is_set() and stop.is_set()
        _ctrl_c()
        pytest.fail("the second Ctrl-C did not interrupt")
    assert signal.getsignal(signal.SIGINT) is before  # the handler is put back


def test_outside_the_main_thread_ctrl_c_stays_an_exception() -> None:
    seen: list[object] = []

    def body() -> None:
        with stop_requests(threading.Event()) as asked:
            seen.append(signal.getsignal(signal.SIGINT))
            seen.append(asked.is_set())

    before = signal.getsignal(signal.SIGINT)
    worker = threading.Thread(target=body)
    worker.start()
    worker.join(10)
    assert seen == [before, False]


def test_ctrl_c_between_the_outputs_opening_and_the_first_tick_still_sums_up(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    # The window a Ctrl-C used to escape through: the web view (or MQTT) already up, the
    # tick loop not yet started. The shipped model on the demo recording, no ticks run.
    monkeypatch.setattr(inference, "settle_heap", _ctrl_c)
    assert infer_main(["--quiet", "--web", "127.0.0.1:0"]) == 0
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "# interrupted\n" not in err
    summary = [line for line in out.splitlines() if line.startswith("# ")]
    assert summary and summary[0].startswith("# interrupted"), out
    url = re.search(r"web view: http://([\d.]+):(\d+)", err)
    assert url, err
    with pytest.raises(OSError):  # the web server was closed, not left behind
        socket.create_connection((url.group(1), int(url.group(2))), timeout=1).close()
