"""The workbench under load: several tabs watching while one drags the arm and records, for minutes.

    MUJOCO_GL=egl python benchmarks/speed/workbench_load.py [--tabs 5] [--browser] [--watch-s 300] [--long-s 600]
                                                            [--quick] [--out benchmarks/results/workbench_load]

The real workbench (viser server, MuJoCo, mink, the episode writer; nothing stubbed) on a free
port. One scripted tab (viser's websocket protocol, tests/wsclient.py) connects first, so it holds
control; it drags the gizmo around a 6 cm circle for the whole run, as a browser sends drag updates,
and presses Record and Save. ``--tabs`` more tabs only watch: scripted tabs that read everything
the server sends (the 3D view at up to 50 Hz, both camera panels at 10 Hz), or, with ``--browser``,
one of them a headless Chromium drawing the scene in software WebGL. Two recordings are made:

- *watched*: ``--watch-s`` seconds (5 minutes) with every tab watching;
- *long*: ``--long-s`` seconds (10 minutes) more, the same tabs still connected.

What is reported, per recording:
- the control loop's rate (steps per second of wall time, overall and in every 10 s window; it must
  hold 10 Hz within 5 %), the longest gap between two steps, and the steps more than half a period late;
- one frame per control step: the saved episode has exactly as many frames as control steps ran
  while it recorded, and frame k+1's state is the state control step k ended in (so no step was
  dropped or recorded twice);
- the saved file checked as `grmg data verify` checks it (every message read and decoded), in a
  subprocess, with that subprocess's peak memory;
- the server's resident memory (RSS of this process, which holds the workbench; the scripted tabs
  only count what they receive, and Chromium is a process of its own), sampled every ``--rss-every``
  seconds: its growth over each recording and its slope, which should be flat.

The machine's load average is recorded with the result: the loop's rate is wall-clock and shares the
CPUs with whatever else runs. tests/test_workbench_load.py runs the same code at small scale and
asserts the frame accounting and the verified episode, never a rate.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import queue
import resource
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))  # the scripted tab and headless Chromium
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # this checkout's grmg and workbench, not an installed one

import numpy as np
from report import add_out_option, markdown_table, parse_args, save, settings
from wsclient import ScriptedTab

from workbench.app import Workbench
from workbench.config import WorkbenchConfig
from workbench.recording import SavedEpisode
from workbench.session import StepEvent

ROOT = Path(__file__).resolve().parents[2]
RATE_TOLERANCE = 0.05  # the loop must hold the control rate within 5 %
WINDOW_S = 10.0
# Run in a fresh process: `grmg data verify`'s check of one file, the states (EE positions) the file
# holds, and the process's peak memory.
VERIFY = """
import json, resource, sys
from pathlib import Path
from grmg.episodes import read_episode
from grmg.episodes.folder import full_entry
entry = full_entry(Path(sys.argv[1]))
ee = read_episode(sys.argv[1], decode_images=False).states[:, :3].tolist() if entry.ok else []
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"error": entry.error, "frames": entry.frames, "peak_rss_mb": peak, "ee": ee}))
"""


@dataclass(frozen=True)
class LoadSettings:
    tabs: int = 5  # watching tabs (one of them Chromium with ``browser``)
    browser: bool = False
    watch_s: float = 300.0  # the first recording, every tab watching
    long_s: float = 600.0  # the second recording (0: none)
    rss_every_s: float = 5.0
    drag_hz: float = 60.0  # gizmo updates per second from the controlling tab (a browser's frame rate)


def rss_mb() -> float:
    """This process's resident memory now (``/proc/self/statm``: pages resident)."""
    resident = int(Path("/proc/self/statm").read_text().split()[1])
    return resident * os.sysconf("SC_PAGE_SIZE") / 2**20


class StepLog:
    """Every control step, as a session step listener sees it (inside the step, under the session's
    lock): when it began, whether it recorded a frame, and the EE position it ended at."""

    def __init__(self) -> None:
        self.started: list[float] = []
        self.recorded: list[bool] = []
        self.ee_after: list[np.ndarray] = []  # only for recorded steps: what the next frame must show

    def __call__(self, event: StepEvent, recording: bool) -> None:
        self.started.append(event.started)
        self.recorded.append(recording)
        if recording:
            self.ee_after.append(np.array(event.obs.ee_pos, dtype=float))


