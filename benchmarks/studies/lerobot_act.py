"""LeRobot's ACT as a peer on our benchmark: trained by LeRobot's own ``lerobot-train`` on our exported
demonstrations, evaluated in our harness next to GR-MG, blind replay, random and the expert.

    python benchmarks/studies/lerobot_act.py --data RECORDINGS --budget-min MIN [--default-train-min MIN]
        [--image-size 64] [--batch-size 8] [--threads 1] [--chunk 20] [--n-action-steps 10]
        [--lerobot-arg=--policy.dim_model=256 ...] [--workers 1] [--work DIR] [--out STEM]
        [--baseline benchmarks/results/agent_tasks.json] [--resets R --chains C --eval-tasks A,B] [--plan JSON]

1. Export: ``grmg data export --format lerobot --image-size 64`` of the ``full`` episodes of
   RECORDINGS on ``--variants`` (default A,B,C): give it the shipped policy's training data
   (grmg/pretrained/default/eval.json's ``data_command``), so both learn from the same demonstrations.
   64 px is what the shipped policy's cameras see, and a quarter of the pixels a from-scratch
   encoder must learn from at the recorded 128 px.
2. Training: ``lerobot-train --policy.type=act`` in the side environment of
   benchmarks/studies/lerobot_check.py (built there), on the CPU with ``--threads`` torch threads,
   **from scratch**: ``--policy.pretrained_backbone_weights=null`` (no downloaded ResNet weights)
   and the export's own image statistics. It runs until ``--steps`` or the wall-clock
   ``--budget-min``, whichever comes first: set ``--budget-min`` to the shipped policy's training
   wall-clock on this machine (and give that number as ``--default-train-min`` for the table), so
   both get the same budget. Stopped at the budget, the newest complete checkpoint counts
   (``--save-every`` steps apart; older ones are deleted as newer ones complete).
3. Evaluation in our harness through ``lerobot_agent.LeRobotAgentFactory`` (its docstring says why
   frames are rendered at the recordings' size and resized as the export resized them): single
   tasks (``grmg.evaluation.tasks.evaluate_tasks``, what ``grmg eval --mode tasks`` runs) on every
   variant of the baseline and chains on D (``grmg.evaluation.chains.evaluate``), with the seeds,
   resets per task, tasks, chains and step limit read from the baseline file's GR-MG rows, so the
   ACT row faces exactly the resets and chains the other rows faced. ``--resets``, ``--chains`` and
   ``--eval-tasks`` override them for a smoke run, and the table then says the ACT row is not
   comparable. ``--workers N`` runs N processes, each with its own policy server (the factory starts
   one per process); the result is the same as with 1. ACT has no language input: it gets the
   instruction (LeRobot's processors want a task) but must tell tasks apart from images and state.
   ``--plan JSON`` names the evaluations instead of a baseline file (the keys ``plan_from`` gives):
   the paper tables' ACT row (benchmarks/studies/experiments/ablations.py) runs ACT on its seed's
   own resets and chains that way, and compares it there; OUT then holds ACT's row alone.
4. The table (lerobot_act_table.py): GR-MG with generated goals, blind replay, random and the expert
   read from ``--baseline`` (benchmarks/results/agent_tasks.json: seeds from 0, 10 resets per task,
   20 chains on D), ACT from its own evaluation, the data, both budgets and a generated sentence
   saying which wins. Written to OUT.md / OUT.json (default: print only).

The work folder (``--work``, default a new temporary one) makes a run resumable: a rerun with the
same ``--work`` reuses the export (work/export.json), the finished training (work/train.json and its
checkpoint; an unfinished one is started again, since the budget is one uninterrupted run) and every
evaluation report already written (work/eval/*.json); each is refused if made with other settings.

Smoke path (numbers mean nothing): ``--budget-min 3 --steps 3 --save-every 3 --log-every 1 --resets 1
--eval-tasks open_drawer,turn_on_light --chains 1 --lerobot-arg=--policy.dim_model=256
--lerobot-arg=--policy.dim_feedforward=1024`` on 20 demonstrations (``grmg data generate --episodes 20
--seed 3``) ran the whole pipeline in 4.8 min under ``nice -n 19`` beside a two-process training
(lerobot-train's start alone 1.5 min). CPU cost on one thread, which a free core turns into time: a
training step of that 18.7 M-parameter ACT at 64 px, batch 8, 0.74 CPU-s; a control step through
the adapter 23 ms (16.6 ms simulation, rendering and resizing, 6.8 ms the policy server), so ~40
steps/s with one worker.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

from agent_tasks import summary
from lerobot_act_table import ROWS, budget_table, main_table, per_task_table, verdict
from lerobot_agent import LeRobotAgentFactory, side_env
from lerobot_check import DEFAULT_VENV, ensure_venv
from report import CHECKOUT, RESULTS, add_out_option, save, shown

from grmg.evaluation.chains import evaluate
from grmg.evaluation.tasks import evaluate_tasks
from grmg.interop.lerobot import ExportConfig, export_lerobot
from grmg.sim.env import EnvConfig
from grmg.sim.tasks import TASKS

REPO_ID = "grmg/export"  # LeRobot wants a repo id; with --dataset.root nothing is downloaded
LEROBOT = "0.4.4"
DEFAULT_CARD = CHECKOUT / "grmg" / "pretrained" / "default"
BASELINE_ROWS = ("grmg", "replay", "random", "expert")
PLAN_KEYS = ("variants", "seed", "resets", "tasks", "max_steps", "chains", "chain_seed", "render_size")


def parameters(weights: Path) -> int:
    """Numbers in a safetensors file, read from its header alone."""
    with weights.open("rb") as f:
        header = json.loads(f.read(int.from_bytes(f.read(8), "little")))
    return sum(math.prod(v["shape"]) for k, v in header.items() if k != "__metadata__")


def write_json(path: Path, data: dict) -> None:
    """Whole or not at all: a killed run never leaves a half-written summary that a rerun would trust."""
    tmp = path.with_suffix(".partial")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)


# --- 1. export ---------------------------------------------------------------------------------------


def export(args: argparse.Namespace, work: Path) -> dict:
    """The export at work/dataset, made now or by an earlier run with the same settings (a source
    folder that has gained or lost episodes since is not the same: its count is one of them)."""
    dataset, summary = work / "dataset", work / "export.json"
    selection = {
        "source": shown(args.data.resolve()),
        "source_episodes": sum(1 for _ in args.data.glob("*.mcap")),
        "annotations": ["full"],
        "tasks": args.tasks.split(",") if args.tasks else None,
        "variants": args.variants.split(","),
        "image_size": args.image_size,
    }
    if summary.exists() and (dataset / "meta" / "info.json").is_file():
        done = json.loads(summary.read_text())
        if done["selection"] != selection:
            raise SystemExit(f"lerobot_act: {summary} is an export of {done['selection']}, not {selection}; "
                             "give another --work")  # fmt: skip
        print(f"export: reusing {dataset} ({done['episodes']} episodes)", file=sys.stderr)
        return done
    config = ExportConfig(
        args.data,
        dataset,
        annotations=("full",),
        tasks=tuple(selection["tasks"]) if selection["tasks"] else None,
        variants=tuple(selection["variants"]),
        image_size=args.image_size,
        overwrite=True,  # a dataset without export.json is one whose run stopped before recording it
    )
    report = export_lerobot(config, progress=True)
    done = {
        "selection": selection,
        "episodes": report.episodes,
        "frames": report.frames,
        "tasks": report.tasks,
        "left_out": dict(report.left_out),
        "source_size": report.source_sizes["static"][0],
        "image_size": report.image_sizes["static"][0],
        "wall_s": report.wall_s,
    }
    write_json(summary, done)
    print(f"export: {report.episodes} episodes, {report.frames} frames to {dataset}", file=sys.stderr)
    return done


def export_image_size(dataset: Path) -> int:
    """The camera size the policy was trained on, as the dataset's ``meta/info.json`` records it."""
    features = json.loads((dataset / "meta" / "info.json").read_text())["features"]
    shapes = {tuple(features[f"observation.images.{cam}"]["shape"]) for cam in ("static", "wrist")}
    if len(shapes) != 1 or (shape := shapes.pop())[0] != shape[1]:
        raise SystemExit(f"lerobot_act: {dataset}/meta/info.json: cameras {shapes} are not one square size")
    return shape[0]


