"""Can the policy tell from the cameras where to go? Its actions on recorded demonstrations.

    MUJOCO_GL=egl python benchmarks/studies/first_actions.py --data HELDOUT --runs RUNS \\
        --policy "shipped=default" --policy "history 1=h1" [--tasks lift] [--steps 0,2,4]

``grasp_tracking.py`` shows the policy closing the gripper beside the block in closed loop. This
separates *reading the scene* from *recovering from its own drift*: on the fully-annotated
demonstrations of ``--data`` (episodes no policy trained on) whose task contains ``--tasks``, the
policy is fed the recorded frames, states and instruction of steps ``t-h+1..t`` (as many as exist)
and the episode's last frame as its goal (``--goal current``: the current frame, which says
nothing of where to go), through ``Policy.act``, the agent's own path, and its
first arm action at step t is compared with the expert's recorded one. At step 0 only the images
say where the block is; at later steps the recorded history of the expert's own motion also does.
Per step and axis of the end-effector frame (x: from the robot towards the static camera) and for
the yaw, which lines the fingers up with the block: the
slope of the policy's action on the expert's over the episodes (1: it moves as the scene demands,
0: the same whatever the scene), their correlation and the mean absolute difference.
Writes benchmarks/results/first_actions.{md,json}.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

import numpy as np
from report import RESULTS, add_out_option, add_policy_options, named_policies, save
from tqdm import tqdm

from grmg.datasets.policy_dataset import next_keyposes
from grmg.episodes.folder import list_episodes
from grmg.episodes.reader import Episode, read_episode
from grmg.policy.inference import Policy
from grmg.pretrained import resolve

AXES = {"x": (0, 100.0), "y": (1, 100.0), "z": (2, 100.0), "yaw": (5, 180 / np.pi)}  # action index, to cm or degrees


def demonstrations(folder: Path, tasks: str) -> list[Episode]:
    """The folder's fully-annotated episodes whose task name contains ``tasks``."""
    entries = [e for e in list_episodes(folder) if e.ok and e.meta is not None]
    chosen = [e for e in entries if e.meta.annotation == "full" and tasks in e.meta.task]
    if not chosen:
        raise SystemExit(f"--data {folder}: no fully-annotated episode of a task containing {tasks!r}")
    return [read_episode(e.path) for e in tqdm(chosen, desc="episodes", unit="ep")]


def first_actions(policy: Policy, episodes: list[Episode], step: int, goal: str = "last") -> dict[str, np.ndarray]:
    """At ``step`` of every episode that long: the policy's and the recorded arm actions (N, 4) (AXES:
    translations in cm, yaw in degrees) and, for a policy with a keypose head, its world-frame
    estimate of the next keypose and the true one (N, 3) in cm. ``goal``: the episode's last frame or
    the current one."""
    h = policy.config.history
    index = [i for i, _ in AXES.values()]
    unit = np.array([u for _, u in AXES.values()])
    out: dict[str, list[np.ndarray]] = {"ours": [], "theirs": [], "keypose": [], "true_keypose": []}
    for ep in episodes:
        if step >= len(ep) or ep.actions is None or ep.states is None:
            continue
        window = slice(max(0, step - h + 1), step + 1)
        chunk, _ = policy.act(
            ep.images["static"][window],
            ep.images["wrist"][window],
            ep.states[window],
            ep.meta.instruction,
            ep.images["static"][-1 if goal == "last" else step],
        )
        out["ours"].append(chunk[0, index] * unit)
        out["theirs"].append(ep.actions[step, index] * unit)
        if policy.last_keypose is not None:
            out["keypose"].append(policy.last_keypose * 100)
            out["true_keypose"].append(next_keyposes(ep.actions, ep.states)[step] * 100)
    return {k: np.array(v) for k, v in out.items()}


def keypose_agreement(ours: np.ndarray, theirs: np.ndarray) -> dict[str, float]:
    """The keypose head against the true next keypose, per world axis: slope (1: it finds the object
    wherever it lies, 0: the same place whatever the scene) and mean absolute error in cm."""
    row: dict[str, float] = {}
    for i, axis in enumerate("xyz"):
        row[f"keypose_slope_{axis}"] = round(float(np.polyfit(theirs[:, i], ours[:, i], 1)[0]), 2)
        row[f"keypose_mae_{axis}"] = round(float(np.abs(ours[:, i] - theirs[:, i]).mean()), 2)
        row[f"keypose_sd_{axis}"] = round(float(theirs[:, i].std()), 2)
    return row


