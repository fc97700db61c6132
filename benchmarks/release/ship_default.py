"""Export the default checkpoints shipped in grmg/pretrained/default, evaluate them, write the model card.

    MUJOCO_GL=egl python benchmarks/release/ship_default.py --policy RUN --goalgen RUN --data DATA \
        [--chains 20] [--variants D,A] [--data-command "..."] [--out grmg/pretrained/default]

Both runs' newest checkpoints are exported inference-only as float16 safetensors (no training state),
then the *exported* files are what is evaluated, through the same CLI a user runs: `grmg eval
--goal-images` on DATA's held-out episodes, and `grmg eval --agent grmg --policy default` chains on
each variant next to the scripted expert (ceiling) and the random agent (floor) on the same chains.
MODEL_CARD.md and eval.json record the training commands (from the runs' saved configs), the data
command, every evaluation setting, the scores and the wall times. Paths are recorded without a
machine's layout: inside the checkout relative to it, the runs and the data folder by their names.
A policy trained in two stages (`grmg train policy --stage locator --init TRUNK`) names the first
run with --trunk, so the card gives both runs' settings.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared report.py

from report import portable

from grmg.checkpoint import export_checkpoint, load_checkpoint, resolve_checkpoint
from grmg.pretrained import ROOT

GOAL_SAMPLES = 96
KINDS = {"goalgen": "goalgen", "trunk": "policy, first stage", "policy": "policy"}


def grmg(*args: str) -> tuple[dict, float]:
    """Run a `grmg eval` command writing JSON to a file; (its JSON, wall seconds)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.json"
        start = time.perf_counter()
        cmd = [sys.executable, "-m", "grmg.cli", *args, "--out", str(out)]
        result = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        wall = time.perf_counter() - start
        if result.returncode:
            raise SystemExit(f"{' '.join(cmd)} failed:\n{result.stderr[-3000:]}")
        return json.loads(out.read_text()), wall


def training_command(run: str, kind: str) -> dict:
    config, _ = load_checkpoint(run)
    return {
        "checkpoint": str(resolve_checkpoint(run)),
        "task": config["task"],
        "step": config["step"],
        "train": config["train"],
        "model": config["model"],
        "kind": kind,
    }


def with_study(card: dict, study: str) -> dict:
    """The card with an agent_tasks.json (and its table) of benchmarks/studies/agent_tasks.py."""
    card = {**card, "study": json.loads(Path(study).read_text())}
    first_grmg_run = next(iter(card["study"].get("grmg", {}).values()), {})
    card["agent_settings"] = card.get("agent_settings") or first_grmg_run.get("settings", {}).get("agent", {})
    card["study_table"] = Path(study).with_suffix(".md").read_text()
    return card


def chain_row(name: str, report: dict, wall: float) -> dict:
    return {
        "agent": name,
        "variant": report["variant"],
        "chains": report["chains"],
        "success_rates": report["success_rates"],
        "avg_len": report["avg_len"],
        "wall_s": round(wall, 1),
    }


def goal_rows(g: dict) -> list[str]:
    """Model-card rows of a `grmg eval --goal-images` report: each goal source on both regions."""
    s = g["settings"]
    name = f"generated ({s['sampler']}, {s['sample_steps']} steps, guidance {s['text_guidance']}/{s['image_guidance']})"
    rows = []
    for label, scores in ((name, g["generated"]), ("copy of the current frame (reference)", g["copy_current_frame"])):
        for region, r in scores.items():
            cells = "- | - | -" if r["n"] == 0 else f"{r['mse']:.0f} | {r['psnr']:.2f} | {r['ssim']:.3f}"
            rows.append(f"| {label} | {region} | {r['n']} | {cells} |")
    return rows