# --- 2. training -------------------------------------------------------------------------------------


def train_command(args: argparse.Namespace, dataset: Path, out: Path) -> list[str]:
    return [
        str(args.venv / "bin" / "lerobot-train"),
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={dataset}",
        "--dataset.use_imagenet_stats=false",
        "--policy.type=act",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.pretrained_backbone_weights=null",
        f"--policy.chunk_size={args.chunk}",
        f"--policy.n_action_steps={args.n_action_steps}",
        f"--output_dir={out}",
        f"--steps={args.steps}",
        f"--batch_size={args.batch_size}",
        f"--save_freq={args.save_every}",
        f"--log_freq={args.log_every}",
        "--eval_freq=0",
        "--num_workers=0",
        "--wandb.enable=false",
        f"--seed={args.seed}",
        *args.lerobot_arg,
    ]


def newest_checkpoint(out: Path) -> Path | None:
    """lerobot-train's ``checkpoints/last``: it points at a checkpoint only once that one is saved."""
    last = out / "checkpoints" / "last"
    return last.resolve() if last.exists() else None


def prune(out: Path) -> Path | None:
    """Delete the checkpoints older than the newest complete one (each holds the optimizer state,
    hundreds of MB for the default ACT); a newer one being written is left alone."""
    newest = newest_checkpoint(out)
    if newest is not None:
        for path in (out / "checkpoints").glob("[0-9]*"):
            if int(path.name) < int(newest.name):
                shutil.rmtree(path)
    return newest


