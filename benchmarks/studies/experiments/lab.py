"""What the paper-table experiments share: scale presets, the work folder of cached CLI steps, and
the JSON / Markdown report.

Every step is a `python -m grmg.cli ...` subprocess (the same commands a user runs), with
OMP_NUM_THREADS=1. Its output (a recordings folder, a run folder, an eval JSON) lives in the work
folder under a name that carries a hash of its command line, next to a `<name>.done.json` marker
holding the command and its wall time. A step whose marker exists is reused, so a killed experiment
loses at most the step it was in, and the four scripts share what they have in common (the
fully-annotated A-C data, the GR-MG goal generator, the GR-MG policy) when they use one work folder.
A training run killed midway continues from its newest checkpoint with `--resume`.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))  # this checkout's grmg, not another install's
sys.path.insert(0, str(ROOT / "benchmarks"))  # the shared report.py
from report import portable  # noqa: E402
from tables import (  # noqa: E402  (this folder's table module)
    CEILING,
    FLOOR,
    GOAL_LIMITS,
    LIMITS,
    MODEL_PX,
    chain_reading,
    chain_table,
    data_lines,
    markdown_table,
)

RESULTS = Path(__file__).resolve().parents[2] / "results" / "experiments"
UNSEEN = Path(__file__).resolve().parent / "unseen_instructions.json"


@dataclass(frozen=True)
class Scale:
    """Data sizes, training steps and evaluation sizes of one preset; None = the model config's preset."""

    model: str  # goal generator and policy configuration: tiny, cpu or gpu
    image_size: int  # recorded and rendered camera size (each model resizes to its own)
    full_episodes: int  # fully-annotated expert demonstrations on A, B, C
    play_episodes: int  # unlabelled play episodes (no_text), 6 chained tasks each
    hand_episodes: int  # hand-embodiment no_action episodes (the human-video stand-in)
    test_episodes: int  # fully-annotated demonstrations on the held-out variant D (goal image scoring)
    goalgen_steps: int | None
    policy_steps: int | None  # each policy run: pretraining and finetuning alike
    chains: int  # CALVIN-style chains of 5 on D per agent
    goal_samples: int  # frames scored per goal-image evaluation
    device: str = "cpu"


SCALES: dict[str, Scale] = {
    "tiny": Scale("tiny", 64, 200, 10, 60, 20, 300, 300, 10, 100),
    "small": Scale("tiny", 64, 200, 30, 100, 30, 1500, 1500, 20, 200),
    "cpu": Scale("cpu", 128, 300, 60, 150, 40, None, None, 100, 200),
    "gpu": Scale("gpu", 128, 1000, 200, 500, 100, None, None, 100, 500, device="cuda"),
}
SCALE_HELP = (
    "presets: tiny (tiny models at 16 px, 300 steps, 10 chains: minutes on one core), small (tiny models, "
    "1500 steps, 20 chains), cpu (the cpu configs with their full training presets, 100 chains: hours), "
    "gpu (the gpu configs and presets on cuda, more data)"
)


def parse_args(doc: str) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scale", choices=sorted(SCALES), default="tiny", help=SCALE_HELP + " (default tiny)")
    p.add_argument("--seeds", type=int, default=1, help="independent repetitions: new data, init and chains")
    p.add_argument(
        "--work",
        type=Path,
        default=Path("experiments-work"),
        help="where data, runs and evals go (git-ignored; reused by later runs; default ./experiments-work)",
    )
    p.add_argument("--workers", type=int, default=1, help="chain evaluation processes (default 1)")
    args = p.parse_args()
    if args.seeds < 1 or args.workers < 1:
        p.error("--seeds and --workers must be at least 1")
    return args


def _key(argv: list[str]) -> str:
    return hashlib.sha1(json.dumps(argv).encode()).hexdigest()[:10]


def final_loss(run: Path) -> dict:
    """A training run's last logged loss (so a table of zeros still shows whether the models learnt)."""
    log = run / "log.jsonl"
    if not log.is_file():
        return {}
    losses = [json.loads(line)["loss"] for line in log.read_text().splitlines() if '"loss"' in line]
    return {"first_loss": round(losses[0], 4), "final_loss": round(losses[-1], 4)} if losses else {}


def _short(run: Path) -> str:
    """A run folder's name without its hash: what the step tables show."""
    return run.name.rsplit("-", 1)[0]