class Driver(threading.Thread):
    """The controlling tab: drags the gizmo around a circle and sends queued clicks in between, so one
    thread alone writes to its websocket."""

    def __init__(self, bench: Workbench, tab: ScriptedTab, hz: float) -> None:
        super().__init__(name="load-driver", daemon=True)
        self.bench, self.tab, self.period = bench, tab, 1.0 / hz
        self.clicks: queue.Queue[Any] = queue.Queue()
        self.halt = threading.Event()

    def run(self) -> None:
        gizmo = self.bench.teleop.gizmo
        centre, quat = (np.array(v) for v in self.bench.session.target)
        self.tab.drag(gizmo, centre, quat, "start")
        start = time.monotonic()
        while not self.halt.wait(self.period):
            while not self.clicks.empty():
                self.tab.click(self.clicks.get())
            angle = 2 * np.pi * (time.monotonic() - start) / 4.0
            self.tab.drag(gizmo, centre + 0.06 * np.array([np.cos(angle) - 1, np.sin(angle), 0.0]), quat)
        self.tab.drag(gizmo, centre, quat, "end")


def _wait(condition, what: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.02)


def loop_rate(started: list[float], hz: float) -> dict[str, float]:
    """The loop's rate over a run of step start times, overall and in WINDOW_S windows."""
    t = np.asarray(started)
    gaps = np.diff(t)
    span = t[-1] - t[0]
    edges = np.arange(t[0], t[-1] - WINDOW_S + 1e-9, WINDOW_S)
    windows = [np.count_nonzero((t >= a) & (t < a + WINDOW_S)) / WINDOW_S for a in edges]
    in_band = [abs(w / hz - 1) <= RATE_TOLERANCE for w in windows]
    return {
        "steps": len(t),
        "rate_hz": float((len(t) - 1) / span) if span > 0 else float("nan"),
        "window_min_hz": float(min(windows, default=float("nan"))),
        "window_max_hz": float(max(windows, default=float("nan"))),
        "windows": len(windows),
        "windows_within_5pct": int(sum(in_band)),
        "max_gap_ms": float(gaps.max() * 1e3) if len(gaps) else float("nan"),
        "late_steps": int(np.count_nonzero(gaps > 1.5 / hz)),
    }


def rss_trend(samples: list[tuple[float, float]]) -> dict[str, float]:
    """Growth of (time, MB) samples: last minus first, and the least-squares slope per minute."""
    t = np.array([s[0] for s in samples])
    mb = np.array([s[1] for s in samples])
    slope = float(np.polyfit(t / 60.0, mb, 1)[0]) if len(samples) >= 3 else float("nan")
    return {"start_mb": float(mb[0]), "end_mb": float(mb[-1]), "max_mb": float(mb.max()),
            "growth_mb": float(mb[-1] - mb[0]), "slope_mb_per_min": slope}  # fmt: skip