def last_metrics(log: Path) -> dict[str, str]:
    """The last training line lerobot-train logged (``step:2K smpl:16K ... loss:0.512 ... updt_s:0.9
    data_s:0.05``) as {name: value}."""
    lines = [line for line in log.read_text(errors="replace").splitlines() if " loss:" in line and "step:" in line]
    return dict(re.findall(r"(\w+):(\S+)", lines[-1][lines[-1].index("step:") :])) if lines else {}


def portable_arg(arg: str, work: Path) -> str:
    """A command-line word as a result records it: the work folder as WORK, other paths ``shown``."""
    key, eq, value = arg.partition("=") if arg.startswith("--") else ("", "", arg)
    if value.startswith(str(work)):
        value = "WORK" + value[len(str(work)) :]
    elif value.startswith("/"):
        value = shown(value)
    return key + eq + value


def train(args: argparse.Namespace, dataset: Path, work: Path) -> dict:
    """``lerobot-train`` until ``--steps`` or the budget, or the summary of an earlier finished run."""
    out, summary, log = work / "train", work / "train.json", work / "train.log"
    cmd = train_command(args, dataset, out)
    wanted = {"command": [portable_arg(c, work) for c in cmd], "budget_min": args.budget_min, "threads": args.threads}
    if summary.exists():
        done = json.loads(summary.read_text())
        if (work / done["checkpoint"]).is_dir():
            if {k: done.get(k) for k in wanted} != wanted:
                was = f"{' '.join(done['command'])}, {done['budget_min']:g} min, {done['threads']} thread(s)"
                raise SystemExit(f"lerobot_act: {summary} is a training with other settings ({was}); give another "
                                 "--work, or delete it to train again")  # fmt: skip
            print(f"train: reusing {work / done['checkpoint']} (step {done['checkpoint_step']})", file=sys.stderr)
            return done
    if out.exists():
        print(f"train: {out} has no finished training (no {summary.name}); starting it again", file=sys.stderr)
        shutil.rmtree(out)
    env = side_env(args.threads) | {"HF_LEROBOT_HOME": str(work / "lerobot-home")}
    started, started_clock = time.monotonic(), time.time()
    deadline = started + args.budget_min * 60
    with log.open("w") as sink:  # its own process group: stopped whole, data loader included
        process = subprocess.Popen(cmd, env=env, stdout=sink, stderr=subprocess.STDOUT, start_new_session=True)
    seen = None
    try:
        while process.poll() is None and time.monotonic() < deadline:
            time.sleep(min(10.0, max(0.1, deadline - time.monotonic())))
            newest = prune(out)
            if newest is not None and newest != seen:
                seen = newest
                print(f"train: step {int(newest.name)} saved at {(time.monotonic() - started) / 60:.1f} min",
                      file=sys.stderr)  # fmt: skip
        stopped = process.poll() is None
    finally:  # the budget, or this script interrupted: never leave a training behind
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
            try:
                process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    wall = time.monotonic() - started
    newest = prune(out)
    tail = "\n".join(log.read_text(errors="replace").splitlines()[-5:])
    if newest is None:
        why = f"the {args.budget_min:g} min budget ended first (raise it, or lower --save-every)" if stopped else tail
        raise SystemExit(f"lerobot_act: lerobot-train left no checkpoint (exit {process.returncode}); {log}: {why}")
    if not stopped and process.returncode != 0:
        raise SystemExit(f"lerobot_act: lerobot-train failed (exit {process.returncode}); {log}:\n{tail}")
    metrics = last_metrics(log)
    seconds = [metrics.get(k) for k in ("updt_s", "data_s")]
    weights = newest / "pretrained_model" / "model.safetensors"
    done = wanted | {
        "wall_s": wall,
        "stopped_at_budget": stopped,
        "checkpoint_step": int(newest.name),
        "checkpoint_at_s": (newest / "training_state" / "training_step.json").stat().st_mtime - started_clock,
        "checkpoint": str((newest / "pretrained_model").relative_to(work)),
        "parameters": parameters(weights),
        "weights_sha256": hashlib.sha256(weights.read_bytes()).hexdigest(),  # which weights an evaluation ran
        "last_log": metrics,
        "seconds_per_step": sum(float(s) for s in seconds) if all(seconds) else None,
        "batch_size": args.batch_size,
        "image_size": args.image_size,
    }
    write_json(summary, done)
    return done


