"""Failures of ``massage-opt`` end cleanly: a file-system problem is one line and exit 2
(found before the long work where it can be), Ctrl-C / SIGTERM end a solve within a second
or two with exit 130 / 143 and one line, and neither leaves a file (nor a hidden temporary
one) behind."""

from __future__ import annotations

import ctypes.util
import errno
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

import massage_opt._io as io_module
from massage_opt import _interrupt
from massage_opt._io import write_text_atomic
from massage_opt.analysis.recording import load_recording, save_recording
from massage_opt.cli import main
from massage_opt.errors import OutputError
from massage_opt.techniques.recordings import synthesize_recording


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A small press recording, in a folder of its own (the tests' outputs go elsewhere)."""
    path = tmp_path_factory.mktemp("rec") / "press.csv"
    save_recording(synthesize_recording("press", rate=200.0, seed=4), path)
    return path


@pytest.fixture()
def no_planning(monkeypatch):
    """Planning fails the test: the error must be found before it."""

    def plan(*args, **kwargs):
        raise AssertionError("planned although the output could be checked before")

    monkeypatch.setattr("massage_opt.pipeline.plan", plan)  # what every command plans with


def error_line(capsys, command: str) -> str:
    """The one line on stderr, checked to be a ``massage-opt COMMAND: error:`` line."""
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"massage-opt {command}: error: "), lines[0]
    return lines[0]


# ----------------------------------------------------------------------- file-system errors


def test_output_folder_read_only_before_planning(tmp_path, monkeypatch, capsys, no_planning):
    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tempfile, "mkstemp", read_only)  # root ignores chmod: mock the disk
    out = tmp_path / "press.json"
    assert main(["plan", "press", "--knots", "20", "--out", str(out)]) == 2
    assert error_line(capsys, "plan") == (
        f"massage-opt plan: error: cannot write {out}: {tmp_path} is on a read-only file "
        f"system; write to a writable folder"
    )
    assert os.listdir(tmp_path) == []


