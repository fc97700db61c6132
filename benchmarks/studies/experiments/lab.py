"""What the paper-table experiments share: scale presets, the work folder of cached CLI steps, and
the JSON / Markdown report.

Every step is a `python -m grmg.cli ...` subprocess (the same commands a user runs), with
OMP_NUM_THREADS=1 (a training step: `--threads`, recorded in its marker). Its output (a recordings
folder, a run folder, an eval JSON) lives in the work folder under a name that carries a hash of its
command line, next to a `<name>.done.json` marker holding the command and its wall time. A step
whose marker exists is reused, so a killed experiment loses at most the step it was in, and the four
scripts share what they have in common (the fully-annotated A-C data, the GR-MG goal generator, the
GR-MG policy) when they use one work folder.
A training run killed midway continues from its newest checkpoint with `--resume`.

A work folder is not the only place a finished step lives: every table's JSON lists its steps with
their commands, wall times and (for evaluations) reports, so `--from-results` puts the steps of the
committed tables back into a new work folder, on another machine, and the table goes on from there. A
recorded model that is not in the work folder is trained again only when a step not yet recorded
needs it (`_need`). Names hash a step's command with the work folder written as WORK, so a step has
the same name in every work folder, and the shipped checkpoints (`--policy default`) by a digest of
their weights, so a newly shipped default is evaluated afresh (`shipped_by_content`).

Several invocations may share a work folder at once (one per core: `--only SEED` runs one seed's
steps): a step holds a lock on `<name>.lock` while it runs, so a second invocation that reaches the
same step waits for it and then reuses it instead of running it twice.

The `shipped` scale trains every model as the shipped default is trained
(benchmarks/release/train_default.sh, whose flags ``POLICY_RECIPE``, ``LOCATOR_RECIPE`` and
``GOALGEN_RECIPE`` repeat, a test keeping the two the same): the policy's data recipe, a trunk then
its locator stage, a goal generator in three runs. Its seed 0 GR-MG is the shipped default itself
(grmg/pretrained/default, trained by those commands at seed 0), so only the ablations and later seeds
train.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import fcntl
import functools
import hashlib
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))  # this checkout's grmg, not another install's
sys.path.insert(0, str(ROOT / "benchmarks"))  # the shared report.py
from report import moved, portable, without_workers  # noqa: E402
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

from grmg.checkpoint import file_digest  # noqa: E402
from grmg.evaluation.tasks import outcomes  # noqa: E402
from grmg.pretrained import pretrained_dir  # noqa: E402
from grmg.signals import sigterm_as_interrupt  # noqa: E402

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
    recipe: bool = False  # the shipped default's data recipe and training runs (full_episodes unused)
    resets: int = 0  # single tasks on D per task, agent and seed (`grmg eval --mode tasks`; 0: chains only)
    act_minutes: float = 0  # LeRobot ACT's training budget for its row (0: no ACT row)


SCALES: dict[str, Scale] = {
    "tiny": Scale("tiny", 64, 200, 10, 60, 20, 300, 300, 10, 100),
    "small": Scale("tiny", 64, 200, 30, 100, 30, 1500, 1500, 20, 200),
    "cpu": Scale("cpu", 128, 300, 60, 150, 40, None, None, 100, 200),
    "gpu": Scale("gpu", 128, 1000, 200, 500, 100, None, None, 100, 500, device="cuda"),
    "shipped": Scale("cpu", 128, 0, 400, 600, 40, None, None, 20, 200, recipe=True, resets=10, act_minutes=83),
}
SCALE_HELP = (
    "presets: tiny (tiny models at 16 px, 300 steps, 10 chains: minutes on one core), small (tiny models, "
    "1500 steps, 20 chains), cpu (the cpu configs with their full training presets, 100 chains: hours), "
    "gpu (the gpu configs and presets on cuda, more data), shipped (every model trained as the shipped "
    "default is, on its data recipe; 20 chains and 10 resets per task on D: a day of two cores per seed)"
)

# The shipped default's training flags (benchmarks/release/train_default.sh: POLICY, LOCATOR, GOALGEN).
POLICY_RECIPE = [
    *["--set", "keypose_input=true", "--set", "w_keypose=0.1", "--set", "locator_size=128"],
    *["--set", "keypose_phase=continued"],
]
LOCATOR_RECIPE = ["--set", "locator_head=cells"]
GOALGEN_RECIPE = [
    *["--steps", "2000", "--warmup-steps", "50"],
    *["--set", "sampler_timestep_share=1.0", "--set", "past_offset=3"],
]
GOALGEN_LRS = ("2e-4", "1e-4")  # its second and third goal generator runs, each from the one before
RECIPE_SEED = 1000  # the data recipe's seed: at the shipped scale every seed trains on the shipped data
SHIPPED = "default"  # what --policy and --goalgen name the shipped checkpoints by
# LeRobot's ACT row (benchmarks/studies/lerobot_act.py): its budget is the shipped policy's training
# wall-clock here (its trunk and locator stage, one thread each: 55 + 28 min for seed 0's policy
# without goal image in results/experiments/ablations.json), one torch thread like every other step,
# and the width lerobot_act.notes.md chose for a CPU budget.
ACT_SCRIPT = "benchmarks/studies/lerobot_act.py"
ACT_FLAGS = ["--threads", "1", "--batch-size", "8"]
ACT_FLAGS += ["--lerobot-arg=--policy.dim_model=256", "--lerobot-arg=--policy.dim_feedforward=1024"]
MAX_STEPS = 150  # control steps per task: `grmg eval`'s default, which every evaluation here uses


LATER = "rows not on every seed yet: the seeds each has"  # the tables of the rows `Lab.partial` gives
NOT_COMPARED = "Not compared above: a row enters the tables and their reading once every seed has run it.\n"


def parse_args(doc: str) -> argparse.Namespace:
    """The options every table takes. Every table is built row by row (`Lab.rows`), so --row can
    pick some of them."""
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
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads of each training step this invocation runs (default 1). A step's name does not "
        "depend on it, so a run stopped at one count resumes at another; each step records its own, and "
        "the table says where it was not 1. 2 on an otherwise idle two-core machine: a goal generator "
        "trains 1.73x as fast (results/goalgen_speed_threads.md)",
    )
    p.add_argument(
        "--only",
        type=int,
        metavar="SEED",
        help="run only this seed's steps and write no table (another invocation on the same --work may run "
        "another seed meanwhile); a run without --only then reuses them and writes the table",
    )
    p.add_argument(
        "--row",
        action="append",
        metavar="LABEL",
        help="with --only: run only this row's steps, as the table names it (repeat for several): a "
        "session too short for the next row in the order can run a later one",
    )
    p.add_argument(
        "--from-results",
        action="store_true",
        help="first put the finished steps recorded in this scale's committed tables (benchmarks/results/"
        "experiments/*.json) into --work: a table begun on another machine goes on here without running "
        "them again (a recorded model is trained again only where a step not recorded yet needs it)",
    )
    p.add_argument(
        "--table-only",
        action="store_true",
        help="run nothing: write the table from the steps already in --work (a row whose steps are not all "
        "there yet is listed as not run yet)",
    )
    args = p.parse_args()
    sigterm_as_interrupt()  # a SIGTERM stops it as Ctrl+C does: the running step is told to stop too (`_command`)
    if args.only is not None and args.table_only:
        p.error("--only runs one seed's steps and --table-only runs none: give one of them")
    if args.row and args.only is None:
        p.error("--row needs --only: a table written from some rows would leave the others out")
    if args.seeds < 1 or args.workers < 1 or args.threads < 1:
        p.error("--seeds, --workers and --threads must be at least 1")
    if args.only is not None and not 0 <= args.only < args.seeds:
        p.error(f"--only {args.only} is not one of the seeds 0..{args.seeds - 1}")
    return args


class NotDone(SystemExit):
    """A step that --table-only found missing from the work folder (uncaught, a one-line exit)."""

    def __init__(self, message: str, step: str) -> None:
        super().__init__(message)
        self.step = step  # its label: what `Lab.row` says its row runs next


def _write(path: Path, data: dict) -> None:
    """JSON written whole or not at all (a marker another invocation may be reading)."""
    part = path.with_name(path.name + ".part")
    part.write_text(json.dumps(data, indent=1))
    part.replace(path)


def final_loss(run: Path) -> dict:
    """A training run's last logged loss (so a table of zeros still shows whether the models learnt)."""
    log = run / "log.jsonl"
    if not log.is_file():
        return {}
    losses = [json.loads(line)["loss"] for line in log.read_text().splitlines() if '"loss"' in line]
    return {"first_loss": round(losses[0], 4), "final_loss": round(losses[-1], 4)} if losses else {}


