"""Workbench teleop speed: the control loop's rate and cost, the 3D view's update rate, and the
gizmo-to-arm latency, without and with a browser (headless Chromium) connected to the server.

    MUJOCO_GL=egl python benchmarks/speed/teleop_loop.py [--trials 20] [--no-browser] [--out STEM] [--quick]

What is measured, in the real workbench (viser server, MuJoCo, mink; nothing stubbed):
- *step cost*: one control step as the loop runs it -- IK, 50 physics substeps, both camera renders,
  the camera panel images and the scene snapshot -- and one scene push (mjviser's update of every
  body). Their sum gives the fastest the loop could run unpaced; it is paced at the control rate.
  A breakdown on a separate simulator: IK + physics, the two renders, the two JPEG encodings.
- *rates while dragging*: control steps/s (10 by design) and 3D-view pushes/s (interpolated
  between control steps; the aim is >= 30 Hz while the arm moves), while a scripted tab drags
  the gizmo around a circle.
- *latency*: a scripted tab (viser's websocket protocol, like the browser) moves the gizmo 5 cm;
  measured from sending the message until (a) the server holds the new target, (b) the next control
  step begins (the 10 Hz tick: 0-100 ms later by design), (c) the pushed 3D view shows the hand
  5 mm on its way, (d) the simulated EE is within 1 cm of the target. The browser, when
  connected, only watches (drawing in software WebGL): it adds the cost of serving a second client.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))  # the scripted tab and headless Chromium
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import cv2
import numpy as np
from headless import close_page, open_page
from report import add_out_option, parse_args, save, settings
from wsclient import ScriptedTab

from grmg.sim.env import EnvConfig, TabletopEnv
from workbench.app import Workbench
from workbench.config import WorkbenchConfig


def _wait(condition, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s  # the clock of StepEvent.started
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)  # polling more often steals the GIL from the loop being measured
    return True


def breakdown_ms(n: int = 50) -> dict[str, float]:
    """The parts of a control step, timed one by one on a simulator of the main thread's own."""
    env = TabletopEnv(EnvConfig(render=False))
    env.reset(0)
    hold = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])

    def ms(fn) -> float:
        fn()
        start = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - start) / n * 1e3

    images = env.render()
    parts = {
        "IK + physics ms": ms(lambda: env.step(hold)),
        "2 camera renders ms": ms(env.render),
        "2 JPEG encodes ms": ms(lambda: [cv2.imencode(".jpg", im) for im in images.values()]),
    }
    env.close()
    return parts


def push_cost_ms(bench: Workbench, n: int = 200) -> float:
    """One scene push of every body (what the mirror does up to 50 times a second)."""
    data = bench.session.env.data
    xpos, xquat = data.xpos.copy(), data.xquat.copy()
    start = time.perf_counter()
    for i in range(n):
        xpos[:, 0] += 1e-4 * (-1) ** i  # a different pose each time, like a moving arm
        bench.mirror.show(xpos, xquat)
    return (time.perf_counter() - start) / n * 1e3


def drag_rates(bench: Workbench, tab: ScriptedTab, seconds: float) -> dict[str, float]:
    """Drag the gizmo around a 6 cm circle for ``seconds``; control steps/s and pushes/s meanwhile."""
    gizmo = bench.teleop.gizmo
    centre, quat = np.array(bench.session.target[0]), np.array(bench.session.target[1])
    steps_before = bench.session.env.steps
    pushes_before = len(bench.mirror.push_times)
    tab.drag(gizmo, centre, quat, "start")
    start = time.perf_counter()
    while (t := time.perf_counter() - start) < seconds:
        angle = 2 * np.pi * t / 2.0
        tab.drag(gizmo, centre + 0.06 * np.array([np.cos(angle) - 1, np.sin(angle), 0.0]), quat)
        time.sleep(1 / 60)  # a browser sends drag updates at its frame rate
    tab.drag(gizmo, centre, quat, "end")
    elapsed = time.perf_counter() - start
    step_ms = [s * 1e3 for s in bench.loop.step_seconds[-int(seconds * 10) :]]
    return {
        "control steps/s": (bench.session.env.steps - steps_before) / elapsed,
        "3D pushes/s": (len(bench.mirror.push_times) - pushes_before) / elapsed,
        "step ms (median)": statistics.median(step_ms),
        "step ms (max)": max(step_ms),
    }