def agreement(ours: np.ndarray, theirs: np.ndarray) -> dict[str, float]:
    row: dict[str, float] = {"episodes": len(ours)}
    for i, axis in enumerate(AXES):
        row[f"slope_{axis}"] = round(float(np.polyfit(theirs[:, i], ours[:, i], 1)[0]), 2)
        row[f"corr_{axis}"] = round(float(np.corrcoef(theirs[:, i], ours[:, i])[0, 1]), 2)
        row[f"mae_{axis}"] = round(float(np.abs(ours[:, i] - theirs[:, i]).mean()), 2)
        row[f"expert_sd_{axis}"] = round(float(theirs[:, i].std()), 2)
    return row


GOALS = {"last": "the episode's last frame", "current": "the current frame"}


def report(args: argparse.Namespace, episodes: int, rows: dict[str, dict[str, dict[str, float]]]) -> list[str]:
    """The markdown: the actions table, the expert's spread and, for policies with a keypose head, its table."""
    header = "| policy | step | " + " | ".join(f"slope {a} | corr {a} | error {a}" for a in AXES) + " |"
    table = [
        f"| {name} | {t} | "
        + " | ".join(f"{r[f'slope_{a}']:.2f} | {r[f'corr_{a}']:.2f} | {r[f'mae_{a}']:.2f}" for a in AXES)
        + " |"
        for name, per_step in rows.items()
        for t, r in per_step.items()
    ]
    first = next(iter(rows.values()))
    spread = ", ".join(f"step {t}: " + " / ".join(f"{r[f'expert_sd_{a}']:.2f}" for a in AXES) for t, r in first.items())
    lines = [
        f"# The policy's actions on recorded demonstrations ({episodes} held-out episodes of tasks with "
        f"'{args.tasks}', goal = {GOALS[args.goal]})",
        "",
        f"`python benchmarks/studies/first_actions.py --data DATA --tasks {args.tasks} --steps {args.steps} "
        f"--goal {args.goal} "
        + " ".join(f'--policy "{p}"' for p in args.policy)
        + "` (policies other than default are run folders by name)",
        "",
        "Slope and correlation of the policy's first arm action on the expert's recorded one over the "
        "episodes (1: moves as the scene demands; 0: the same whatever the scene) and their mean absolute "
        "difference (cm for x, y, z; degrees for the yaw), per axis of the end-effector frame.",
        "",
        header,
        "|---|---|" + "---|" * (3 * len(AXES)),
        *table,
        "",
        f"The expert's actions spread by (x / y / z in cm, yaw in degrees; standard deviation over the "
        f"episodes) {spread}.",
    ]
    heads = [(name, t, r) for name, per_step in rows.items() for t, r in per_step.items() if "keypose_mae_x" in r]
    if heads:
        lines += [
            "",
            "## The keypose head: where the gripper command next changes (the grasp point), world frame",
            "",
            "Slope of the head's estimate on the true keypose over the episodes (1: it finds the object "
            "wherever it lies; 0: the same place whatever the scene), mean absolute error and the true "
            "keypose's spread (cm).",
            "",
            "| policy | step | " + " | ".join(f"slope {a} | error {a} | spread {a}" for a in "xyz") + " |",
            "|---|---|" + "---|" * 9,
            *(
                f"| {name} | {t} | "
                + " | ".join(
                    f"{r[f'keypose_slope_{a}']:.2f} | {r[f'keypose_mae_{a}']:.2f} | {r[f'keypose_sd_{a}']:.2f}"
                    for a in "xyz"
                )
                + " |"
                for name, t, r in heads
            ),
        ]
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="recordings folder of held-out demonstrations")
    add_policy_options(ap)
    ap.add_argument("--tasks", default="lift", help="keep the tasks whose name contains this (default lift)")
    ap.add_argument("--steps", default="0,2,4", help="comma-separated steps of each episode (default 0,2,4)")
    ap.add_argument(
        "--goal",
        choices=["last", "current"],
        default="last",
        help="the goal image: the episode's last frame (default) or the current frame (no future in it)",
    )
    add_out_option(ap, RESULTS / "first_actions")
    args = ap.parse_args()
    steps = [int(s) for s in args.steps.split(",")]
    episodes = demonstrations(args.data, args.tasks)
    rows: dict[str, dict[str, dict[str, float]]] = {}
    for name, path in named_policies(args):
        policy = Policy.load(resolve(path, "policy"))
        rows[name] = {}
        for t in steps:
            got = first_actions(policy, episodes, t, args.goal)
            rows[name][str(t)] = agreement(got["ours"], got["theirs"])
            if len(got["keypose"]):
                rows[name][str(t)] |= keypose_agreement(got["keypose"], got["true_keypose"])
        print(name, rows[name], flush=True)
    lines = report(args, len(episodes), rows)
    meta = {
        "tasks": args.tasks,
        "goal": args.goal,
        "steps": steps,
        "episodes": [e.meta.id for e in episodes],
        "rows": rows,
    }
    save(args.out, "\n".join(lines) + "\n", meta)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
