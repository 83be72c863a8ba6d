"""README.md's commands, as a newcomer pastes them, on a fresh copy of the repository.

Every ```sh block of README.md is parsed and each command is run in a copy of the
tracked files (a fresh clone but for .venv, which is this test's venv, as `make demo`
would have made it), in the activated venv, one command after the other, so each
step's output is the next one's input. Where a command would take long, the test
appends smaller settings (`--iterations 2`), and a command that serves until Ctrl-C
(a web view, MQTT) runs until it shows it works, then gets Ctrl-C. The commands of the
workflow table need the boards; their options are checked against each tool's parser,
and steps 4 to 6 against each other (the run that step 5 exports is the one step 4
trains, the model step 6 runs is the one step 5 writes, beside the shipped one).

A README command that no rule below knows fails the test: add the rule with it."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import urllib.request
from collections.abc import Callable
from pathlib import Path

import pytest
from support.live import MOSQUITTO, Broker, free_port, wait_for

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
pytestmark = pytest.mark.slow

# what the test appends to a command that would take long (argparse: the last wins):
# fewer iterations, a shorter simulated session, the demo replayed as fast as it goes
# (its pacing in real time is tests/test_infer.py's)
SMALLER = {"host.train": ["--iterations", "2", "--batch-size", "64", "--no-plots"],
           "host.sim": ["--minutes", "3"], "make demo": ["ARGS=--speed max"]}


def sh_commands(text: str) -> list[str]:
    """The commands of every ```sh block, comments and blank lines dropped."""
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", text, re.S):
        for line in block.splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if line and not line.startswith("#"):
                commands.append(line)
    return commands


def table_commands(text: str) -> dict[str, str]:
    """The workflow table's commands by step number: the first `python -m ...` per row."""
    steps = {}
    for step, row in re.findall(r"^\| (\d)\. (.*)$", text, re.M):
        found = re.findall(r"`((?:python -m|pio) [^`]*)`", row)
        if found:
            steps[step] = found[0]
    return steps


def _fresh_copy(dest: Path) -> Path:
    """The tracked files (the working tree's version), .venv this test's venv."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for name in filter(None, files):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    os.symlink(Path(sys.prefix), dest / ".venv")
    # The SIL already built here, times kept: the copy's `make sil` still runs and
    # rebuilds whatever is older than its sources (the build itself is `make test`'s).
    built = ROOT / "firmware" / "build"
    if built.is_dir():
        shutil.copytree(built, dest / "firmware" / "build", symlinks=True)
    for name in ("pyproject.toml", "constraints.txt"):  # make: the venv is up to date
        os.utime(dest / name, (0, 0))
    return dest


class Shell:
    """Commands run as pasted after `. .venv/bin/activate`, in the copy."""

    def __init__(self, where: Path) -> None:
        self.where = where
        self.env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        self.env.update(OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")

    def _argv(self, command: str) -> list[str]:
        return ["bash", "-c", f". .venv/bin/activate && {command}"]

    def run(self, command: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
        done = subprocess.run(self._argv(command), cwd=self.where, env=self.env,
                              capture_output=True, text=True, timeout=timeout)
        assert done.returncode == 0, f"{command}\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
        assert "Traceback" not in done.stderr, done.stderr
        return done

    def serve(self, command: str, ready: Callable[[str], bool], what: str) -> str:
        """Start a command that runs until Ctrl-C; once `ready(stderr so far)`, Ctrl-C."""
        err = self.where / "serve.err"
        with open(err, "w") as sink:
            proc = subprocess.Popen(self._argv(f"exec {command}"), cwd=self.where,
                                    env=self.env, stdout=subprocess.DEVNULL, stderr=sink,
                                    start_new_session=True)
            try:
                wait_for(lambda: proc.poll() is None and ready(err.read_text()), 120, what)
            finally:
                os.killpg(proc.pid, signal.SIGINT)
                try:
                    proc.wait(30)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    raise
        text = err.read_text()
        assert "Traceback" not in text, text
        return text


def _web_ready(port: int) -> Callable[[str], bool]:
    def ready(err: str) -> bool:
        if f"web view: http://127.0.0.1:{port}/" not in err:
            return False
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/state.json", timeout=5) as r:
            return bool(json.load(r)["sites"])
    return ready


def test_readme_commands_work_as_pasted(tmp_path: Path) -> None:
    text = README.read_text()
    clone = _fresh_copy(tmp_path / "clone")
    shell = Shell(clone)
    commands = sh_commands(text)
    assert commands[:2] == ["make demo", "make test"]
    assert ". .venv/bin/activate" in commands  # said before anything that needs it
    broker = Broker(tmp_path / "broker") if MOSQUITTO else None
    if broker is not None:
        broker.start()
    ran = []
    try:
        for command in [commands[0], *commands[2:]]:  # `make test` is this suite
            ran.append(_run_one(shell, command, broker))
    finally:
        if broker is not None:
            broker.stop()
    # the no-hardware path ends with the model just trained, beside the shipped one
    assert (clone / "models/sim-lstm.onnx").is_file()
    assert subprocess.run(["git", "diff", "--quiet", "--", "models/lstm.onnx"],
                          cwd=ROOT).returncode == 0
    assert (clone / "models/lstm.onnx").read_bytes() == (ROOT / "models/lstm.onnx").read_bytes()
    replay = [out for command, out in ran if "--replay" in command][-1]
    assert "--onnx models/sim-lstm.onnx" in [c for c, _ in ran if "--replay" in c][-1]
    assert "end of source" in replay and "constant baseline" in replay, replay[-2000:]


def _run_one(shell: Shell, command: str, broker: Broker | None) -> tuple[str, str]:
    """One README command by the rule that fits it; returns (command, what it printed)."""
    words = shlex.split(command)
    if command in ("make demo", "make sil", ". .venv/bin/activate"):
        done = shell.run(shlex.join([*words, *SMALLER.get(command, [])]))
        return command, done.stdout + done.stderr
    if words[:2] == ["python", "-m"] and words[2] in ("host.train", "host.sim"):
        done = shell.run(shlex.join([*words, *SMALLER[words[2]]]))
        return command, done.stdout + done.stderr
    if words[:3] == ["python", "-m", "export"]:
        done = shell.run(command)
        return command, done.stdout + done.stderr
    if words[:3] == ["python", "-m", "host.infer"] and "--web" not in words \
            and "--mqtt" not in words:
        assert "--speed" in words and words[words.index("--speed") + 1] == "max", command
        done = shell.run(command)
        return command, done.stdout + done.stderr
    if "--web" in words or "--mqtt" in words:
        if "mqtt://BROKER" in command and broker is None:
            return command, "skipped: no mosquitto"
        port = free_port()
        pasted = command.replace("mqtt://BROKER", broker.url if broker else "") \
            .replace("--web 8080", f"--web {port}")
        if "--web" in words:
            return command, shell.serve(pasted, _web_ready(port), f"the page of {command}")
        return command, shell.serve(pasted, lambda err: "MQTT: connected" in err,
                                    f"MQTT from {command}")
    raise AssertionError(f"README command this test has no rule for: {command}")


def test_workflow_table_steps_parse_and_follow_each_other() -> None:
    from export.__main__ import parse_args as export_args
    from host.collect.__main__ import COMMANDS
    from host.collect.__main__ import build_parser as collect_parser
    from host.infer.__main__ import build_parser as infer_parser
    from host.train.__main__ import build_parser as train_parser

    steps = table_commands(README.read_text())
    assert sorted(steps) == ["1", "2", "3", "4", "5", "6"], steps
    envs = re.findall(r"^\[env:(\w+)\]", (ROOT / "platformio.ini").read_text(), re.M)
    assert re.search(r"-e (\w+)", steps["1"]).group(1) in envs
    parsers = {"host.collect": lambda: collect_parser().parse_args,
               "host.train": lambda: train_parser().parse_args,
               "export": lambda: export_args, "host.infer": lambda: infer_parser().parse_args}
    parsed = {}
    for step in "23456":
        words = shlex.split(steps[step].replace("X1,Y1 X2,Y2 X3,Y3 X4,Y4",
                                                "10,10 90,10 90,90 10,90"))
        assert words[:2] == ["python", "-m"], steps[step]
        argv = words[3:]
        if words[2] == "host.collect" and argv[0] not in COMMANDS:
            argv = ["record", *argv]  # `python -m host.collect --out ...` records
        parsed[step] = parsers[words[2]]()(argv)
    train, export, infer = parsed["4"], parsed["5"], parsed["6"]
    assert export.run == train.out  # step 5 exports the run step 4 made
    assert export.data == Path(train.data) and parsed["3"].out.parent == Path(train.data)
    assert infer.onnx == export.out and export.out != Path("models/lstm.onnx")
    assert export.out.parent == Path("models")  # beside the shipped model, not over it