def threads(step: dict) -> int:
    """The torch threads a step's marker says it ran with (1 for one recorded before markers said)."""
    return step.get("threads", 1)


def wall_cell(step: dict) -> str:
    """A step's wall time for the steps table, saying where it is not one whole run at one thread."""
    notes = []
    if threads(step) != 1:
        notes.append(f"{threads(step)} threads")
    if step.get("resumed"):
        notes.append("the resumed part only")
    return f"{step['wall_s']:.0f}" + (f" ({', '.join(notes)})" if notes else "")


def _without_outcomes(report: dict) -> bool:
    """Whether a single-task report lacks the outcomes a marker now keeps (one written before markers
    kept them): its eval file, where there is one, has them."""
    return "mean_task_success" in report and "outcomes" not in report


def _restored(marker: Path) -> bool:
    """Whether a step's marker is one `Lab.restore` wrote: the step ran elsewhere, and whatever of its
    output is here is a remake (`Lab._need`) not finished yet (a finished one writes its own marker)."""
    return "restored" in json.loads(marker.read_text())


def _record(out: Path) -> dict | None:
    """A step's marker where the output here is not the one it records: not in the work folder, or a
    remake not finished yet (`_restored`); None where it is the step's own, or nothing ran."""
    marker = out.with_name(out.name + ".done.json")
    if not marker.exists():
        return None
    done = json.loads(marker.read_text())
    return done if not out.exists() or "restored" in done else None


@functools.cache
def shipped_digest(kind: str) -> str:
    """The first 10 hex digits of the sha256 of the shipped `kind` checkpoint's weights."""
    return file_digest(pretrained_dir(SHIPPED, kind) / "model.safetensors")[:10]