# --- 3. evaluation -----------------------------------------------------------------------------------


def plan_from(baseline: dict, args: argparse.Namespace) -> dict:
    """What the baseline's GR-MG rows ran (seed, resets, tasks, chains, step limit, render size),
    with the smoke overrides; ``comparable`` says whether the ACT row runs exactly that."""
    grmg = baseline["grmg"]
    variants = [key.split("_", 1)[1] for key in grmg if key.startswith("tasks_")]
    first = grmg[f"tasks_{variants[0]}"]
    chains = grmg.get("chains_D")
    base = {
        "variants": variants,
        "seed": first["settings"]["seed"],
        "resets": first["resets"],
        "tasks": first["settings"]["tasks"],
        "max_steps": first["settings"]["max_steps"],
        "chains": chains["chains"] if chains else 0,
        "chain_seed": chains["settings"]["seed"] if chains else 0,
        "render_size": first["settings"]["image_size"],
    }
    plan = dict(base)
    if args.resets is not None:
        plan["resets"] = args.resets
    if args.chains is not None:
        plan["chains"] = args.chains
    if args.eval_tasks:
        plan["tasks"] = args.eval_tasks.split(",")
    plan["comparable"] = plan == base
    return plan


def plan_given(text: str) -> dict:
    """``--plan``'s JSON: the evaluations a caller (the paper tables' ACT row) wants, in the keys
    ``plan_from`` gives; ``tasks`` null for every task."""
    try:
        plan = json.loads(text)
    except json.JSONDecodeError as e:
        raise SystemExit(f"lerobot_act: --plan is not JSON ({e})") from None
    missing = [k for k in PLAN_KEYS if k not in plan]
    if missing:
        raise SystemExit(f"lerobot_act: --plan lacks {missing} (it needs {list(PLAN_KEYS)})")
    return {**plan, "tasks": plan["tasks"] or list(TASKS), "comparable": True}