def verify_in_subprocess(path: Path) -> dict[str, Any]:
    """The saved file read and decoded completely (``full_entry``, what `grmg data verify` does)
    in a fresh process, so its peak memory is its own."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run([sys.executable, "-c", VERIFY, str(path)], capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise RuntimeError(f"verifying {path} failed: {done.stderr[-2000:]}")
    return json.loads(done.stdout)


@dataclass
class RecordingResult:
    name: str
    seconds: float
    path: str
    frames: int  # in the saved episode
    recorded_steps: int  # control steps that ran while it recorded
    frames_minus_steps: int  # 0 when every control step is exactly one frame
    states_match: bool  # frame k+1 shows the state control step k ended in, for every k
    verify: dict[str, Any]
    rate: dict[str, float]
    rss: dict[str, float]


@dataclass
class LoadResult:
    settings: dict[str, Any]
    recordings: list[RecordingResult] = field(default_factory=list)
    rss_samples: list[tuple[float, float, str]] = field(default_factory=list)  # (s since start, MB, phase)
    received_mb: list[float] = field(default_factory=list)  # per scripted watching tab
    load_average: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cpu_count: int = 0
    server_max_rss_mb: float = 0.0


class LoadRun:
    """One run: the workbench, its tabs and the measurements; ``run`` drives the phases."""

    def __init__(self, load: LoadSettings, folder: Path) -> None:
        self.load = load
        self.bench = Workbench(WorkbenchConfig(recordings=folder, port=0, seed=0)).start()
        self.steps = StepLog()
        session = self.bench.session
        self.bench.session.step_listeners.append(lambda event: self.steps(event, session.recorder.active))
        self.saved: queue.Queue[SavedEpisode] = queue.Queue()
        self.bench.record.saved_listeners.append(self.saved.put)
        self.result = LoadResult(settings=asdict(load), cpu_count=os.cpu_count() or 0)
        self.t0 = time.monotonic()
        self.page = None

    def run(self) -> LoadResult:
        try:
            control = ScriptedTab(self.bench.server)
            _wait(lambda: self.bench.arbiter.holder == control.client_id, "the first tab to get control")
            watchers = [ScriptedTab(self.bench.server) for _ in range(self.load.tabs - int(self.load.browser))]
            driver = Driver(self.bench, control, self.load.drag_hz)
            driver.start()
            with self._browser():
                self._idle(2.0, "warm-up")
                self._record("watched", self.load.watch_s, driver)
                if self.load.long_s > 0:
                    self._record("long", self.load.long_s, driver)
            driver.halt.set()
            driver.join(10)
            self.result.received_mb = [tab.received_bytes / 2**20 for tab in watchers]
            for tab in [control, *watchers]:
                tab.close()
        finally:
            self.bench.stop()
        self.result.load_average = os.getloadavg()
        self.result.server_max_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        return self.result

    def _browser(self) -> contextlib.AbstractContextManager:
        """A headless Chromium watching (with ``browser``), else nothing."""
        return self._chromium() if self.load.browser else contextlib.nullcontext()

    @contextlib.contextmanager
    def _chromium(self):
        from headless import close_page, open_page
        from playwright.sync_api import sync_playwright

        with tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
            context, page = open_page(p, self.bench.url, Path(profile))
            self.page = page
            try:
                yield
            finally:
                self.page = None
                close_page(context, page)

    def _idle(self, seconds: float, phase: str) -> None:
        """Wait ``seconds``, sampling the RSS every ``rss_every_s`` (Chromium's driver is serviced
        while waiting: Playwright's sync API runs only inside its calls)."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.result.rss_samples.append((time.monotonic() - self.t0, rss_mb(), phase))
            pause = min(left, self.load.rss_every_s)
            if self.page is not None:
                self.page.wait_for_timeout(pause * 1e3)
            else:
                time.sleep(pause)

    def _record(self, name: str, seconds: float, driver: Driver) -> None:
        session, first = self.bench.session, len(self.steps.started)
        driver.clicks.put(self.bench.record.record)
        _wait(lambda: session.recorder.active, f"the {name} recording to start")
        started = time.monotonic()
        self._idle(seconds, name)
        driver.clicks.put(self.bench.record.save)
        saved = self.saved.get(timeout=120)
        elapsed = time.monotonic() - started
        self.result.rss_samples.append((time.monotonic() - self.t0, rss_mb(), name))
        recorded = [i for i in range(first, len(self.steps.started)) if self.steps.recorded[i]]
        verified = verify_in_subprocess(saved.path)
        ee = np.array(verified.pop("ee")).reshape(-1, 3)
        after = np.array(self.steps.ee_after).reshape(-1, 3)
        matches = len(ee) == len(recorded) == len(after) and bool(np.allclose(ee[1:], after[:-1], atol=1e-12))
        rss = [(t, mb) for t, mb, phase in self.result.rss_samples if phase == name]
        self.result.recordings.append(
            RecordingResult(
                name=name,
                seconds=elapsed,
                path=str(saved.path),
                frames=saved.frames,
                recorded_steps=len(recorded),
                frames_minus_steps=saved.frames - len(recorded),
                states_match=matches,
                verify=verified,
                rate=loop_rate([self.steps.started[i] for i in recorded], self.bench.config.control_hz),
                rss=rss_trend(rss),
            )
        )
        self.steps.ee_after.clear()  # a recording's states are checked once; the list stays bounded


def holds_rate(rate: dict[str, float], hz: float) -> bool:
    """Every window, and the whole recording, within RATE_TOLERANCE of the control rate."""
    return rate["windows_within_5pct"] == rate["windows"] and abs(rate["rate_hz"] / hz - 1) <= RATE_TOLERANCE


def report(result: LoadResult, hz: float) -> str:
    rows = []
    for r in result.recordings:
        rate, rss = r.rate, r.rss
        windows = (
            f"{rate['windows_within_5pct']}/{rate['windows']} "
            f"(min {rate['window_min_hz']:.1f}, max {rate['window_max_hz']:.1f} Hz)"
        )
        memory = f"{rss['start_mb']:.0f} -> {rss['end_mb']:.0f} (max {rss['max_mb']:.0f}) MB"
        verified = r.verify["error"] or f"ok, {r.verify['frames']} frames"
        rows += [
            [r.name, "recorded", f"{r.seconds:.0f} s"],
            [r.name, "control loop rate (overall)", f"{rate['rate_hz']:.3f} Hz"],
            [r.name, f"{WINDOW_S:.0f} s windows within 5 % of {hz:g} Hz", windows],
            [r.name, f"holds {hz:g} Hz within 5 %", "yes" if holds_rate(rate, hz) else "no"],
            [r.name, "longest gap between steps", f"{rate['max_gap_ms']:.0f} ms"],
            [r.name, "steps more than 1.5 periods after the last", str(rate["late_steps"])],
            [r.name, "frames saved / control steps while recording", f"{r.frames} / {r.recorded_steps}"],
            [r.name, "frame k+1 = state after step k (all k)", "yes" if r.states_match else "no"],
            [r.name, "verify (full decode)", verified],
            [r.name, "verify peak RSS (its own process)", f"{r.verify['peak_rss_mb']:.0f} MB"],
            [r.name, "server RSS start -> end", memory],
            [r.name, "server RSS slope", f"{rss['slope_mb_per_min']:+.2f} MB/min"],
        ]
    browser = " + headless Chromium" if result.settings["browser"] else ""
    scripted = result.settings["tabs"] - int(result.settings["browser"])
    title = (
        f"Workbench under load: {scripted} scripted watching tabs{browser}, one controlling tab dragging "
        f"({result.cpu_count} CPUs, load average {result.load_average[0]:.1f} at the end)"
    )
    received = ", ".join(f"{mb:.0f}" for mb in result.received_mb)
    table = markdown_table(title, ["recording", "measure", "value"], rows)
    return f"{table}\nMB received per scripted watching tab: {received}\n\n{rss_by_minute(result)}"


def rss_by_minute(result: LoadResult) -> str:
    """The server's RSS over the run, one sample a minute (every sample is in the JSON)."""
    lines = ["Server RSS (MB) over the run, one sample a minute:", ""]
    for name in dict.fromkeys(phase for _, _, phase in result.rss_samples):
        samples = [(t, mb) for t, mb, phase in result.rss_samples if phase == name]
        start, shown, values = samples[0][0], -60.0, []
        for t, mb in samples:
            if t - start - shown >= 60.0:
                shown = t - start
                values.append(f"{mb:.0f}")
        lines.append(f"- {name}: {' '.join(values)}")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tabs", type=int, default=5, help="watching tabs (default 5)")
    parser.add_argument("--browser", action="store_true", help="one of the watching tabs is headless Chromium")
    parser.add_argument("--watch-s", type=float, default=300.0, help="first recording, in seconds (default 300)")
    parser.add_argument("--long-s", type=float, default=600.0, help="second recording, in seconds (default 600)")
    parser.add_argument("--rss-every", type=float, default=5.0, help="seconds between RSS samples (default 5)")
    add_out_option(parser, None)
    args = parse_args(parser, quick={"watch_s": 60.0, "long_s": 60.0})
    load = LoadSettings(args.tabs, args.browser, args.watch_s, args.long_s, args.rss_every)
    with tempfile.TemporaryDirectory() as folder:
        result = LoadRun(load, Path(folder)).run()
    for r in result.recordings:
        r.path = Path(r.path).name  # the temporary folder is gone
    save(args.out, report(result, WorkbenchConfig().control_hz), {"settings": settings(args), **asdict(result)})


if __name__ == "__main__":
    main()
