"""Running the ``leadthrough`` CLI in tests, and what a user may see of it.

Three ways, from cheap to faithful:

* :func:`run_inprocess`: ``leadthrough.cli.main(argv)`` with pytest's fd-level capture
  (``capfd``), so what C and C++ libraries write to the descriptors is seen too;
* :func:`run_forked`: ``main(argv)`` in a forked child with its own descriptors 1 and 2 (a
  real process: anything escaping ``main`` would be printed by the child and seen here),
  without a new interpreter's start-up cost;
* :func:`run_subprocess`: ``python -m leadthrough.cli`` in a fresh interpreter, as a user runs it.

:func:`start` / :class:`Running` run a subprocess that can be interrupted (SIGINT) once its
stderr shows it is at work.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

PROGRESS = re.compile(r"\d+%\||it/s|cycle/s|step/s|s/it|s/cycle|s/step|\|\s*\d+/\d+")


@dataclass
class CliResult:
    code: int
    out: str
    err: str

    @property
    def messages(self) -> list[str]:
        """The lines of stderr that are not progress bars (tqdm redraws with \\r)."""
        lines = re.split(r"[\r\n]", self.err)
        return [line for line in lines if line.strip() and not PROGRESS.search(line)]


def run_inprocess(argv: list[str], capfd) -> CliResult:
    from leadthrough.cli import main

    capfd.readouterr()
    code = main(list(argv))
    captured = capfd.readouterr()
    return CliResult(code, captured.out, captured.err)


def run_forked(argv: list[str], cwd: str | Path | None = None, timeout: float = 300.0) -> CliResult:
    """``main(argv)`` in a forked child (stdout and stderr are files; exit code = main's)."""
    from leadthrough.cli import main

    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        pid = os.fork()
        if pid == 0:  # the child: never return into pytest
            code = 99
            try:
                os.dup2(out.fileno(), 1)
                os.dup2(err.fileno(), 2)
                sys.stdout = open(1, "w", closefd=False)
                sys.stderr = open(2, "w", closefd=False)
                if cwd is not None:
                    os.chdir(cwd)
                code = main(list(argv))
            except BaseException:  # noqa: BLE001 - shown to the parent exactly as a user would see it
                import traceback

                traceback.print_exc()
            finally:
                try:
                    sys.stdout.flush()
                    sys.stderr.flush()
                finally:
                    os._exit(code if isinstance(code, int) else 98)
        deadline = time.monotonic() + timeout
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            if time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                raise TimeoutError(f"leadthrough {' '.join(argv)} did not finish in {timeout:g} s")
            time.sleep(0.01)
        out.seek(0)
        err.seek(0)
        return CliResult(os.waitstatus_to_exitcode(status), out.read().decode(errors="replace"),
                         err.read().decode(errors="replace"))


def cli_command(argv: list[str]) -> list[str]:
    return [sys.executable, "-m", "leadthrough.cli", *argv]


def run_subprocess(argv: list[str], cwd: str | Path | None = None, timeout: float = 300.0,
                   env: dict | None = None) -> CliResult:
    proc = subprocess.run(cli_command(argv), cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})
    return CliResult(proc.returncode, proc.stdout, proc.stderr)


def default_sigint() -> None:
    """In a child before it execs: SIGINT to its default, as a command typed at a terminal has it.
    A process started in the background by a non-interactive shell (``cmd &``, ``nohup``)
    inherits SIGINT ignored, and Python then installs no KeyboardInterrupt: a test of Ctrl-C
    would see the command finish instead (exit 0 for 130), wherever the test suite was started."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Running:
    """A CLI subprocess whose stderr is read as it comes (to know when it is at work)."""

    def __init__(self, argv: list[str], cwd: str | Path | None = None):
        self.proc = subprocess.Popen(cli_command(argv), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"}, preexec_fn=default_sigint)
        self._err = bytearray()
        self._out = bytearray()
        self._threads = [threading.Thread(target=self._pump, args=(self.proc.stderr, self._err), daemon=True),
                         threading.Thread(target=self._pump, args=(self.proc.stdout, self._out), daemon=True)]
        for thread in self._threads:
            thread.start()

    @staticmethod
    def _pump(stream, sink: bytearray) -> None:
        for chunk in iter(lambda: stream.read1(4096), b""):
            sink.extend(chunk)

    def wait_for(self, pattern: str, timeout: float = 120.0) -> bool:
        """Wait until stderr matches ``pattern`` (False if the process ended or timed out)."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if regex.search(self._err.decode(errors="replace")):
                return True
            if self.proc.poll() is not None:
                return False
            time.sleep(0.05)
        return False

    def interrupt(self, timeout: float = 120.0) -> CliResult:
        self.proc.send_signal(signal.SIGINT)
        return self.finish(timeout)

    def finish(self, timeout: float = 120.0) -> CliResult:
        try:
            self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
        for thread in self._threads:
            thread.join(5)
        return CliResult(self.proc.returncode, self._out.decode(errors="replace"),
                         self._err.decode(errors="replace"))


def assert_one_line(result: CliResult, command: str, code: int = 2, pattern: str | None = None,
                    kind: str = "error") -> str:
    """The command exited with ``code``, printed nothing on stdout and exactly one line on
    stderr, ``leadthrough COMMAND: KIND: ...`` matching ``pattern``, and no traceback."""
    assert "Traceback" not in result.err and "Traceback" not in result.out, result.err[-2000:]
    assert result.code == code, (result.code, result.err[-2000:])
    lines = result.messages
    assert len(lines) == 1, lines
    line = lines[0]
    prefix = f"leadthrough {command}: {kind}" if command else "leadthrough"
    assert line.startswith(prefix), line
    if pattern is not None:
        assert re.search(pattern, line), (pattern, line)
    return line