def steps_per_second(report: dict) -> float:
    """Control steps the agent took per second of the evaluation's wall time."""
    if "attempts" in report:
        steps = sum(a["steps"] for a in report["attempts"])
    else:
        steps = sum(s["steps"] for r in report["results"] for s in r["subtasks"])
    return steps / report["wall_s"]


def evaluation(work: Path, name: str, wanted: dict, run) -> dict:
    """The report at work/eval/NAME.json, made by ``run()`` unless an earlier run left it with the
    same ``wanted`` settings."""
    path = work / "eval" / f"{name}.json"
    if path.exists():
        report = json.loads(path.read_text())
        if report["wanted"] != wanted:
            raise SystemExit(f"lerobot_act: {path} was run with {report['wanted']}, not {wanted}; delete it to rerun")
        print(f"eval: reusing {path}", file=sys.stderr)
        return report
    report = run().to_json() | {"wanted": wanted}
    report["control_steps_per_s"] = steps_per_second(report)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, report)
    return report


def evaluate_act(factory: LeRobotAgentFactory, plan: dict, work: Path, workers: int, weights: str) -> dict:
    """ACT's single tasks on every plan variant and chains on D, each reused when already there."""
    runs = {}
    common = {"seed": plan["seed"], "max_steps": plan["max_steps"], "workers": workers}
    for v in plan["variants"]:
        config = EnvConfig(variant=v, image_size=plan["render_size"], render=True)
        wanted = {"weights_sha256": weights, "variant": v, "resets": plan["resets"], "tasks": plan["tasks"],
                  "seed": plan["seed"], "max_steps": plan["max_steps"], "render_size": plan["render_size"]}  # fmt: skip
        runs[f"tasks_{v}"] = evaluation(work, f"tasks_{v}", wanted, lambda v=v, config=config: evaluate_tasks(
            factory, variant=v, resets=plan["resets"], tasks=plan["tasks"], env_config=config, **common))  # fmt: skip
    if plan["chains"]:
        config = EnvConfig(variant="D", image_size=plan["render_size"], render=True)
        common["seed"] = plan["chain_seed"]
        wanted = {"weights_sha256": weights, "variant": "D", "chains": plan["chains"], "seed": plan["chain_seed"],
                  "max_steps": plan["max_steps"], "render_size": plan["render_size"]}  # fmt: skip
        runs["chains_D"] = evaluation(
            work, "chains_D", wanted, lambda: evaluate(factory, "D", plan["chains"], env_config=config, **common)
        )
    return runs


# --- 4. the table ------------------------------------------------------------------------------------


def default_budget(card: Path, train_min: float | None) -> dict:
    """The shipped GR-MG policy's training, from its model card's eval.json and weight files."""
    info = json.loads((card / "eval.json").read_text())
    policy = info["training"]["policy"]
    model = policy["model"]
    return {
        "train_min": train_min,
        "steps": policy["train"]["steps"],
        "batch_size": policy["train"]["batch_size"],
        "threads": "1 (OMP_NUM_THREADS=1)" if "OMP_NUM_THREADS=1" in info["commands"]["policy"] else "-",
        "command": info["commands"]["policy"],
        "data_command": info["data_command"],
        "backbone": model.get("backbone") or "none",
        "cameras": f"static {model.get('static_size')} px + wrist {model.get('wrist_size')} px",
        "policy_parameters": parameters(card / "policy" / "model.safetensors"),
        "goalgen_parameters": parameters(card / "goalgen" / "model.safetensors"),
    }