def markdown(card: dict) -> str:
    g = card["goal_images"]
    if "generated" not in g:
        raise SystemExit("eval.json holds goal image scores of the older format; rerun without --card-only")
    lines = [
        "# Model card: the shipped `default` GR-MG checkpoints",
        "",
        "`grmg rollout`, `grmg eval --agent grmg` and the workbench's Run policy panel use these when no",
        "checkpoint is given (`--policy default`). They are `cpu` configurations (the training lines give",
        "every change), trained on this machine (2 CPU cores, one torch thread each) on scripted-expert",
        "demonstrations of variants A, B and C; variant D is never seen in training. Weights are float16",
        "safetensors (no pickle), EMA weights.",
        "",
        "## Training",
        "",
        f"- Data: `{card['data_command']}`",
    ]
    for kind in ("goalgen", "trunk", "policy"):  # trunk: the policy a --stage run started from, if any
        if kind not in card["training"]:
            continue
        t = card["training"][kind]
        tc = t["train"]
        lines.append(
            f"- {KINDS[kind]}: `{card['commands'][kind]}` — {t['step']} steps x batch {tc['batch_size']}, "
            f"lr {tc['lr']}, EMA {tc['ema_decay']}, seed {tc.get('seed', 0)}"
        )
    lines += [
        "",
        f"## Goal images ({card['goal_images']['settings']['split']} episodes of the data the data line names)",
        "",
        "| goals | region | n | MSE (0-255) | PSNR dB (of the mean MSE) | SSIM |",
        "|---|---|---|---|---|---|",
        *goal_rows(g),
        "",
        "Changed region: pixels where any channel of the true goal differs from the current frame by more than",
        "25 of 255, dilated by 5x5; frames without such pixels are left out of it.",
    ]
    if card["chains"]:
        lines += [
            "",
            "## Chains of 5 tasks (CALVIN-style; success of the first k tasks in a row)",
            "",
            "| agent | variant | chains | 1 | 2 | 3 | 4 | 5 | avg len | wall s |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
    for r in card["chains"]:
        rates = " | ".join(f"{100 * s:.0f}%" for s in r["success_rates"])
        lines.append(
            f"| {r['agent']} | {r['variant']} | {r['chains']} | {rates} | {r['avg_len']:.2f} | {r['wall_s']} |"
        )
    if "study_table" in card:  # its own headings, one level down
        lines += ["", *("#" + line if line.startswith("#") else line for line in card["study_table"].splitlines())]
    lines += ["", f"Agent settings: `{json.dumps(card['agent_settings'])}`", "", card["reading"], ""]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", help="policy run or checkpoint folder")
    ap.add_argument("--goalgen", help="goal generator run or checkpoint folder (default: keep the shipped one)")
    ap.add_argument("--data", help="episodes whose goal frames are scored (the goal generator's training folder)")
    ap.add_argument(
        "--split",
        default="heldout",
        choices=["heldout", "train", "all"],
        help="which of --data's episodes to score: heldout (default, for a training folder) or all (fresh episodes)",
    )
    ap.add_argument("--data-command", default="", help="how --data was generated, for the card")
    ap.add_argument("--policy-command", default="", help="the policy's training command, for the card")
    ap.add_argument("--goalgen-command", default="", help="the goal generator's training command, for the card")
    ap.add_argument("--trunk", help="the policy run that --policy's stage started from (--init), for the card")
    ap.add_argument("--trunk-command", default="", help="its training command, for the card")
    ap.add_argument("--chains", type=int, default=20, help="chains per variant and agent (default 20; 0: none)")
    ap.add_argument("--study", help="an agent_tasks.json of benchmarks/studies/agent_tasks.py to include (its .md too)")
    ap.add_argument("--variants", default="D,A", help="variants to run chains on (default D,A)")
    ap.add_argument("--workers", type=int, default=1, help="grmg eval --workers (default 1)")
    ap.add_argument("--reading", default="", help="a paragraph interpreting the results, for the card")
    ap.add_argument("--out", default=str(ROOT / "default"), help="where the shipped folder goes")
    ap.add_argument(
        "--card-only",
        action="store_true",
        help="only rewrite MODEL_CARD.md from eval.json (and any --reading, --study, --*-command given)",
    )
    args = ap.parse_args()

    out = Path(args.out)
    if args.card_only:
        card = json.loads((out / "eval.json").read_text())
        card["reading"] = args.reading or card["reading"]
        card["data_command"] = args.data_command or card["data_command"]
        for kind in ("policy", "goalgen", "trunk"):
            card["commands"][kind] = getattr(args, f"{kind}_command") or card["commands"].get(kind, "")
        if args.study:
            card = portable(with_study(card, args.study), out)
        (out / "eval.json").write_text(json.dumps(card, indent=1))
        (out / "MODEL_CARD.md").write_text(markdown(card))
        return 0
    if not (args.policy and args.data):
        ap.error("--policy and --data are required (unless --card-only)")
    kept = json.loads((out / "eval.json").read_text()) if not args.goalgen else {}
    # where recorded paths may point
    folders = tuple(f for f in (args.policy, args.trunk, args.goalgen, args.data, out) if f)
    for kind in ("policy", "goalgen"):
        run = getattr(args, kind)
        if run:
            # "from" overrides the folder name export_checkpoint records with a portable path
            source = portable(str(resolve_checkpoint(run)), *folders)
            export_checkpoint(run, out / kind, command=getattr(args, f"{kind}_command"), **{"from": source})
    training = {"policy": training_command(args.policy, "policy")}
    if args.trunk:
        training["trunk"] = training_command(args.trunk, "policy")
    training["goalgen"] = training_command(args.goalgen, "goalgen") if args.goalgen else kept["training"]["goalgen"]
    goalgen_command = args.goalgen_command or kept.get("commands", {}).get("goalgen", "")
    goal, goal_wall = grmg(
        "eval",
        "--goal-images",
        "--goalgen",
        str(out / "goalgen"),
        "--data",
        args.data,
        "--samples",
        str(GOAL_SAMPLES),
        "--split",
        args.split,
        "--quiet",
    )
    goal["wall_s"] = round(goal_wall, 1)
    chains, agent_settings = [], {}
    agents = (
        ("GR-MG (default)", ["--agent", "grmg", "--policy", str(out / "policy"), "--goalgen", str(out / "goalgen")]),
        ("scripted expert", ["--agent", "expert"]),
        ("random", ["--agent", "random"]),
    )
    for variant in args.variants.split(",") if args.chains else []:
        for name, agent in agents:
            common = ["--variant", variant, "--chains", str(args.chains), "--workers", str(args.workers), "--quiet"]
            report, wall = grmg("eval", *agent, *common)
            chains.append(chain_row(name, report, wall))
            agent_settings = report["settings"].get("agent", agent_settings)
            print(f"{name} on {variant}: {report['success_rates']} ({wall:.0f} s)", flush=True)
    card = {
        "data_command": args.data_command,
        "commands": {"policy": args.policy_command, "goalgen": goalgen_command, "trunk": args.trunk_command},
        "training": training,
        "goal_images": goal,
        "chains": chains,
        "agent_settings": agent_settings,
        "reading": args.reading,
    }
    if args.study:
        card = with_study(card, args.study)
    card = portable(card, *folders)
    (out / "eval.json").write_text(json.dumps(card, indent=1))
    (out / "MODEL_CARD.md").write_text(markdown(card))
    print(markdown(card))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