class Lab:
    """One experiment's steps: cached CLI subprocesses in the work folder, logged for the report."""

    def __init__(self, name: str, args: argparse.Namespace) -> None:
        self.name, self.scale_name, self.scale = name, args.scale, SCALES[args.scale]
        self.seeds, self.workers = list(range(args.seeds)), args.workers
        self.work = args.work.resolve()
        self.work.mkdir(parents=True, exist_ok=True)
        self.steps: list[dict] = []
        self.started = time.perf_counter()

    # -- running and caching -------------------------------------------------------------------

    def _step(self, kind: str, label: str, out: Path, argv: list[str], resumable: bool = False) -> dict:
        """Run `grmg <argv>` unless `out`'s marker says it ran; returns the marker."""
        marker = out.with_name(out.name + ".done.json")
        if marker.exists():
            done = json.loads(marker.read_text())
            self.steps.append({**done, "label": label, "reused": True, **final_loss(out)})
            return done
        resume = resumable and out.is_dir() and any(out.glob("checkpoints/step_*"))
        if out.exists() and not resume:
            shutil.rmtree(out) if out.is_dir() else out.unlink()
        out.parent.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, "-m", "grmg.cli", *argv, *(["--resume"] if resume else [])]
        print(f"[{self.name}] {label}: {' '.join(cmd[2:])}", flush=True)
        env = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"[{self.name}] {label} failed (exit {proc.returncode}):\n{proc.stdout[-3000:]}")
        done = {
            "kind": kind,
            "label": label,
            "command": ["grmg", *argv],
            "out": str(out),
            "wall_s": round(wall, 1),
            "resumed": resume,
        }
        marker.write_text(json.dumps(done, indent=1))
        self.steps.append({**done, "reused": False, **final_loss(out)})
        print(f"[{self.name}] {label}: {wall:.0f} s", flush=True)
        return done

    def _named(self, folder: str, label: str, argv: list[str]) -> Path:
        return self.work / folder / f"{label}-{_key(argv)}"

    # -- data ----------------------------------------------------------------------------------

    def data(self, part: str, seed: int) -> Path:
        """A generated recordings folder: `full` (A-C demos), `play` (no_text), `hand` (no_action),
        or `test` (full demos on the held-out variant D). Parts and seeds get disjoint base seeds."""
        s = self.scale
        opts = {
            "full": ["--episodes", str(s.full_episodes)],
            "play": ["--episodes", str(s.play_episodes), "--play"],
            "hand": ["--episodes", str(s.hand_episodes), "--embodiment", "hand"],
            "test": ["--episodes", str(s.test_episodes), "--variants", "D"],
        }[part]
        base = 1_000_000 * seed + 100_000 * ["full", "play", "hand", "test"].index(part)
        argv = ["data", "generate", *opts, "--seed", str(base), "--image-size", str(s.image_size)]
        out = self._named("data", f"{part}-s{seed}", argv)
        self._step("data", f"data {part} seed {seed}", out, [*argv, "--out", str(out)])
        return out

    def compose(self, label: str, sources: list[Path], fraction: float = 1.0) -> Path:
        """A folder of hard links to the episodes of `sources` (for `fraction` < 1 only the first
        share of each task's full episodes, the selection `--fraction` makes), so that one training
        run sees several generated parts without generating them again."""
        from grmg.datasets.selection import Selection, select_episodes

        key = [str(p) for p in sources] + [str(fraction)]
        out = self.work / "data" / f"{label}-{_key(key)}"
        marker = out.with_name(out.name + ".done.json")
        if not marker.exists():
            shutil.rmtree(out, ignore_errors=True)
            out.mkdir(parents=True)
            for src in sources:
                for path, _ in select_episodes(src, Selection(fraction=fraction)).episodes:
                    os.link(path, out / path.name)
            marker.write_text(json.dumps({"kind": "compose", "sources": key[:-1], "fraction": fraction}))
        return out

    def relabelled(self, src: Path, instructions: dict[str, str]) -> Path:
        """A copy of `src` whose full episodes carry `instructions[task]` (unseen phrasings)."""
        from grmg.episodes.folder import list_episodes
        from grmg.episodes.relabel import relabel

        out = self.work / "data" / f"{src.name}-unseen-{_key(sorted(instructions.items()))}"
        marker = out.with_name(out.name + ".done.json")
        if not marker.exists():
            shutil.rmtree(out, ignore_errors=True)
            out.mkdir(parents=True)
            for path in src.glob("*.mcap"):
                os.link(path, out / path.name)  # relabel writes a new file and renames it over the link
            for entry in list_episodes(out):
                relabel(out, entry.id, instructions[entry.meta.task])
            marker.write_text(json.dumps({"kind": "relabel", "source": str(src)}))
        return out

    def sizes(self, folder: Path) -> dict:
        """Episodes and frames per annotation, for the report."""
        from grmg.episodes.folder import list_episodes

        out: dict[str, dict[str, int]] = {}
        for e in list_episodes(folder):
            row = out.setdefault(e.meta.annotation, {"episodes": 0, "frames": 0})
            row["episodes"] += 1
            row["frames"] += e.frames
        return out

    # -- training ------------------------------------------------------------------------------

    def _train_flags(self, steps: int | None, seed: int) -> list[str]:
        s = self.scale
        return [
            "--config",
            s.model,
            "--seed",
            str(seed),
            "--device",
            s.device,
            "--quiet",
            *(["--steps", str(steps)] if steps else []),
        ]

    def goalgen(self, data: Path, seed: int, progress: bool = True) -> Path:
        argv = [
            "train",
            "goalgen",
            "--data",
            str(data),
            *self._train_flags(self.scale.goalgen_steps, seed),
            *([] if progress else ["--no-progress"]),
        ]
        out = self._named("runs", f"goalgen-{'progress' if progress else 'noprogress'}-s{seed}", argv)
        what = f"{'with' if progress else 'w/o'} progress, on {data.name.rsplit('-', 1)[0]}"
        self._step("train", f"goal generator ({what}) seed {seed}", out, [*argv, "--out", str(out)], resumable=True)
        return out

    def policy(
        self,
        data: Path,
        seed: int,
        stage: str = "finetune",
        init: Path | None = None,
        fraction: float = 1.0,
        text: bool = True,
        goal_image: bool = True,
    ) -> Path:
        argv = [
            "train",
            "policy",
            "--data",
            str(data),
            "--stage",
            stage,
            "--fraction",
            str(fraction),
            *self._train_flags(self.scale.policy_steps, seed),
            *(["--init", str(init)] if init else []),
            *([] if text else ["--no-text"]),
            *([] if goal_image else ["--no-goal-image"]),
        ]
        out = self._named("runs", f"policy-{stage}-s{seed}", argv)
        what = [
            stage,
            *([f"{fraction:.0%} of demos"] if fraction < 1 else []),
            *(["from pretrained"] if init else []),
            *([] if text else ["no text"]),
            *([] if goal_image else ["no goal image"]),
        ]
        self._step("train", f"policy ({', '.join(what)}) seed {seed}", out, [*argv, "--out", str(out)], resumable=True)
        return out

    # -- evaluation ----------------------------------------------------------------------------

    def chains(
        self,
        agent: str,
        seed: int,
        policy: Path | None = None,
        goalgen: Path | None = None,
        instructions: Path | None = None,
        name: str = "",
    ) -> dict:
        """A chain evaluation on D (`name`: the agent's row, for the step table). Every agent of one
        seed runs the same chains (same chain seeds)."""
        s = self.scale
        argv = [
            "eval",
            "--agent",
            agent,
            "--variant",
            "D",
            "--chains",
            str(s.chains),
            "--seed",
            str(900_000 + 1_000_000 * seed),
            "--workers",
            str(self.workers),
            "--quiet",
        ]
        if agent == "grmg":
            argv += ["--policy", str(policy), "--image-size", str(s.image_size), "--device", s.device]
            argv += ["--goalgen", str(goalgen)] if goalgen else []
        argv += ["--instructions", str(instructions)] if instructions else []
        out = self._named("evals", f"chains-{agent}-s{seed}", argv).with_suffix(".json")
        unseen = ", unseen instructions" if instructions else ""
        self._step("eval", f"chains: {name or agent}{unseen}, seed {seed}", out, [*argv, "--out", str(out)])
        report = json.loads(out.read_text())
        return {k: v for k, v in report.items() if k != "results"}

    def bounds(self, seed: int) -> dict[str, dict]:
        """The scripted expert (ceiling) and the random agent (floor) on the chains every agent of
        `seed` runs; neither reads the instruction, so they also bound the unseen-instructions runs."""
        return {CEILING: self.chains("expert", seed, name=CEILING), FLOOR: self.chains("random", seed, name=FLOOR)}

    def goal_images(self, goalgen: Path, data: Path, split: str, seed: int, name: str = "") -> dict:
        argv = [
            "eval",
            "--goal-images",
            "--goalgen",
            str(goalgen),
            "--data",
            str(data),
            "--split",
            split,
            "--samples",
            str(self.scale.goal_samples),
            "--seed",
            str(seed),
            "--quiet",
        ]
        out = self._named("evals", f"goals-s{seed}", argv).with_suffix(".json")
        self._step(
            "eval",
            f"goal images: {name or _short(goalgen)} on {_short(data)} ({split}), seed {seed}",
            out,
            [*argv, "--out", str(out)],
        )
        return json.loads(out.read_text())

    def copy_current(self, goalgen: Path, data: Path, split: str, seed: int) -> dict:
        """The reference a goal generator must beat: the current frame itself as the goal. `grmg eval
        --goal-images` scores it on exactly the frames it scores the generator on, so this reads it from
        that (cached) evaluation."""
        return {"generated": self.goal_images(goalgen, data, split, seed)["copy_current_frame"]}

    def goal_limits(self) -> str:
        """What limits a goal-image comparison at this scale, for the report."""
        s = self.scale
        return (
            GOAL_LIMITS.format(n=s.goal_samples, seeds=len(self.seeds), px=MODEL_PX[s.model])
            + " "
            + LIMITS[self.scale_name]
        )

    # -- the report ----------------------------------------------------------------------------

    def settings(self) -> dict:
        return {
            "scale": self.scale_name,
            **dataclasses.asdict(self.scale),
            "seeds": self.seeds,
            "work": str(self.work),
            "workers": self.workers,
            "omp_num_threads": 1,
            "machine": f"{platform.machine()}, {os.cpu_count()} cores (shared)",
            "python": platform.python_version(),
        }

    def reading(self, rows: dict[str, list[dict]], expected: list[str], whose: str = "the paper's order") -> str:
        """The paragraph under a chain table at this experiment's scale, seeds and chain count."""
        return chain_reading(rows, expected, self.scale.chains, len(self.seeds), self.scale_name, whose)

    def write_chains(
        self, title: str, rows: dict[str, list[dict]], paper: dict[str, float], data: dict, note: str = ""
    ) -> None:
        """A chain experiment's report: the table with the paper's numbers, its reading, the settings."""
        reading = self.reading(rows, list(paper))
        self.write(
            title,
            [chain_table(rows, paper), "## Reading\n", reading, *([note] if note else [])],
            {**data, "paper_avg_len": paper, "results": rows},
        )

    def write(self, title: str, sections: list[str], data: dict) -> None:
        """Print and save results/experiments/<name>.md and .json with the settings, every step's
        command and wall time, and the total wall time of this invocation."""
        wall = time.perf_counter() - self.started
        fresh = sum(st["wall_s"] for st in self.steps if not st["reused"])
        recorded = sum(st["wall_s"] for st in self.steps)
        s = self.scale
        md = [
            f"# {title}\n",
            *sections,
            "## Settings\n",
            f"Scale `{self.scale_name}`: {s.model} models, {s.image_size} px cameras, seeds {self.seeds}, "
            f"{s.chains} chains of 5 on D per agent and seed, goal generator "
            f"{s.goalgen_steps or 'preset'} steps, each policy run {s.policy_steps or 'preset'} steps, "
            f"{s.goal_samples} goal images per score. One torch thread per process (OMP_NUM_THREADS=1) "
            "on 2 shared cores, one of them busy with another job.\n",
            *data_lines(data.get("data", {})),
            f"Wall time: {recorded / 60:.1f} min of steps in all (this invocation {wall / 60:.1f} min, "
            f"{fresh / 60:.1f} min of it new; the rest reused from the work folder: an earlier run or another "
            "experiment's identical step, its time as first measured).\n",
            markdown_table(
                "Steps",
                ["step", "wall s", "reused", "training loss (first -> last logged)"],
                [
                    [
                        st["label"],
                        f"{st['wall_s']:.0f}",
                        "yes" if st["reused"] else "",
                        f"{st['first_loss']} -> {st['final_loss']}" if "final_loss" in st else "",
                    ]
                    for st in self.steps
                ],
            ).replace("# Steps", "### Steps"),
            "Every command is in the JSON (`steps`).\n",
        ]
        text = "\n".join(md)
        print(text)
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / f"{self.name}.md").write_text(text)
        walls = {"invocation": round(wall, 1), "new_steps": round(fresh, 1), "all_steps": round(recorded, 1)}
        payload = {"experiment": self.name, "settings": self.settings(), **data, "steps": self.steps, "wall_s": walls}
        # every path lies in the work folder: recorded from its name, not from this machine's layout
        (RESULTS / f"{self.name}.json").write_text(json.dumps(portable(payload, self.work), indent=1))