def latency(bench: Workbench, tab: ScriptedTab, trials: int) -> dict[str, list[float]]:
    gizmo = bench.teleop.gizmo
    hand = bench.session.env.model.body("hand").id
    rng = np.random.default_rng(0)
    step_starts: list[float] = []
    bench.session.step_listeners.append(lambda event: step_starts.append(event.started))
    names = ("server has target", "next control step began", "3D view moved 5 mm", "EE within 1 cm")
    out: dict[str, list[float]] = {name: [] for name in names}
    for k in range(trials):
        pos, quat = bench.session.ee_pose()
        target = pos + np.array([0.05, 0.0, 0.0]) * (1 if k % 2 == 0 else -1)
        _wait(lambda: bench.mirror.pushed_position(hand) is not None)
        shown = bench.mirror.pushed_position(hand)
        time.sleep(rng.uniform(0.0, 0.1))  # a random phase against the 10 Hz control tick
        t0 = time.monotonic()
        tab.drag(gizmo, target, quat)
        marks = [
            lambda t=target: np.allclose(bench.session.target[0], t),
            lambda t0=t0: any(s > t0 for s in step_starts[-3:]),
            lambda s=shown: np.linalg.norm(bench.mirror.pushed_position(hand) - s) > 0.005,
            lambda t=target: np.linalg.norm(bench.session.ee_pose()[0] - t) < 0.01,
        ]
        for name, reached in zip(names, marks, strict=True):
            if _wait(reached, timeout_s=5.0):
                out[name].append((time.monotonic() - t0) * 1e3)
        # The step is seen when it ends; its start time is in the event.
        out["next control step began"][-1] = (min(s for s in step_starts if s > t0) - t0) * 1e3
        time.sleep(0.6)  # let the arm settle
    bench.session.step_listeners.pop()
    return out


def measure(bench: Workbench, tab: ScriptedTab, trials: int, seconds: float) -> dict[str, float]:
    result = drag_rates(bench, tab, seconds)
    for name, values in latency(bench, tab, trials).items():
        result[f"{name}: median ms"] = statistics.median(values) if values else float("nan")
        result[f"{name}: p90 ms"] = float(np.percentile(values, 90)) if values else float("nan")
    result["scene push ms"] = push_cost_ms(bench)
    result.update(breakdown_ms())
    result["unpaced loop rate /s"] = 1e3 / (result["step ms (median)"] + result["scene push ms"])
    return result


def run(trials: int, seconds: float, browser: bool) -> dict[str, dict[str, float]]:
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        bench = Workbench(WorkbenchConfig(recordings=Path(tmp), port=0, seed=0)).start()
        try:
            tab = ScriptedTab(bench.server)  # first to connect: it holds control
            _wait(lambda: bench.arbiter.holder == tab.client_id)
            time.sleep(0.5)
            results["no browser"] = measure(bench, tab, trials, seconds)
            if browser:
                from playwright.sync_api import sync_playwright

                with sync_playwright() as p:
                    context, page = open_page(p, bench.url, Path(tmp) / "profile")
                    page.wait_for_timeout(2000)
                    results["headless Chromium watching"] = measure(bench, tab, trials, seconds)
                    close_page(context, page)
            tab.close()
        finally:
            bench.stop()
    return results


def report(results: dict[str, dict[str, float]]) -> str:
    columns = list(results)
    lines = ["| measure | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for key in next(iter(results.values())):
        lines.append(f"| {key} | " + " | ".join(f"{results[c][key]:.1f}" for c in columns) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=20, help="latency trials per setting (default 20)")
    parser.add_argument("--seconds", type=float, default=5.0, help="seconds of circular dragging (default 5)")
    parser.add_argument("--no-browser", action="store_true", help="skip the run with headless Chromium")
    add_out_option(parser, None)
    args = parse_args(parser, quick={"trials": 6, "seconds": 3.0})
    results = run(args.trials, args.seconds, browser=not args.no_browser)
    md = f"# Workbench teleop loop ({os.cpu_count()} CPUs)\n\n{report(results)}\n"
    save(args.out, md, {"settings": settings(args), "cpu_count": os.cpu_count(), "results": results})


if __name__ == "__main__":
    main()
