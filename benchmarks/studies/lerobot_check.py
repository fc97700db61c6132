"""Our LeRobot export checked by LeRobot's own code, in a side environment (runs outside CI).

    python benchmarks/studies/lerobot_check.py [--venv ~/.cache/grmg-lerobot-venv] [--lerobot 0.4.4]
        [--episodes 20] [--image-size 128] [--check-episodes N] [--work DIR] [--out STEM]

1. The side environment: a venv at ``--venv`` with ``pip install lerobot==VERSION`` (reused when it
   already has that version). LeRobot 0.4.4 needs torch < 2.11 and the registry's torchvision
   needs the CUDA build of torch, so it takes the registry's CUDA torch 2.10 (~7 GB, a few minutes;
   it runs on the CPU). torchcodec, LeRobot's default video decoder, needs the system FFmpeg
   libraries (Debian: ``apt-get install ffmpeg``).
2. Expert episodes generated here (``--episodes`` full demonstrations, one per task, on A-C,
   plus one without text and one hand episode without actions, which the export leaves out),
   exported with ``grmg data export --format lerobot``.
3. In the side environment, ``benchmarks/studies/lerobot_venv/read_export.py`` opens the export with
   ``LeRobotDataset(repo_id, root=...)`` under both video backends (torchcodec and PyAV), reads every
   frame of the first ``--check-episodes`` episodes (default all) and compares it with our episode
   files (shapes, task strings, exact actions and states, PSNR of each camera frame, whether it is
   its own recorded frame rather than a neighbour), then draws ACT-style action chunks through a
   DataLoader.
4. The export imported back (``grmg data import``): episode and frame counts, actions, states.
5. The other direction: ``benchmarks/studies/lerobot_venv/write_dataset.py`` writes a small dataset with
   LeRobot's own ``LeRobotDataset.create`` / ``add_frame`` / ``save_episode`` (its default AV1 video,
   a 6-D action, one non-square camera), and ``grmg data import`` turns it into video episodes.

Writes benchmarks/results/lerobot_check.json and .md.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
import pyarrow.parquet as pq
from report import RESULTS, add_out_option, save, shown

from grmg.episodes import read_episode
from grmg.episodes.video import square
from grmg.generation import GenerateConfig, generate
from grmg.interop.lerobot import NO_TEXT_TASK, ExportConfig, ImportConfig, export_lerobot, import_lerobot
from grmg.sim.tasks import TASKS

SIDE_SCRIPT = Path(__file__).parent / "lerobot_venv" / "read_export.py"
WRITER_SCRIPT = Path(__file__).parent / "lerobot_venv" / "write_dataset.py"
FOREIGN_SIZE = 64  # the imported foreign dataset's camera size (its frames are 96 x 128)
DEFAULT_VENV = Path.home() / ".cache" / "grmg-lerobot-venv"


def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def installed_lerobot(venv: Path) -> str | None:
    if not venv_python(venv).exists():
        return None
    probe = "import importlib.metadata as m; print(m.version('lerobot'))"
    result = subprocess.run([venv_python(venv), "-c", probe], capture_output=True, text=True)
    return result.stdout.strip() if result.returncode == 0 else None


def ensure_venv(venv: Path, version: str) -> dict:
    """The side environment with lerobot==version; how long it took when it had to be built."""
    if installed_lerobot(venv) == version:
        return {"venv": shown(venv), "built": False, "install_s": 0.0}
    start = time.monotonic()
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([venv_python(venv), "-m", "pip", "install", "-q", f"lerobot=={version}"], check=True)
    if installed_lerobot(venv) != version:
        raise SystemExit(f"lerobot_check: {venv} still lacks lerobot=={version} after pip install")
    return {"venv": shown(venv), "built": True, "install_s": time.monotonic() - start}


def make_recordings(folder: Path, episodes: int, size: int) -> dict:
    start = time.monotonic()
    tasks = tuple(TASKS)[:episodes]
    full = generate(GenerateConfig(folder, episodes, tasks=tasks, image_size=size, seed=0))
    generate(GenerateConfig(folder, 1, tasks=tasks[:1], image_size=size, seed=100, annotation="no_text"))
    generate(GenerateConfig(folder, 1, tasks=tasks[:1], image_size=size, seed=200, embodiment="hand"))
    return {"full_episodes": full.episodes, "generate_s": time.monotonic() - start}


def write_truth(dataset: Path, recordings: Path, truth: Path, episodes: int) -> None:
    """Our own frames, actions and states of the first exported episodes, found by their grmg/id."""
    records = pq.read_table(dataset / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    truth.mkdir(parents=True)
    tasks = {}
    for record in records[:episodes]:
        e, episode = record["episode_index"], read_episode(recordings / f"{record['grmg/id']}.mcap")
        for cam in ("static", "wrist"):
            np.save(truth / f"ep{e}_{cam}.npy", episode.images[cam])
        np.save(truth / f"ep{e}_action.npy", episode.actions.astype(np.float32))
        np.save(truth / f"ep{e}_state.npy", episode.states.astype(np.float32))
        tasks[str(e)] = episode.meta.instruction or NO_TEXT_TASK
    (truth / "tasks.json").write_text(json.dumps(tasks))


def round_trip(recordings: Path, dataset: Path, back: Path, size: int) -> dict:
    report = import_lerobot(ImportConfig(dataset, back, image_size=size))
    originals = {}
    for path in recordings.glob("*.mcap"):
        e = read_episode(path)
        if e.actions is not None:
            originals[(e.meta.task, e.meta.seed)] = e
    same = 0
    for path in report.paths:
        mine = read_episode(path)
        o = originals[(mine.meta.task, mine.meta.seed)]
        same += (
            len(mine) == len(o)
            and np.array_equal(mine.actions, o.actions.astype(np.float32).astype(np.float64))
            and np.array_equal(mine.states, o.states.astype(np.float32).astype(np.float64))
            and mine.meta.annotation == o.meta.annotation
        )
    return {
        "imported": len(report.paths),
        "exported_originals": len(originals),
        "identical": same,
        "import_s": report.wall_s,
    }


def closest(backend: dict, key: str) -> str:
    aligned, compared = backend["best_match_is_own_frame"][key]
    return f"{aligned}/{compared}"


def foreign_import(venv: Path, work: Path, env: dict[str, str]) -> dict:
    """A dataset LeRobot itself wrote (AV1, 6-D action, one 96 x 128 camera) through ``grmg data import``."""
    root, truth = work / "foreign", work / "foreign-truth"
    cmd = [str(venv_python(venv)), str(WRITER_SCRIPT), "--root", str(root), "--truth", str(truth)]
    written = json.loads(
        subprocess.run(cmd, check=True, env=env, capture_output=True, text=True).stdout.splitlines()[-1]
    )
    report = import_lerobot(ImportConfig(root, work / "foreign-back", image_size=FOREIGN_SIZE))
    tasks = json.loads((truth / "tasks.json").read_text())
    psnrs, frames_match, tasks_match = [], True, True
    for e, path in enumerate(sorted(report.paths)):
        episode, given = read_episode(path), np.load(truth / f"frames_ep{e}.npy")
        frames_match &= len(episode) == len(given) and episode.meta.annotation == "no_action"
        tasks_match &= episode.meta.instruction == tasks[str(e)]
        psnrs += [psnr(a, square(b, FOREIGN_SIZE)) for a, b in zip(episode.images["static"], given, strict=False)]
    return {
        "codec": written["codec"],
        "episodes": len(report.paths),
        "kind": report.kind,
        "why": report.why,
        "frames_match": bool(frames_match),
        "tasks_match": bool(tasks_match),
        "psnr_min": min(psnrs),
        "psnr_mean": float(np.mean(psnrs)),
    }


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return float(10 * np.log10(255.0**2 / max(mse, 1e-12)))


def markdown(result: dict) -> str:
    side, data = result["side"], result["dataset"]
    v = side["versions"]
    lines = [
        "# Our LeRobot export read by LeRobot's own LeRobotDataset\n",
        f"LeRobot {v['lerobot']} (torch {v['torch']}, torchcodec {v['torchcodec']}, PyAV {v['av']}) in a side venv; "
        f"the export: {data['episodes']} episodes, {data['frames']} frames, {data['tasks']} tasks, "
        f"{data['image_size']} px, {data['mb']:.1f} MB, written in {data['export_s']:.1f} s "
        f"({data['left_out']}).\n",
        "| backend | frames read | per-episode counts | index fields | task strings | actions / states exact | "
        "static PSNR min / mean | wrist PSNR min / mean | own frame closest (static · wrist) | frames/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for b in side["backends"]:
        s, w = "observation.images.static", "observation.images.wrist"
        lines.append(
            f"| {b['backend']} | {b['frames_checked']} of {b['total_frames']} | {b['episode_frames_match']} | "
            f"{b['index_fields_ok']} | {b['tasks_ok']} | {b['actions_exact']} / {b['states_exact']} | "
            f"{b['psnr_min'][s]:.1f} / {b['psnr_mean'][s]:.1f} dB | "
            f"{b['psnr_min'][w]:.1f} / {b['psnr_mean'][w]:.1f} dB | "
            f"{closest(b, s)} · {closest(b, w)} | "
            f"{b['frames_per_s']:.0f} |"
        )
    c, r, f = side["chunks"], result["round_trip"], result["foreign_import"]
    shape = side["backends"][0]["shapes"]["observation.images.static"]
    lines += [
        "",
        f"Frames come back as {shape[1]} {shape[0]} in [0, 1]. ACT-style chunks of 10 actions through a "
        f"DataLoader: batch action {c['batch_action_shape']}, images {c['batch_image_shape']}; at an episode's "
        f"last frame the chunk is padded past the end (padding correct: {c['padding_ok']}). LeRobot's loaded "
        f"stats: mean shapes {side['backends'][0]['stats_shapes']}.",
        "",
        f"Import back (`grmg data import`): {r['imported']} episodes of {r['exported_originals']} exported, "
        f"{r['identical']} identical in frame count, annotation, actions and states (float32).",
        "",
        f"A dataset LeRobot itself wrote (`LeRobotDataset.create` / `add_frame` / `save_episode`, its default "
        f"{f['codec']} video, 6-D action, one 96 x 128 camera) through `grmg data import --size {FOREIGN_SIZE}`: "
        f"{f['episodes']} {f['kind']} episodes ({f['why']}); frame counts {f['frames_match']}, "
        f"tasks {f['tasks_match']}, PSNR against the centre-cropped, resized frames LeRobot was given "
        f"{f['psnr_min']:.1f} / {f['psnr_mean']:.1f} dB (min / mean).",
        "",
        "PSNR compares LeRobot's decoded frame with our JPEG-decoded frame (H.264 crf 18 on top of JPEG q90). "
        "'Own frame closest' counts the frames that are closer to their own recorded frame than to a neighbouring "
        "one, out of the frames with a neighbour that visibly differs (recorded frames under 45 dB apart; a still "
        "arm gives neighbours within JPEG noise of each other, which no decoder can tell apart). frames/s is "
        "one process's __getitem__ rate on the 2 shared cores, so it moves with their load.",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--venv", type=Path, default=DEFAULT_VENV, help=f"side environment (default {DEFAULT_VENV})")
    parser.add_argument("--lerobot", default="0.4.4", help="LeRobot version to install there (default 0.4.4)")
    parser.add_argument("--episodes", type=int, default=20, help="full demonstrations, one per task (default 20)")
    parser.add_argument("--image-size", type=int, default=128)
    parser.add_argument("--check-episodes", type=int, help="episodes read frame by frame (default: all)")
    parser.add_argument("--work", type=Path, help="working folder (default: a temporary one, removed after)")
    add_out_option(parser, RESULTS / "lerobot_check")
    args = parser.parse_args()
    venv = ensure_venv(args.venv, args.lerobot)
    work = args.work or Path(tempfile.mkdtemp(prefix="lerobot-check-"))
    try:
        recordings, dataset = work / "recordings", work / "dataset"
        generated = make_recordings(recordings, args.episodes, args.image_size)
        export = export_lerobot(ExportConfig(recordings, dataset))
        checked = export.episodes if args.check_episodes is None else min(args.check_episodes, export.episodes)
        write_truth(dataset, recordings, work / "truth", checked)
        side_json = work / "side.json"
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        cmd = [str(venv_python(args.venv)), str(SIDE_SCRIPT), "--root", str(dataset), "--truth", str(work / "truth")]
        cmd += ["--episodes", str(checked), "--json", str(side_json)]
        subprocess.run(cmd, check=True, env=env)
        side = json.loads(side_json.read_text())
        result = {
            "venv": venv,
            "generated": generated,
            "dataset": {
                "episodes": export.episodes,
                "frames": export.frames,
                "tasks": export.tasks,
                "image_size": args.image_size,
                "mb": sum(p.stat().st_size for p in dataset.rglob("*") if p.is_file()) / 2**20,
                "export_s": export.wall_s,
                "left_out": ", ".join(f"{n} {why}" for why, n in export.left_out.items()) + " left out",
            },
            "side": side,
            "round_trip": round_trip(recordings, dataset, work / "back", args.image_size),
            "foreign_import": foreign_import(args.venv, work, env),
        }
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)
    save(args.out, markdown(result), result)


if __name__ == "__main__":
    main()