def headline(rows: dict, plan: dict) -> str:
    """The sentence saying who wins, or why there is none."""
    if "grmg" not in rows:
        return "ACT alone, on the evaluations `--plan` asked for; the table that asked compares it with the others."
    if plan["comparable"]:
        return verdict(rows["grmg"], rows["act"])
    return (
        f"**No verdict: ACT ran {plan['resets']} reset(s) per task on {len(plan['tasks'])} task(s) and "
        f"{plan['chains']} chain(s), not what the other rows ran (a smoke run); its row is not comparable.**"
    )


def markdown(rows: dict, plan: dict, exported: dict, trained: dict, ours: dict, args: argparse.Namespace) -> str:
    title = "# LeRobot's ACT vs GR-MG on our benchmark (lerobot-train, from scratch, CPU)"
    same = " (the same seeds and counts)" if plan["comparable"] else ""
    others = (
        f"{', '.join(ROWS[k] for k in BASELINE_ROWS)} are read from `{shown(args.baseline.resolve())}`{same}; "
        if "grmg" in rows
        else ""
    )
    lines = [title, "", headline(rows, plan), ""]
    lines += main_table(rows, plan["variants"])
    lines += [
        "",
        f"Single tasks: {plan['resets']} resets per task from seed {plan['seed']} on each of {len(plan['tasks'])} "
        f"tasks ({len(plan['tasks']) * plan['resets']} attempts a variant; the mean of the per-task rates); chains: "
        f"{plan['chains']} chains of 5 on D from seed {plan['chain_seed']}; {plan['max_steps']} control steps a task; "
        f"frames rendered at {plan['render_size']} px. {others}ACT's row is its own evaluation in the same harness "
        f"(`grmg.evaluation.tasks.evaluate_tasks`, `grmg.evaluation.chains.evaluate`), its frames resized to "
        f"{exported['image_size']} px as the export resized its demonstrations.",
        "",
        "## Data",
        "",
        f"- ACT: {exported['episodes']} demonstrations, {exported['frames']} frames, {exported['tasks']} task strings: "
        f"the `full` episodes of variants {','.join(exported['selection']['variants'])} of "
        f"`{exported['selection']['source']}`, exported with `grmg data export --format lerobot --image-size "
        f"{exported['image_size']}` (recorded at {exported['source_size']} px).",
        f"- GR-MG's default policy: `{ours['data_command']}`.",
        "",
        "## Budget",
        "",
        *budget_table(trained, ours),
        "",
        f"ACT's command: `{' '.join(trained['command'])}`. GR-MG's: `{ours['command']}`. ACT's budget is "
        f"`--budget-min {trained['budget_min']:g}`, meant to be the shipped policy's training wall-clock on the "
        "same machine.",
    ]
    if exported["source_size"] != plan["render_size"]:
        recorded, rendered = exported["source_size"], plan["render_size"]
        lines += ["", f"**The demonstrations were recorded at {recorded} px but the harness renders {rendered} px: "
                  "ACT sees frames resized from another size than its training frames.**"]  # fmt: skip
    tasks = per_task_table(rows["grmg"], rows["act"], plan["variants"]) if "grmg" in rows else []
    if tasks:
        lines += ["", "## Per task (successes / attempts)", "", *tasks]
    speeds = [f"{key} {r['control_steps_per_s']:.1f}" for key, r in rows["act"].items()]
    lines += ["", f"ACT through the adapter, control steps per second of wall time ({args.workers} worker(s)): "
              + ", ".join(speeds) + "."]  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, required=True, help="recordings folder with the demonstrations")
    parser.add_argument("--tasks", help="comma-separated tasks to train on (default: all in the folder)")
    parser.add_argument("--variants", default="A,B,C", help="scene variants to train on (default A,B,C)")
    parser.add_argument("--image-size", type=int, default=64, help="camera size of the export, px (default 64)")
    parser.add_argument(
        "--budget-min", type=float, required=True, help="ACT's training wall-clock: the shipped policy's, in minutes"
    )
    parser.add_argument(
        "--default-train-min", type=float, help="the shipped policy's training wall-clock, for the table"
    )
    parser.add_argument("--steps", type=int, default=100_000, help="training steps at most (default 100000)")
    parser.add_argument("--save-every", type=int, default=250, help="checkpoint every N steps (default 250)")
    parser.add_argument("--log-every", type=int, default=25, help="lerobot-train log line every N steps (default 25)")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--threads", type=int, default=1, help="torch threads, training and serving (default 1)")
    parser.add_argument("--chunk", type=int, default=20, help="ACT chunk_size (default 20)")
    parser.add_argument("--n-action-steps", type=int, default=10, help="actions executed per chunk (default 10)")
    parser.add_argument(
        "--lerobot-arg",
        action="append",
        default=[],
        metavar="--KEY=VALUE",
        help="one more lerobot-train option, e.g. --lerobot-arg=--policy.dim_model=256 (repeatable)",
    )
    parser.add_argument("--baseline", type=Path, default=RESULTS / "agent_tasks.json", help="the other rows' results")
    parser.add_argument(
        "--plan",
        help="instead of --baseline: the evaluations as JSON with the keys " + ", ".join(PLAN_KEYS) + " (tasks null: "
        "all), ACT alone in the table (how the paper tables' ACT row runs it)",
    )
    parser.add_argument("--resets", type=int, help="resets per task (default: the baseline's; smoke runs only)")
    parser.add_argument("--chains", type=int, help="chains on D (default: the baseline's; smoke runs only)")
    parser.add_argument("--eval-tasks", help="tasks to evaluate (default: the baseline's; smoke runs only)")
    parser.add_argument("--workers", type=int, default=1, help="evaluation processes, one server each (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="lerobot-train's seed (default 0)")
    parser.add_argument("--work", type=Path, help="working folder, reused by a rerun (default: a new temporary one)")
    parser.add_argument("--venv", type=Path, default=DEFAULT_VENV, help=f"side environment (default {DEFAULT_VENV})")
    add_out_option(parser, None)
    args = parser.parse_args()
    if args.plan:
        baseline, plan = {}, plan_given(args.plan)
    else:
        baseline = json.loads(args.baseline.read_text())
        missing = [k for k in BASELINE_ROWS if k not in baseline]
        if missing:
            raise SystemExit(f"lerobot_act: {args.baseline} has no rows {missing}")
        plan = plan_from(baseline, args)
    ensure_venv(args.venv, LEROBOT)
    work = (args.work or Path(tempfile.mkdtemp(prefix="lerobot-act-"))).resolve()
    work.mkdir(parents=True, exist_ok=True)
    print(f"work folder: {work}", file=sys.stderr)
    exported = export(args, work)
    trained = train(args, work / "dataset", work)
    size = export_image_size(work / "dataset")
    factory = LeRobotAgentFactory(args.venv, work / trained["checkpoint"], size, args.threads)
    try:
        act = evaluate_act(factory, plan, work, args.workers, trained["weights_sha256"])
    finally:
        factory.close()
    ours = default_budget(DEFAULT_CARD, args.default_train_min)
    rows = (
        {"act": act}
        if args.plan
        else {"grmg": baseline["grmg"], "act": act, **{k: baseline[k] for k in BASELINE_ROWS[1:]}}
    )
    md = markdown(rows, plan, exported, trained, ours, args)
    data = {
        "settings": {k: shown(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "plan": plan,
        "baseline": None if args.plan else shown(args.baseline.resolve()),
        "export": exported,
        "training": trained,
        "default_policy": ours,
        "act": {key: summary(r) for key, r in act.items()},
        "verdict": headline(rows, plan),
    }
    save(args.out, md, data, folders=(work,))


if __name__ == "__main__":
    main()