def test_output_folder_read_only_at_write_time(recording, tmp_path, monkeypatch, capsys):
    def read_only(src, dst, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(os, "replace", read_only)  # passes the check, fails the commit
    out = tmp_path / "press.png"
    assert main(["analyze", str(recording), "--plot", str(out)]) == 2
    assert error_line(capsys, "analyze") == (
        f"massage-opt analyze: error: cannot write {out}: {tmp_path} is on a read-only file "
        f"system; write to a writable folder"
    )
    assert os.listdir(tmp_path) == []


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
def test_output_under_proc(capsys, no_planning):
    out = "/proc/massage-opt-test/press.json"
    assert main(["plan", "press", "--out", out]) == 2
    assert error_line(capsys, "plan").startswith(f"massage-opt plan: error: cannot write {out}: ")
    assert not Path(out).parent.exists()


def test_full_disk_while_writing_the_plan(tmp_path, monkeypatch, capsys):
    real_open = open

    class FullDisk:
        """A file that takes half of the text, then the disk is full."""

        def __init__(self, *args, **kwargs):
            self.fh = real_open(*args, **kwargs)

        def __enter__(self):
            return self

        def __exit__(self, *exc_info):
            self.fh.close()

        def write(self, text):
            self.fh.write(text[: len(text) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(io_module, "open", FullDisk, raising=False)  # write_text_atomic's open
    out = tmp_path / "press.json"
    assert main(["plan", "press", "--knots", "20", "--out", str(out)]) == 2
    assert error_line(capsys, "plan") == (
        f"massage-opt plan: error: cannot write {out}: no space left on the device of "
        f"{tmp_path}; free some space or write elsewhere"
    )
    assert os.listdir(tmp_path) == []


def test_full_disk_while_writing_the_plot(recording, tmp_path, monkeypatch, capsys):
    def savefig(self, fname, **kwargs):
        Path(fname).write_bytes(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("matplotlib.figure.Figure.savefig", savefig)
    out = tmp_path / "plots" / "press.png"  # a new folder: removed again
    assert main(["analyze", str(recording), "--plot", str(out)]) == 2
    assert error_line(capsys, "analyze") == (
        f"massage-opt analyze: error: cannot write {out}: no space left on the device of "
        f"{out.parent}; free some space or write elsewhere"
    )
    assert os.listdir(tmp_path) == []


def test_atomic_writer_raises_output_error(tmp_path, monkeypatch):
    def full(src, dst, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OutputError) as info:
        write_text_atomic(tmp_path / "x.txt", "text")
    assert isinstance(info.value, OSError) and info.value.errno == errno.ENOSPC
    assert info.value.path == str(tmp_path / "x.txt")
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "command",
    [["plan", "press", "--out"], ["simulate", "press", "--out"], ["analyze", "REC", "--plot"]],
)
def test_output_is_a_folder(command, recording, tmp_path, capsys, no_planning):
    argv = [str(recording) if a == "REC" else a for a in command] + [str(tmp_path)]
    assert main(argv) == 2
    assert error_line(capsys, command[0]) == (
        f"massage-opt {command[0]}: error: cannot write {tmp_path}: it is a folder; give a "
        f"file name, e.g. {tmp_path / 'out'}"
    )
    assert os.listdir(tmp_path) == []


def test_a_file_where_the_folder_should_be(tmp_path, capsys, no_planning):
    (tmp_path / "notes").write_text("a file\n")
    out = tmp_path / "notes" / "plans" / "press.json"
    assert main(["plan", "press", "--out", str(out)]) == 2
    assert error_line(capsys, "plan") == (
        f"massage-opt plan: error: cannot write {out}: {tmp_path / 'notes'} is a file, not a "
        f"folder; write under a folder"
    )
    assert os.listdir(tmp_path) == ["notes"]


def test_reproduce_into_a_file(tmp_path, capsys):
    target = tmp_path / "results"
    target.write_text("a file\n")
    assert main(["reproduce", "--quick", "--out", str(target)]) == 2
    assert error_line(capsys, "reproduce") == (
        f"massage-opt reproduce: error: cannot write {target}: it is a file, not a folder; "
        f"give a folder or a new name"
    )
    assert os.listdir(tmp_path) == ["results"]


def test_unknown_plot_suffix(recording, tmp_path, capsys):
    out = tmp_path / "press.xyz"
    assert main(["analyze", str(recording), "--plot", str(out)]) == 2
    line = error_line(capsys, "analyze")
    assert line.startswith(
        f"massage-opt analyze: error: cannot write {out}: unknown format '.xyz'; end the name "
        f"in one of "
    )
    assert ".png" in line and ".pdf" in line and ".svg" in line
    assert os.listdir(tmp_path) == []


def test_unknown_plot_suffix_in_the_library(recording, tmp_path):
    from massage_opt.analysis.plots import plot_recordings

    with pytest.raises(OutputError, match="unknown format '.xyz'"):
        plot_recordings(load_recording(recording), tmp_path / "press.xyz")
    assert os.listdir(tmp_path) == []


@pytest.mark.skipif(sys.platform == "darwin" or os.name == "nt", reason="X11 display only")
@pytest.mark.parametrize("display", [None, ":987"])
def test_gui_without_display(display, tmp_path, monkeypatch, capsys, no_planning):
    if display is None:
        monkeypatch.delenv("DISPLAY", raising=False)
        what = "DISPLAY is not set"
    else:
        if ctypes.util.find_library("X11") is None:
            pytest.skip("no libX11 to try a display with (PyBullet would exit(1))")
        monkeypatch.setenv("DISPLAY", display)
        what = f"cannot open the display {display!r}"
    monkeypatch.chdir(tmp_path)  # the run log's default folder
    assert main(["simulate", "press", "--gui"]) == 2
    assert error_line(capsys, "simulate") == (
        f"massage-opt simulate: error: the PyBullet GUI needs a display but {what}; drop "
        f"--gui, or run under a display (e.g. xvfb-run massage-opt ...)"
    )
    assert os.listdir(tmp_path) == []


def test_other_os_error_is_one_line(tmp_path, monkeypatch, capsys):
    def load_trajectory(path):
        raise PermissionError(errno.EACCES, "Permission denied", "/data/traj.csv")

    monkeypatch.setattr("massage_opt.cli.check.load_trajectory", load_trajectory)
    assert main(["check", str(tmp_path / "traj.csv")]) == 2
    assert error_line(capsys, "check") == (
        "massage-opt check: error: /data/traj.csv: Permission denied (EACCES); check the "
        "path, its permissions and the free space"
    )


# -------------------------------------------------------------------------- SIGINT, SIGTERM


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_swallowed_interrupt_writes_nothing(sig, recording, tmp_path, monkeypatch, capsys,
                                            request):  # fmt: skip
    """CasADi catches the handler's exception inside IPOPT; the run must still end 128 + sig
    and commit no file."""
    monkeypatch.setattr(_interrupt, "GRACE", 60.0)  # the deadline must not end pytest

    def swallowing_load(path):
        rec = load_recording(path)
        try:
            signal.raise_signal(sig)
        except KeyboardInterrupt:
            pass  # what CasADi does with it
        return rec

    monkeypatch.setattr("massage_opt.cli.analyze.load_recording", swallowing_load)
    if signal.getsignal(sig) is signal.SIG_IGN:
        # a background job of a non-interactive shell starts with SIGINT ignored, and main()
        # rightly leaves an ignored signal alone: give it the handler an interactive run has
        ignored = signal.signal(sig, signal.default_int_handler)
        request.addfinalizer(lambda: signal.signal(sig, ignored))
    previous = signal.getsignal(sig)
    out = tmp_path / "press.png"
    assert main(["analyze", str(recording), "--plot", str(out)]) == 128 + sig
    captured = capsys.readouterr()
    assert captured.err == f"massage-opt analyze: interrupted by {signal.Signals(sig).name}\n"
    assert captured.out == ""
    assert os.listdir(tmp_path) == []
    assert signal.getsignal(sig) is previous  # main() put the handler back


def _default_sigint() -> None:
    # a background job of a non-interactive shell ignores SIGINT, and so would its children
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(argv: list[str], cwd: Path) -> tuple[subprocess.Popen, queue.Queue]:
    """Start a Python process; its stderr lines arrive in the queue (None at the end)."""
    proc = subprocess.Popen(
        [sys.executable, *argv], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, preexec_fn=_default_sigint,
    )  # fmt: skip
    lines: queue.Queue = queue.Queue()

    def read() -> None:
        for line in proc.stderr:
            lines.put(line.rstrip("\n"))
        lines.put(None)

    threading.Thread(target=read, daemon=True).start()
    return proc, lines


def _drain(lines: queue.Queue) -> list[str]:
    out = []
    while (line := lines.get(timeout=10)) is not None:
        out.append(line)
    return out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_planning(sig, tmp_path):
    proc, lines = _start(
        ["-m", "massage_opt.cli", "-v", "plan", "beat", "--out", "beat.json"], tmp_path
    )
    try:
        first = lines.get(timeout=30)  # the OCP is built: IPOPT is about to iterate
        assert first is not None, "the planner ended before it was busy"
        time.sleep(1.0)  # well inside the first solve (seconds long)
        assert proc.poll() is None
        proc.send_signal(sig)
        sent = time.monotonic()
        code = proc.wait(timeout=10)
        elapsed = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = [first, *_drain(lines)]
    name = signal.Signals(sig).name
    assert code == 128 + sig, err
    # stopped, not run on (planning the beat takes a minute): 0.02-0.3 s on an idle machine,
    # the bound leaves room for a loaded one (the suite must not depend on the load)
    assert elapsed < 10.0, f"{elapsed:.2f} s from {name} to exit"
    logged = ("DEBUG ", "INFO ", "WARNING ")  # -v logs the solves
    other = [line for line in err if not line.startswith(logged)]
    assert other == [f"massage-opt plan: interrupted by {name}"], err
    assert proc.stdout.read() == ""
    assert os.listdir(tmp_path) == []  # neither beat.json nor a .beat.json.*.tmp


def test_deadline_removes_a_temporary_file(tmp_path):
    """A write in progress when the program does not unwind (an extension swallows the
    interrupt): the forced exit removes the temporary file."""
    script = (
        "import sys, time\n"
        "from massage_opt._interrupt import ExitOnSignal\n"
        "from massage_opt._io import atomic_path\n"
        "def swallow():\n"  # what CasADi does inside IPOPT
        "    while True:\n"
        "        try:\n"
        "            time.sleep(0.05)\n"
        "        except KeyboardInterrupt:\n"
        "            pass\n"
        "with ExitOnSignal('writer', grace=0.5), atomic_path('out.json') as tmp:\n"
        "    tmp.write_text('half')\n"
        "    try:\n"  # the one exception may come at any bytecode, not only in sleep()
        "        print('writing', file=sys.stderr, flush=True)\n"
        "        swallow()\n"
        "    except KeyboardInterrupt:\n"
        "        swallow()\n"
    )
    proc, lines = _start(["-c", script], tmp_path)
    try:
        assert lines.get(timeout=30) == "writing"
        [temporary] = os.listdir(tmp_path)
        assert temporary.startswith(".out.json.") and temporary.endswith(".tmp")
        proc.send_signal(signal.SIGINT)
        sent = time.monotonic()
        code = proc.wait(timeout=10)
        elapsed = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 130
    assert 0.4 < elapsed < 10.0  # the 0.5 s grace is kept; the bound leaves room for load
    assert _drain(lines) == ["writer: interrupted by SIGINT"]
    assert os.listdir(tmp_path) == []
