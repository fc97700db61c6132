"""Where recordings go: an .rrd file, or a web viewer on this machine.

Serving: the SDK's own ``serve_grpc``/``serve_web_viewer`` listen on every interface (0.0.0.0) and
offer no bind address, so ``serve_local`` starts Rerun's command line instead (``rerun --serve-web
--bind 127.0.0.1``: the gRPC proxy and the web viewer, on loopback only) and streams the recording to
it. The web viewer is then at ``http://127.0.0.1:<web_port>``, already connected to the stream.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import rerun as rr

from grmg.viz.blueprint import default_blueprint

HOST = "127.0.0.1"


def save_recording(app: str, path: str | Path, recording_id: str | None = None) -> rr.RecordingStream:
    """A new recording streamed to ``path`` with the default blueprint."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(app, recording_id=recording_id)
    rec.save(path, default_blueprint=default_blueprint())
    return rec


def _rerun_cli(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rerun", *args], capture_output=True, text=True, check=check)


def merge_rrds(paths: list[Path], out: str | Path) -> None:
    """Concatenate recordings (each kept as its own recording) into one .rrd with Rerun's CLI."""
    missing = [str(p) for p in paths if not Path(p).is_file()]
    if missing:
        raise FileNotFoundError(f"cannot merge recordings, missing: {', '.join(missing)}")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    done = _rerun_cli("rrd", "merge", *map(str, paths), "-o", str(out), check=False)
    if done.returncode != 0:
        raise RuntimeError(f"rerun rrd merge into {out} failed: {done.stderr.strip()[-2000:]}")


def verify_rrd(path: str | Path) -> str:
    """Rerun's own check that the file loads (``rerun rrd verify``); RuntimeError with its output if not."""
    done = _rerun_cli("rrd", "verify", str(path), check=False)
    if done.returncode != 0:
        raise RuntimeError(f"rerun rrd verify {path} failed: {(done.stdout + done.stderr).strip()[-2000:]}")
    return done.stdout.strip()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def _wait_for_port(port: int, process: subprocess.Popen, log: Path, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"the Rerun viewer server exited ({process.returncode}): {log.read_text()[-2000:]}")
        with socket.socket() as s:
            if s.connect_ex((HOST, port)) == 0:
                return
        time.sleep(0.1)
    raise RuntimeError(f"the Rerun viewer server did not listen on {HOST}:{port} within {timeout:.0f} s")


@dataclass
class LocalViewer:
    """A running ``rerun --serve-web`` on loopback; ``close`` stops it."""

    process: subprocess.Popen
    grpc_port: int
    web_port: int

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://{HOST}:{self.grpc_port}/proxy"

    @property
    def web_url(self) -> str:
        return f"http://{HOST}:{self.web_port}/?url={quote(self.grpc_url, safe='')}"

    def close(self) -> None:
        """Stop the whole process group: ``python -m rerun`` runs the viewer binary as a child, which
        outlives a terminated parent (an orphaned server was found after a test run)."""
        if self.process.poll() is None:
            try:
                os.killpg(self.process.pid, signal.SIGTERM)
                self.process.wait(5)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
            except ProcessLookupError:
                pass
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signal.SIGTERM)  # a child left after the parent exited


def serve_local(
    rec: rr.RecordingStream, grpc_port: int = 0, web_port: int = 0, startup_timeout: float = 30.0
) -> LocalViewer:
    """Start the loopback viewer server (free ports when 0) and stream ``rec`` to it."""
    grpc_port, web_port = grpc_port or _free_port(), web_port or _free_port()
    fd, name = tempfile.mkstemp(prefix="grmg-rerun-serve-", suffix=".log")
    log = Path(name)
    args = ["--serve-web", "--bind", HOST, "--port", str(grpc_port), "--web-viewer-port", str(web_port)]
    with os.fdopen(fd, "w") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "rerun", *args], stdout=out, stderr=subprocess.STDOUT, start_new_session=True
        )
    viewer = LocalViewer(process, grpc_port, web_port)
    atexit.register(viewer.close)  # never leave the server behind, even after an uncaught Ctrl-C
    try:
        _wait_for_port(grpc_port, process, log, startup_timeout)
        _wait_for_port(web_port, process, log, startup_timeout)
    except RuntimeError:
        viewer.close()
        raise
    rec.connect_grpc(viewer.grpc_url, default_blueprint=default_blueprint())
    return viewer


@dataclass
class Output:
    """A recording and where it goes: a file (``path``) or a loopback viewer (``viewer``)."""

    rec: rr.RecordingStream
    path: Path | None = None
    viewer: LocalViewer | None = None

    def finish(self, serving_note: str = "") -> None:
        """Flush; a file is closed, a served recording stays up until Ctrl-C (or the server exits).
        ``serving_note`` is printed once the wait for Ctrl-C begins (inside it, so no Ctrl-C escapes)."""
        if self.viewer is None:
            self.rec.flush()
            self.rec.disconnect()
            return
        try:
            self.rec.flush()
            if serving_note:
                print(serving_note, flush=True)
            while self.viewer.process.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.viewer.close()


def open_output(
    app: str, recording_id: str, save: str | Path | None = None, grpc_port: int = 0, web_port: int = 0
) -> Output:
    """``save``: stream to that .rrd file; otherwise serve a local web viewer and stream to it."""
    if save:
        return Output(save_recording(app, save, recording_id), path=Path(save))
    rec = rr.RecordingStream(app, recording_id=recording_id)
    return Output(rec, viewer=serve_local(rec, grpc_port, web_port))