def shipped_by_content(argv: list) -> list:
    """`argv` with each `--policy default` / `--goalgen default` written as `default@<digest>`: what a
    step's name hashes and its marker records. A step is named by its command, and that names the
    shipped checkpoints by name alone, so a new shipped default would otherwise find the evaluations
    of the one before it and reuse them; a recorded step without a digest matches no step here."""
    kinds = {"--policy": "policy", "--goalgen": "goalgen"}
    return [
        f"{a}@{shipped_digest(kinds[argv[i - 1]])}" if a == SHIPPED and i and argv[i - 1] in kinds else a
        for i, a in enumerate(argv)
    ]


def _short(run: Path | str) -> str:
    """A run folder's name without its hash: what the step tables show (SHIPPED as it is)."""
    return run if isinstance(run, str) else run.name.rsplit("-", 1)[0]


class Lab:
    """One experiment's steps: cached CLI subprocesses in the work folder, logged for the report."""

    def __init__(self, name: str, args: argparse.Namespace) -> None:
        self.name, self.scale_name, self.scale = name, args.scale, SCALES[args.scale]
        self.seeds, self.workers = list(range(args.seeds)), args.workers
        self.threads: int = getattr(args, "threads", 1)  # of a training step (evaluations set their own)
        self.only = getattr(args, "only", None)
        if self.only is not None:
            self.seeds = [self.only]
        self.table_only = getattr(args, "table_only", False)
        self.only_rows: list[str] | None = getattr(args, "row", None)
        self.missing: dict[str, list[int]] = {}  # under --table-only: row -> seeds whose steps are not all done
        self.work = args.work.resolve()
        self.work.mkdir(parents=True, exist_ok=True)
        self.steps: list[dict] = []
        # outputs of recorded steps that are not in the work folder: path -> what makes it (`_need`)
        self._pending: dict[str, Callable[[], object]] = {}
        self.started = time.perf_counter()
        if getattr(args, "from_results", False):
            print(f"[{name}] {self.restore()} finished steps put into {self.work} from {RESULTS}", flush=True)
        if absent := self.absent():
            print(f"[{name}] {absent}", flush=True)

    def key(self, hashed: list) -> str:
        """The hash in a step's name: of what defines the step (its command), with paths in the work
        folder written from WORK and files of the checkout by their path in it, so that a step recorded
        in another work folder or checkout matches. A `grmg eval`'s `--workers N` is left out: how many
        processes run the chains does not change its report, so a row evaluated at two workers and a
        table written at one find the same step. (The ACT script keeps it: its training folder was
        named with it.)"""
        if hashed[:1] == ["eval"]:
            hashed = without_workers(hashed)
        here = moved(hashed, {str(self.work): "WORK", str(ROOT): "."})
        return hashlib.sha1(json.dumps(here).encode()).hexdigest()[:10]

    def restore(self) -> int:
        """Write into the work folder the markers of the finished steps that the committed tables at
        this scale record (and the reports of their evaluations); returns how many were new. Each
        step is named again by `key`, its inputs by their own new names, so a table recorded by an
        older naming or in another folder still matches."""
        count = 0
        for table in sorted(RESULTS.glob("*.json")):
            data = json.loads(table.read_text())
            if data.get("settings", {}).get("scale") != self.scale_name:
                continue
            renamed: dict[str, str] = {}  # recorded output -> its path here
            for st in data.get("steps", []):
                if "out" not in st or "hashed" not in st:
                    continue  # the shipped default, or a step recorded before steps kept what they hash
                st = moved(st, {data["settings"]["work"]: str(self.work)})
                hashed = [renamed.get(a, a) if isinstance(a, str) else a for a in st["hashed"]]
                old = Path(st["out"])
                suffix = ".json" if old.name.endswith(".json") else ""
                out = old.parent / f"{old.name.removesuffix(suffix).rsplit('-', 1)[0]}-{self.key(hashed)}{suffix}"
                renamed[str(old)] = str(out)
                marker = out.with_name(out.name + ".done.json")
                if marker.exists() or (st["kind"] == "eval" and "report" not in st):
                    continue
                out.parent.mkdir(parents=True, exist_ok=True)
                if st["kind"] == "eval":
                    _write(out, st["report"])
                keep = {k: v for k, v in st.items() if k != "reused"}
                if "command" in st:  # a step made in-process (`make`: links) has none
                    keep["command"] = [renamed.get(a, a) for a in st["command"]]
                _write(marker, {**keep, "hashed": hashed, "out": str(out), "restored": table.name})
                count += 1
        return count

    def absent(self) -> str:
        """What a run here may have to make again first: the recorded steps (`restore`) whose data or
        model is not in the work folder, or only partly (a remake under way or stopped), with the time
        each took where it ran. --table-only counts them done, as the table has their record, so a row's
        next step does not show them, and a session planned on that alone runs short."""
        steps = []
        for marker in sorted(self.work.glob("*/*.done.json")):
            done = json.loads(marker.read_text())
            if "restored" in done and done["kind"] != "eval":
                steps.append(done)
        if not steps:
            return ""
        listed = "; ".join(
            f"{st['label']} ({st['wall_s'] / 60:.0f} min{', begun here' if Path(st['out']).exists() else ''})"
            for st in steps
        )
        total = sum(st["wall_s"] for st in steps) / 3600
        return (
            f"{len(steps)} recorded steps have no finished output in {self.work}, {total:.1f} h as recorded; a "
            f"step not done yet that uses one makes it again first: {listed}"
        )

    # -- running and caching -------------------------------------------------------------------

    def _step(self, kind: str, label: str, out: Path, argv: list, make: Callable[[], None] | None = None) -> dict:
        """Run `grmg <argv> --out <out>` (or `make()`, which fills the folder `out` from the paths in
        `argv`) unless `out`'s marker says it ran; returns the marker, an evaluation's with its `report`
        (`_report`). What an interrupted step left is kept where the command continues from it: a
        training run's checkpoints (it resumes) and a data folder's episodes (generation skips those
        already written)."""
        marker = out.with_name(out.name + ".done.json")
        if self.table_only:  # never waits: a step another invocation is running is not done yet
            if not marker.exists():
                raise NotDone(f"[{self.name}] --table-only: step {label!r} is not in {self.work} yet", label)
            return self._reuse(label, out, marker)
        out.parent.mkdir(parents=True, exist_ok=True)
        with self._locked(out):
            if marker.exists() and (out.exists() or kind != "eval"):
                if not out.exists():  # recorded elsewhere (--from-results): made again if a step needs it
                    self._pending[str(out)] = lambda: self._run(kind, label, out, argv, marker, make)
                    return self._reuse(label, out, marker)
                if kind == "eval" or not _restored(marker):  # else a remake (`_need`) stopped midway: it goes on
                    return self._reuse(label, out, marker)
            return self._run(kind, label, out, argv, marker, make)

    @contextlib.contextmanager
    def _locked(self, out: Path) -> Iterator[None]:
        """Holds `<out>.lock`: waits while another invocation makes `out`."""
        with open(out.with_name(out.name + ".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            yield

    def _need(self, *inputs: object) -> None:
        """Make the outputs among `inputs` that are recorded but not in the work folder (and theirs)."""
        for path in map(str, inputs):
            if make := self._pending.pop(path, None):
                with self._locked(Path(path)):
                    if Path(path).exists() and not _restored(Path(path + ".done.json")):  # made meanwhile
                        continue
                    self.steps = [st for st in self.steps if st.get("out") != path]  # its reuse: now it runs
                    make()

    def _reuse(self, label: str, out: Path, marker: Path) -> dict:
        done = json.loads(marker.read_text())
        stale = "report" not in done or (_without_outcomes(done["report"]) and out.exists())
        if done["kind"] == "eval" and stale:  # a marker written before markers kept the report, or its outcomes
            done["report"] = self._report(out)
        if all(st.get("out") != str(out) for st in self.steps):  # once, however many seeds or rows share it
            self.steps.append({**done, "label": label, "reused": True, **self.final_loss(out)})
        return done

    def final_loss(self, run: Path) -> dict:
        """`final_loss` of a run, or as its marker recorded it where the run here is not the one it
        records: not in the work folder, or a remake not finished yet."""
        if (done := _record(run)) is None:
            return final_loss(run)
        return {k: v for k, v in done.items() if k in ("first_loss", "final_loss")}

    def _run(
        self, kind: str, label: str, out: Path, argv: list, marker: Path, make: Callable[[], None] | None = None
    ) -> dict:
        self._need(*argv)
        pattern = {"train": "checkpoints/step_*", "data": "*.mcap"}.get(kind) if make is None else None
        resume = bool(pattern) and out.is_dir() and any(out.glob(pattern))
        if out.exists() and not resume:
            shutil.rmtree(out) if out.is_dir() else out.unlink()
        t0 = time.perf_counter()
        if make is None:
            again = ["--resume"] if resume and kind == "train" else []  # data generation skips what is there itself
            self._command(
                label, [*self._program(argv), "--out", str(out), *again], self.threads if kind == "train" else 1
            )
        else:
            out.mkdir(parents=True)
            make()
        wall = time.perf_counter() - t0
        done = {
            "kind": kind,
            "label": label,
            **({"command": [*self._program(argv), "--out", str(out)]} if make is None else {}),
            "out": str(out),
            "hashed": shipped_by_content(argv),
            "wall_s": round(wall, 1),
            "resumed": resume,
            **({"threads": self.threads} if kind == "train" else {}),
            **final_loss(out),
            **({"sizes": self.sizes(out)} if kind == "data" else {}),
            **({"report": self._report(out)} if kind == "eval" else {}),
        }
        # files of this checkout by their path in it (commands run from its root), the work folder as it
        # is even where it lies inside the checkout: a table written from another checkout then
        # records no path of this one
        done = moved(done, {str(self.work): str(self.work), str(ROOT): "."})
        _write(marker, done)
        self.steps.append({**done, "reused": False})
        print(f"[{self.name}] {label}: {wall:.0f} s", flush=True)
        return done

    @staticmethod
    def _program(argv: list[str]) -> list[str]:
        """A step's command: `grmg <argv>`, or for a script of this checkout (`*.py`) the script's."""
        return argv if argv[0].endswith(".py") else ["grmg", *argv]

    def _command(self, label: str, command: list[str], threads: int = 1) -> None:
        """Run `grmg ...` as this checkout's `python -m grmg.cli` (a script as `python SCRIPT`) with
        `threads` torch threads; exits on failure. The checkout leads PYTHONPATH so that a script
        imports this checkout's grmg as `-m` does, installed or not (a script's own folder leads its
        sys.path)."""
        print(f"[{self.name}] {label}: {' '.join(command)}", flush=True)
        path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
        env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        env["PYTHONPATH"] = path
        cmd = [sys.executable, *(["-m", "grmg.cli", *command[1:]] if command[0] == "grmg" else command)]
        with subprocess.Popen(
            cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        ) as proc:
            try:
                output, _ = proc.communicate()
            except KeyboardInterrupt:  # Ctrl+C, or SIGTERM (`parse_args`): a training step checkpoints its step
                proc.send_signal(signal.SIGTERM)  # (a Ctrl+C reached it already, and this changes nothing)
                print(f"[{self.name}] {label}: stopping ...\n{proc.communicate()[0][-3000:]}", flush=True)
                raise
        if proc.returncode != 0:
            raise SystemExit(f"[{self.name}] {label} failed (exit {proc.returncode}):\n{output[-3000:]}")

    def _named(self, folder: str, label: str, argv: list) -> Path:
        return self.work / folder / f"{label}-{self.key(shipped_by_content(argv))}"

    # -- data ----------------------------------------------------------------------------------

    def data(self, part: str, seed: int) -> Path:
        """A generated recordings folder: `full` (A-C demos), `play` (no_text), `hand` (no_action),
        or `test` (full demos on the held-out variant D). Parts and seeds get disjoint base seeds.
        At the shipped scale `full` is the shipped policy's data recipe and `goalgen` the 300
        demonstrations its goal generator's first run trains on: the shipped ones, for every seed."""
        s = self.scale
        if part == "goalgen" or (part == "full" and s.recipe):
            argv, out = self._recipe_data(part)
            self._step("data", f"data {part} (the shipped default's)", out, argv)
            return out
        opts = {
            "full": ["--episodes", str(s.full_episodes)],
            "play": ["--episodes", str(s.play_episodes), "--play"],
            "hand": ["--episodes", str(s.hand_episodes), "--embodiment", "hand"],
            "test": ["--episodes", str(s.test_episodes), "--variants", "D"],
        }[part]
        base = 1_000_000 * seed + 100_000 * ["full", "play", "hand", "test"].index(part)
        argv = ["data", "generate", *opts, "--seed", str(base), "--image-size", str(s.image_size)]
        out = self._named("data", f"{part}-s{seed}", argv)
        self._step("data", f"data {part} seed {seed}", out, argv)
        return out

    def rows(self, labels: list[str], seed: int) -> list[str]:
        """The rows of `labels` to build for `seed`, in their order: those --row names (all without
        it). The others count as not run yet, as --table-only counts a row it finds unfinished."""
        if self.only_rows is None:
            return labels
        if unknown := [k for k in self.only_rows if k not in labels]:
            raise SystemExit(f"[{self.name}] --row {unknown[0]!r} is not a row of this table: one of {labels}")
        for k in labels:
            if k not in self.only_rows:
                self.missing.setdefault(k, []).append(seed)
        return [k for k in labels if k in self.only_rows]

    def row(self, label: str, seed: int, build, *args):
        """build(*args); under --table-only None where one of its steps is not done yet, the row then
        being left out of the table and listed as not run yet (`complete` says which rows are), and
        the first such step printed: what a run of the row would start with."""
        try:
            return build(*args)
        except NotDone as e:
            self.missing.setdefault(label, []).append(seed)
            print(f"[{self.name}] {label}, seed {seed}: not run yet; its next step is {e.step!r}", flush=True)
            return None

    def complete(self, rows: dict[str, list]) -> dict[str, list]:
        """The rows with a result for every seed (those --table-only found all of)."""
        return {k: v for k, v in rows.items() if k not in self.missing}

    def partial(self, rows: dict[str, list]) -> dict[str, list]:
        """The rows that some seeds have run and others not yet, each named with the seeds it has:
        what a table built over several sessions holds so far beside its complete rows."""
        return {
            f"{k} (seed {', '.join(str(s) for s in self.seeds if s not in self.missing[k])})": v
            for k, v in rows.items()
            if k in self.missing and v
        }

    def _recipe_data(self, part: str) -> tuple[list[str], Path]:
        """The command and folder of the shipped default's `full` or `goalgen` data."""
        opts = ["--recipe", "policy"] if part == "full" else ["--episodes", "300"]
        argv = ["data", "generate", *opts, "--seed", str(RECIPE_SEED), "--image-size", str(self.scale.image_size)]
        return argv, self._named("data", f"{part}-shipped", argv)

    def _is_recipe_data(self, data: Path) -> bool:
        return self.scale.recipe and data == self._recipe_data("full")[1]

    def compose(self, label: str, sources: list[Path], fraction: float = 1.0) -> Path:
        """A folder of hard links to the episodes of `sources` (for `fraction` < 1 only the first
        share of each task's full episodes, the selection `--fraction` makes), so that one training
        run sees several generated parts without generating them again."""
        from grmg.datasets.selection import Selection, select_episodes

        hashed = [*map(str, sources), str(fraction)]
        out = self._named("data", label, hashed)

        def make() -> None:
            for src in sources:
                for path, _ in select_episodes(src, Selection(fraction=fraction)).episodes:
                    os.link(path, out / path.name)

        share = f" ({fraction:.0%} of each task's demos)" if fraction < 1 else ""
        self._step("data", f"data {label}: links to {', '.join(map(_short, sources))}{share}", out, hashed, make)
        return out

    def relabelled(self, src: Path, instructions: dict[str, str]) -> Path:
        """A copy of `src` whose full episodes carry `instructions[task]` (unseen phrasings)."""
        from grmg.episodes.folder import list_episodes
        from grmg.episodes.relabel import relabel

        hashed = [str(src), sorted(instructions.items())]
        out = self._named("data", f"{_short(src)}-unseen", hashed)

        def make() -> None:
            for path in src.glob("*.mcap"):
                os.link(path, out / path.name)  # relabel writes a new file and renames it over the link
            for entry in list_episodes(out):
                relabel(out, entry.id, instructions[entry.meta.task])

        self._step("data", f"data {_short(src)} with unseen phrasings (relabelled links)", out, hashed, make)
        return out

    def sizes(self, folder: Path) -> dict:
        """Episodes and frames per annotation, for the report (as its marker recorded them where the
        folder here is not the one it records: not in the work folder, or a remake not finished yet)."""
        from grmg.episodes.folder import list_episodes

        if (done := _record(folder)) is not None:
            return done["sizes"]
        out: dict[str, dict[str, int]] = {}
        for e in list_episodes(folder):
            row = out.setdefault(e.meta.annotation, {"episodes": 0, "frames": 0})
            row["episodes"] += 1
            row["frames"] += e.frames
        return out

    def sizes_made(self, parts: dict[str, Callable[[], Path]]) -> dict[str, dict]:
        """`sizes` of each data part (`parts`: name -> the call that makes or finds it), called after a
        seed's rows so that a run of some rows makes only the data those rows train on; under
        --table-only a part not made yet is left out, as its rows are."""
        out = {}
        for name, part in parts.items():
            with contextlib.suppress(NotDone):
                out[name] = self.sizes(part())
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

    def _shipped(self, what: str, seed: int, data: Path, **variant: object) -> str | None:
        """SHIPPED where the shipped default is this run (the shipped scale's seed 0, plain GR-MG on
        the recipe's data: the commands that trained it), recorded as a step; None elsewhere."""
        plain = {"progress": True, "stage": "finetune", "init": None, "fraction": 1.0, "text": True, "goal_image": True}
        if not (seed == 0 and self._is_recipe_data(data) and all(plain[k] == v for k, v in variant.items())):
            return None
        label = f"{what} seed 0: the shipped default (grmg/pretrained/default; its model card gives the commands)"
        if all(st["label"] != label for st in self.steps):  # once, however many rows use it
            self.steps.append({"kind": "shipped", "label": label, "command": [SHIPPED], "wall_s": 0.0, "reused": True})
        return SHIPPED

    def _train(self, label: str, name: str, argv: list[str]) -> Path:
        out = self._named("runs", name, argv)
        self._step("train", label, out, argv)
        return out

    def goalgen(self, data: Path, seed: int, progress: bool = True) -> Path | str:
        """A goal generator trained on `data`; at the shipped scale the shipped default's three runs:
        the preset on the 300 `goalgen` demonstrations (on `data` itself where `data` is not the
        recipe's, so a smaller or mixed set stays the only data), then two of GOALGEN_RECIPE on `data`."""
        what = f"{'with' if progress else 'w/o'} progress, on {data.name.rsplit('-', 1)[0]}"
        if shipped := self._shipped(f"goal generator ({what})", seed, data, progress=progress):
            return shipped
        tag = "progress" if progress else "noprogress"
        flags = [*self._train_flags(self.scale.goalgen_steps, seed), *([] if progress else ["--no-progress"])]
        first = self.data("goalgen", seed) if self._is_recipe_data(data) else data
        argv = ["train", "goalgen", "--data", str(first), *flags]
        run = self._train(f"goal generator ({what}) seed {seed}", f"goalgen-{tag}-s{seed}", argv)
        for i, lr in enumerate(GOALGEN_LRS if self.scale.recipe else (), start=2):
            argv = ["train", "goalgen", "--data", str(data), *flags, *GOALGEN_RECIPE, "--lr", lr, "--init", str(run)]
            run = self._train(f"goal generator ({what}), run {i} of 3, seed {seed}", f"goalgen-{tag}-{i}-s{seed}", argv)
        return run

    def policy(
        self,
        data: Path,
        seed: int,
        stage: str = "finetune",
        init: Path | None = None,
        fraction: float = 1.0,
        text: bool = True,
        goal_image: bool = True,
    ) -> Path | str:
        """A policy trained on `data`; at the shipped scale with the shipped default's keypose input,
        then (but for a pretraining stage) its locator stage on it."""
        what = [
            stage,
            *([f"{fraction:.0%} of demos"] if fraction < 1 else []),
            *(["from pretrained"] if init else []),
            *([] if text else ["no text"]),
            *([] if goal_image else ["no goal image"]),
        ]
        variant = {"stage": stage, "init": init, "fraction": fraction, "text": text, "goal_image": goal_image}
        if shipped := self._shipped(f"policy ({', '.join(what)})", seed, data, **variant):
            return shipped

        def argv(stage: str, init: Path | None, *recipe: str) -> list[str]:
            return [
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
                *recipe,
            ]

        recipe = POLICY_RECIPE if self.scale.recipe else []
        run = self._train(
            f"policy ({', '.join(what)}) seed {seed}", f"policy-{stage}-s{seed}", argv(stage, init, *recipe)
        )
        if self.scale.recipe and stage != "pretrain":
            label = f"policy ({', '.join(what)}), its locator stage, seed {seed}"
            run = self._train(label, f"policy-locator-s{seed}", argv("locator", run, *recipe, *LOCATOR_RECIPE))
        return run

    # -- evaluation ----------------------------------------------------------------------------

    def chains(
        self,
        agent: str,
        seed: int,
        policy: Path | str | None = None,
        goalgen: Path | str | None = None,
        instructions: Path | None = None,
        name: str = "",
    ) -> dict:
        """A chain evaluation on D (`name`: the agent's row, for the step table). Every agent of one
        seed runs the same chains (same chain seeds)."""
        mode = ["--chains", str(self.scale.chains), "--seed", str(self.chain_seed(seed))]
        return self._eval("chains", mode, agent, seed, policy, goalgen, instructions, name)

    @staticmethod
    def chain_seed(seed: int) -> int:
        return 900_000 + 1_000_000 * seed

    @staticmethod
    def reset_seed(seed: int) -> int:
        return 800_000 + 1_000_000 * seed

    def tasks(
        self, agent: str, seed: int, policy: Path | str | None = None, goalgen: Path | str | None = None, name: str = ""
    ) -> dict:
        """Single tasks on D, `Scale.resets` per task: every agent of one seed on the same resets."""
        mode = ["--mode", "tasks", "--resets", str(self.scale.resets), "--seed", str(self.reset_seed(seed))]
        return self._eval("tasks", mode, agent, seed, policy, goalgen, None, name)

    def act_plan(self, seed: int) -> dict:
        """The evaluations of `seed` that the ACT row runs: the single tasks and chains on D that
        `tasks` and `chains` give every other agent of the seed (lerobot_act.py's --plan)."""
        s = self.scale
        return {
            "variants": ["D"],
            "seed": self.reset_seed(seed),
            "resets": s.resets,
            "tasks": None,
            "max_steps": MAX_STEPS,
            "chains": s.chains,
            "chain_seed": self.chain_seed(seed),
            "render_size": s.image_size,
        }

    def act(self, data: Path, seed: int) -> dict[str, dict]:
        """LeRobot's ACT trained by `lerobot-train` on the full episodes of `data` for
        `Scale.act_minutes` of wall clock, then run on `act_plan(seed)`: its chain and task reports."""
        s = self.scale
        budget = ["--budget-min", f"{s.act_minutes:g}", "--default-train-min", f"{s.act_minutes:g}"]
        argv = [ACT_SCRIPT, "--data", str(data), *budget, "--seed", str(seed), *ACT_FLAGS]
        argv += ["--plan", json.dumps(self.act_plan(seed)), "--workers", str(self.workers)]
        argv += ["--work", str(self._named("runs", f"act-s{seed}", argv))]  # its export and training
        out = self._named("evals", f"act-s{seed}", argv).with_suffix(".json")
        label = f"LeRobot ACT: {s.act_minutes:g} min of lerobot-train, then tasks and chains, seed {seed}"
        runs = self._step("eval", label, out, argv)["report"]["act"]
        return {"chains": runs["chains_D"], "tasks": runs["tasks_D"]}

    def _eval(
        self,
        kind: str,
        mode: list[str],
        agent: str,
        seed: int,
        policy: Path | str | None,
        goalgen: Path | str | None,
        instructions: Path | None,
        name: str,
    ) -> dict:
        """`grmg eval` of `agent` on D with the `mode` flags; the report without its per-chain or
        per-attempt records."""
        s = self.scale
        argv = ["eval", "--agent", agent, "--variant", "D", *mode, "--workers", str(self.workers), "--quiet"]
        if agent == "grmg":
            argv += ["--policy", str(policy), "--image-size", str(s.image_size), "--device", s.device]
            argv += ["--goalgen", str(goalgen)] if goalgen else []
        argv += ["--instructions", str(instructions)] if instructions else []
        out = self._named("evals", f"{kind}-{agent}-s{seed}", argv).with_suffix(".json")
        unseen = ", unseen instructions" if instructions else ""
        return self._step("eval", f"{kind}: {name or agent}{unseen}, seed {seed}", out, argv)["report"]

    @staticmethod
    def _report(out: Path) -> dict:
        """An evaluation's report without its per-chain or per-attempt records (what tables and markers
        keep); a single-task report keeps its attempts' outcomes in their compact form instead, by which a
        table compares two rows attempt by attempt (`tables.versus_first`)."""
        full = json.loads(out.read_text())
        report = {k: v for k, v in full.items() if k not in ("results", "attempts")}
        return {**report, "outcomes": outcomes(full)} if "attempts" in full else report

    def bounds(self, seed: int) -> dict[str, dict]:
        """The scripted expert (ceiling) and the random agent (floor) on the chains every agent of
        `seed` runs; neither reads the instruction, so they also bound the unseen-instructions runs."""
        return {CEILING: self.chains("expert", seed, name=CEILING), FLOOR: self.chains("random", seed, name=FLOOR)}

    def goal_images(self, goalgen: Path | str, data: Path, split: str, seed: int, name: str = "") -> dict:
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
        label = f"goal images: {name or _short(goalgen)} on {_short(data)} ({split}), seed {seed}"
        return self._step("eval", label, out, argv)["report"]

    def copy_current(self, goalgen: Path | str, data: Path, split: str, seed: int) -> dict:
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
            "omp_num_threads": self.thread_counts(),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores (shared)",
            "python": platform.python_version(),
        }

    def reading(
        self,
        rows: dict[str, list[dict]],
        expected: list[str],
        whose: str = "the paper's order",
        tasks: dict[str, list[dict]] | None = None,
        limits: bool = True,
    ) -> str:
        """The paragraph under a chain table at this experiment's scale, seeds and chain count; none
        under --only, which writes no table and whose --row may leave out the bounds it is read against."""
        if self.only is not None:
            return ""
        if not expected:
            return "No learnt agent has run on every seed yet: there is nothing to compare.\n"
        n = self.scale.chains
        return chain_reading(rows, expected, n, len(self.seeds), self.scale_name, whose, tasks, limits)

    def write_chains(
        self,
        title: str,
        rows: dict[str, list[dict]],
        paper: dict[str, float],
        data: dict,
        note: str = "",
        tasks: dict[str, list[dict]] | None = None,
        partial: tuple[dict[str, list[dict]], dict[str, list[dict]] | None] = ({}, None),
    ) -> None:
        """A chain experiment's report: the table with the paper's numbers (and `tasks`, the single
        tasks on D, where the scale runs them), its reading, the settings; then `partial`'s chains and
        tasks (`Lab.partial`), the rows not on every seed yet, in a table of their own that no reading
        compares."""
        reading = self.reading(rows, list(paper), tasks=tasks)
        chains, partial_tasks = partial
        later = (
            [
                chain_table(chains, {}, where=f"on D, {LATER}", tasks=partial_tasks),
                NOT_COMPARED,
            ]
            if chains
            else []
        )
        self.write(
            title,
            [chain_table(rows, paper, tasks=tasks), "## Reading\n", reading, *([note] if note else []), *later],
            {
                **data,
                "paper_avg_len": paper,
                "results": rows,
                **({"tasks": tasks} if tasks is not None else {}),
                **({"partial_results": chains, "partial_tasks": partial_tasks} if chains else {}),
            },
        )

    def budget(self) -> str:
        """What each model's training is, for the settings line."""
        s = self.scale
        if s.recipe:
            return (
                "every model trained as the shipped default is (benchmarks/release/train_default.sh): the goal "
                f"generator in three runs (its preset, then {GOALGEN_RECIPE[1]} steps at lr {GOALGEN_LRS[0]}, then "
                f"at {GOALGEN_LRS[1]}), the policy's trunk at its preset, then its locator stage"
            )
        return f"goal generator {s.goalgen_steps or 'preset'} steps, each policy run {s.policy_steps or 'preset'} steps"

    def thread_counts(self) -> list[int]:
        """The torch thread counts the steps ran with, in order (1 where no step is there yet)."""
        return sorted({threads(st) for st in self.steps} or {1})

    def threads_line(self) -> str:
        """How many torch threads the steps ran with, for the settings line."""
        cores = f"on {os.cpu_count()} shared cores, other jobs beside it."
        more = [n for n in self.thread_counts() if n != 1]
        if not more:
            return f"One torch thread per process (OMP_NUM_THREADS=1) {cores}"
        return (
            f"One torch thread per process {cores} Some training steps ran with {' or '.join(map(str, more))} "
            "(their wall time in the steps table says so): a thread count changes their speed and float "
            "rounding, not their recipe."
        )

    def write(self, title: str, sections: list[str], data: dict) -> None:
        """Print and save results/experiments/<name>.md and .json with the settings, every step's
        command and wall time, and the total wall time of this invocation (nothing under --only)."""
        if self.only is not None:
            print(f"[{self.name}] seed {self.only}: every step done; without --only the table is written")
            return
        wall = time.perf_counter() - self.started
        fresh = sum(st["wall_s"] for st in self.steps if not st["reused"])
        recorded = sum(st["wall_s"] for st in self.steps)
        s = self.scale
        md = [
            f"# {title}\n",
            *sections,
            "## Settings\n",
            f"Scale `{self.scale_name}`: {s.model} models, {s.image_size} px cameras, seeds {self.seeds}, "
            f"{s.chains} chains of 5 on D per agent and seed"
            + (f", {s.resets} resets per task of single tasks on D" if s.resets else "")
            + f", {self.budget()}, {s.goal_samples} goal images per score. {self.threads_line()}\n",
            *data_lines(data.get("data", {})),
            *(
                [
                    "Not run yet (their steps are not all in the work folder): "
                    + "; ".join(f"{k} (seed {', '.join(map(str, v))})" for k, v in self.missing.items())
                    + ".\n"
                ]
                if self.missing
                else []
            ),
            f"Wall time: {recorded / 60:.1f} min of steps in all (this invocation {wall / 60:.1f} min, "
            f"{fresh / 60:.1f} min of it new; the rest reused from the work folder: an earlier run or another "
            "experiment's identical step, its time as first measured).\n",
            markdown_table(
                "Steps",
                ["step", "wall s", "reused", "training loss (first -> last logged)"],
                [
                    [
                        st["label"],
                        wall_cell(st),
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
        if self.missing:
            payload["not_run_yet"] = self.missing
        # every path lies in the work folder: recorded from its name, not from this machine's layout
        (RESULTS / f"{self.name}.json").write_text(json.dumps(portable(payload, self.work), indent=1))
