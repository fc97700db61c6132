"""Simulator speed: control steps per second (physics + IK, no rendering), its breakdown, and
camera frames per second at 64, 128 and 224 px with the fast render settings (offscreen buffer
sized to the camera, no shadows) against MuJoCo's defaults (640x480 buffer, 4096 shadow map),
measured in the same run.

    MUJOCO_GL=egl python benchmarks/speed/sim_speed.py [--steps 400] [--frames 60] [--out STEM]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import mujoco
import numpy as np
from report import add_out_option, markdown_table, parse_args, save, settings

from grmg.sim.env import EnvConfig, TabletopEnv

SIZES = (64, 128, 224)


def _rate(fn, n: int) -> float:
    fn()  # warm-up
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return n / (time.perf_counter() - start)


def control_rates(steps: int) -> dict[str, float]:
    env = TabletopEnv(EnvConfig(variant="A", render=False))
    env.reset(0)
    rng = np.random.default_rng(0)
    actions = np.concatenate([rng.uniform(-0.01, 0.01, (steps + 1, 6)), rng.integers(0, 2, (steps + 1, 1))], axis=1)
    it = iter(actions)
    control = _rate(lambda: env.step(next(it)), steps)
    q, (pos, rot) = env.data.qpos[:7].copy(), env.ee_pose()
    ik = _rate(lambda: env.robot.controller.solve(q, pos, rot), steps)
    physics = _rate(lambda: [mujoco.mj_step(env.model, env.data) for _ in range(env.n_substeps)], steps)
    return {"control": control, "ik": ik, "physics": physics, "substeps": env.n_substeps}


def render_fps(size: int, fast: bool, frames: int) -> float:
    env = TabletopEnv(EnvConfig(variant="A", image_size=size, fast_render=fast, render=False))
    env.reset(0)
    fps = _rate(lambda: env.render(("static",)), frames)
    env.close()
    return fps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=400, help="control steps to time")
    parser.add_argument("--frames", type=int, default=60, help="frames to time per setting")
    add_out_option(parser, None)
    args = parse_args(parser)

    r = control_rates(args.steps)
    print(f"control steps/s (IK + {r['substeps']} physics substeps, no rendering): {r['control']:8.1f}")
    print(f"  IK solves/s alone:                                       {r['ik']:8.1f}")
    print(f"  physics control steps/s alone:                           {r['physics']:8.1f}")
    print(f"  real-time factor at 10 Hz:                               {r['control'] / 10:8.1f}x")
    print()
    render = {}
    for size in SIZES:
        fast = render_fps(size, True, args.frames)
        default = render_fps(size, False, max(10, args.frames // 4))
        render[str(size)] = {"fast_fps": fast, "default_fps": default, "ratio": fast / default}
    rows = [[f"{size} px", f"{v['fast_fps']:.1f}", f"{v['default_fps']:.1f}", f"{v['ratio']:.1f}x"]
            for size, v in render.items()]  # fmt: skip
    md = markdown_table("Camera frames/s (static camera)", ["size", "fast", "default", "fast/default"], rows)
    save(args.out, md, {"settings": settings(args), "control": r, "render": render})


if __name__ == "__main__":
    main()
