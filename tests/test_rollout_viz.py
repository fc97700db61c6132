"""Rollouts, evaluations and recorded episodes in Rerun, through the real CLI: `grmg eval --agent grmg`
(JSON, --instructions, --rerun, --workers), `grmg rollout`, `grmg viz`, and the loopback web viewer.
Recordings are read back with rerun.chunk and checked by `rerun rrd verify`."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from _signals import default_sigint
from _tiny_agent import IMAGE_SIZE, TinyModels, rrd_entities, rrd_rows, train_tiny
from workbench_helpers import wait_for

from grmg.cli import main
from grmg.episodes import read_episode
from grmg.evaluation.chains import evaluate
from grmg.sim.expert import ExpertAgent
from grmg.sim.tasks import TASKS
from grmg.viz.sinks import serve_local, verify_rrd

ROLLOUT_ENTITIES = {
    "/camera/static", "/camera/wrist", "/goal/static", "/progress/predicted", "/progress/prompt", "/action",
    "/world/ee", "/world/ee_path", "/world/blocks", "/instruction", "/events",
}  # fmt: skip


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> TinyModels:
    return train_tiny(tmp_path_factory.mktemp("tiny-rollout"))


def agent_args(models: TinyModels) -> list[str]:
    return ["--policy", str(models.policy), "--goalgen", str(models.goalgen), "--image-size", str(IMAGE_SIZE)]


def run_json(capsys: pytest.CaptureFixture, args: list[str]) -> dict:
    capsys.readouterr()
    assert main(args) == 0
    return json.loads(capsys.readouterr().out)


def recording_content(path: Path, recording: int) -> dict[str, list]:
    """Everything a chain's recording says the agent saw and did, step by step."""
    return {
        "action": rrd_rows(path, "/action", "Scalars:scalars", recording),
        "progress": rrd_rows(path, "/progress/predicted", "Scalars:scalars", recording),
        "goal": [(s, bytes(b[0])) for s, b in rrd_rows(path, "/goal/static", "EncodedImage:blob", recording)],
        "events": rrd_rows(path, "/events", "TextLog:text", recording),
    }


def test_eval_grmg_json_unseen_instructions_rerun_and_workers(models: TinyModels, tmp_path: Path, capsys) -> None:
    override = {name: f"kindly {name.replace('_', ' ')}" for name in TASKS}
    (tmp_path / "unseen.json").write_text(json.dumps(override))
    base = ["eval", "--agent", "grmg", *agent_args(models), "--variant", "D", "--chains", "2", "--max-steps", "8",
            "--regenerate-every", "3", "--sample-steps", "2", "--instructions", str(tmp_path / "unseen.json"), "--json",
            "--quiet"]  # fmt: skip
    one = run_json(capsys, [*base, "--rerun", str(tmp_path / "one.rrd"), "--out", str(tmp_path / "one.json")])
    two = run_json(capsys, [*base, "--rerun", str(tmp_path / "two.rrd"), "--workers", "2"])

    assert len(one["success_rates"]) == 5 and 0 <= one["avg_len"] <= 5 and one["per_task"]
    agent = one["settings"]["agent"]
    assert agent["policy"] == str(models.policy) and agent["regenerate_every"] == 3
    assert agent["temporal_ensemble"] is False and agent["use_progress"] is True and agent["sample_steps"] == 2
    assert one["settings"]["instructions"] == override and one["settings"]["seed"] == 0
    full = json.loads((tmp_path / "one.json").read_text())
    subtasks = [s for r in full["results"] for s in r["subtasks"]]
    assert subtasks and all(s["instruction"] == override[s["task"]] for s in subtasks)

    # --workers 2 gives the same report and the same rollouts, step by step.
    ignore = ("wall_s", "settings")
    assert {k: v for k, v in one.items() if k not in ignore} == {k: v for k, v in two.items() if k not in ignore}
    assert two["settings"]["workers"] == 2
    for path in (tmp_path / "one.rrd", tmp_path / "two.rrd"):
        verify_rrd(path)
    chains = full["results"]
    for i, chain in enumerate(chains):
        a, b = recording_content(tmp_path / "one.rrd", i), recording_content(tmp_path / "two.rrd", i)
        assert a == b
        steps = [s["steps"] for s in chain["subtasks"]]
        assert len(a["action"]) == len(a["progress"]) == sum(steps)
        assert len(a["goal"]) == sum(math.ceil(n / 3) for n in steps)  # a goal every 3 steps, per subtask
        assert rrd_entities(tmp_path / "one.rrd", i) >= ROLLOUT_ENTITIES
        # The unseen phrasing is what the agent was given and what its goal prompts were built from.
        texts = [t[0] for _, t in a["events"]]
        first = override[chain["tasks"][0]]
        assert any(t.startswith("goal 1 at step 0:") and f"{first} And 0% " in t for t in texts)
        docs = rrd_rows(tmp_path / "one.rrd", "/instruction", "TextDocument:text", i)
        assert docs[0][1] == [first]
    assert len(rr.chunk.RrdReader(tmp_path / "one.rrd").recordings()) == 2

    with pytest.raises(SystemExit, match="unknown task 'fly'"):
        (tmp_path / "bad.json").write_text(json.dumps({"fly": "up"}))
        main([*base[:-4], "--instructions", str(tmp_path / "bad.json")])


def test_expert_eval_is_the_same_with_two_workers() -> None:
    one = evaluate(ExpertAgent, variant="D", chains=3, seed=10, progress=False)
    two = evaluate(ExpertAgent, variant="D", chains=3, seed=10, progress=False, workers=2)
    assert one.results == two.results and one.avg_len == two.avg_len
    assert len({s.steps for r in one.results for s in r.subtasks}) > 1  # the steps vary: equality means something


def test_rollout_saves_a_verified_recording(models: TinyModels, tmp_path: Path, capsys) -> None:
    out = tmp_path / "rollout.rrd"
    args = ["rollout", *agent_args(models), "--task", "open_drawer", "--variant", "D", "--max-steps", "6"]
    assert main([*args, "--save", str(out)]) == 0
    printed = capsys.readouterr()
    assert "goal images generated" in printed.out
    bar = printed.err.split("\r")[-1]  # the progress bar's final state: subtask, steps, goals, outcome
    assert bar.startswith("subtask 1/1 open_drawer") and "6/6" in bar and "goals=1" in bar
    assert "outcome=failure" in bar or "outcome=success" in bar
    verify_rrd(out)
    assert rrd_entities(out) >= ROLLOUT_ENTITIES
    assert len(rrd_rows(out, "/camera/static", "EncodedImage:blob")) == 6
    assert len(rrd_rows(out, "/goal/static", "EncodedImage:blob")) == 1  # default n = N-1 = 6: only at step 0
    events = [t[0] for _, t in rrd_rows(out, "/events", "TextLog:text")]
    assert events[1] == "subtask 1/1 (open_drawer): 'open the drawer'"
    assert events[-1] in ("open_drawer failed after 6 steps",) or "succeeded" in events[-1]
    assert rr.chunk.RrdReader(out).blueprints()  # the default layout travels with the file

    free = tmp_path / "free.rrd"
    assert main(["rollout", *agent_args(models), "--instruction", "wipe the table", "--max-steps", "3", "--save",
                 str(free)]) == 0  # fmt: skip
    printed = capsys.readouterr()
    assert "no success predicate" in printed.out and "outcome=no success predicate" in printed.err
    assert [t for _, t in rrd_rows(free, "/instruction", "TextDocument:text")] == [["wipe the table"]]
    with pytest.raises(SystemExit, match="--task NAME or --instruction"):
        main(["rollout", *agent_args(models), "--save", str(tmp_path / "x.rrd")])
    assert main(["rollout", *agent_args(models), "--task", "open_drawer", "--max-steps", "2", "--quiet", "--save",
                 str(tmp_path / "quiet.rrd")]) == 0  # fmt: skip
    assert capsys.readouterr().err == ""


def test_viz_shows_an_episode_with_ground_truth(models: TinyModels, tmp_path: Path) -> None:
    path = sorted(models.data.glob("*.mcap"))[0]
    episode = read_episode(path, decode_images=False)
    n = len(episode)
    out = tmp_path / "episode.rrd"
    assert main(["viz", str(path), "--save", str(out)]) == 0
    verify_rrd(out)
    assert rrd_entities(out) >= {"/camera/static", "/camera/wrist", "/goal/static", "/progress/true", "/action",
                                 "/world/ee", "/world/ee_path", "/instruction", "/events"}  # fmt: skip
    goals = rrd_rows(out, "/goal/static", "EncodedImage:blob")
    assert [s for s, _ in goals] == list(range(n))
    static = episode.jpegs["static"]
    assert all(bytes(b[0]) == static[min(t + 7, n - 1)] for t, b in goals)  # the true frame N = 7 ahead
    progress = [v[0] for _, v in rrd_rows(out, "/progress/true", "Scalars:scalars")]
    assert np.allclose(progress, (np.arange(n) + 1) / n)
    actions = np.array([v for _, v in rrd_rows(out, "/action", "Scalars:scalars")])
    assert np.allclose(actions, episode.actions)
    assert main(["viz", str(path), "--save", str(tmp_path / "n3.rrd"), "--goal-offset", "3"]) == 0
    goals3 = rrd_rows(tmp_path / "n3.rrd", "/goal/static", "EncodedImage:blob")
    assert bytes(goals3[0][1][0]) == static[3]
    with pytest.raises(SystemExit, match="grmg viz"):
        main(["viz", str(tmp_path / "missing.mcap"), "--save", str(tmp_path / "m.rrd")])


def _listening_hosts(port: int) -> set[str]:
    """Local addresses listening on ``port``, from the kernel's own table (IPv4)."""
    hosts = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(":")
        if state == "0A" and int(p, 16) == port:  # 0A = LISTEN
            hosts.add(".".join(str(int(addr[i : i + 2], 16)) for i in (6, 4, 2, 0)))
    return hosts


def test_serve_opens_a_loopback_web_viewer() -> None:
    rec = rr.RecordingStream("grmg_test_serve")
    viewer = serve_local(rec)
    try:
        assert _listening_hosts(viewer.grpc_port) == {"127.0.0.1"}
        assert _listening_hosts(viewer.web_port) == {"127.0.0.1"}
        with urllib.request.urlopen(f"http://127.0.0.1:{viewer.web_port}/", timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
        rec.set_time("step", sequence=0)
        rec.log("progress/predicted", rr.Scalars([0.5]))
        rec.flush()
        assert viewer.process.poll() is None
    finally:
        viewer.close()
    assert viewer.process.poll() is not None


def _live_processes() -> list[tuple[int, int, int]]:
    """(pid, parent pid, process group) of every process that is not a zombie, from /proc."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            state, ppid, pgrp = stat.read_text().rsplit(")", 1)[1].split()[:3]
        except (FileNotFoundError, ProcessLookupError):
            continue
        if state != "Z":
            found.append((int(stat.parent.name), int(ppid), int(pgrp)))
    return found


def _children(pid: int) -> set[int]:
    return {child for child, parent, _ in _live_processes() if parent == pid}


def _group_alive(pgid: int) -> bool:
    return any(group == pgid for _, _, group in _live_processes())


@pytest.mark.parametrize(
    ("command", "stop", "flags"),
    [("viz", signal.SIGINT, ["--serve"]), ("viz", signal.SIGTERM, []), ("rollout", signal.SIGTERM, [])],
    ids=["viz-sigint", "viz-sigterm-by-default", "rollout-sigterm-by-default"],
)
def test_serve_streams_until_stopped_and_takes_its_viewer_down(
    models: TinyModels, command: str, stop: int, flags: list[str]
) -> None:
    """Served with --serve, or without --save or --serve at all (the default)."""
    if command == "viz":
        args = ["viz", str(sorted(models.data.glob("*.mcap"))[0])]
    else:
        args = ["rollout", *agent_args(models), "--task", "open_drawer", "--max-steps", "2"]
    cmd = [sys.executable, "-m", "grmg.cli", *args, *flags]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=Path(__file__).parents[1],
        preexec_fn=default_sigint,
    )
    try:
        lines = []
        while not (lines and lines[-1].startswith("serving")):
            line = proc.stdout.readline()
            assert line, f"grmg {command} {flags} ended early: {lines}"
            lines.append(line.strip())
        url = next(x for x in lines if x.startswith("Rerun web viewer: ")).split(": ", 1)[1]
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        servers = _children(proc.pid)  # `python -m rerun`, each the leader of its own process group
        assert servers and all(_group_alive(pid) for pid in servers)
        proc.send_signal(stop)
        assert proc.wait(30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    try:
        for pid in servers:  # the viewer binary and its parent, stopped by the command on its way out
            wait_for(lambda pid=pid: not _group_alive(pid), f"Rerun server group {pid} to exit after {command}")
    finally:
        for pid in filter(_group_alive, servers):  # never leave a failed run's servers behind
            os.killpg(pid, signal.SIGKILL)


def test_help_stays_free_of_torch_and_rerun() -> None:
    code = (
        "import sys; from grmg.cli import build_parser; build_parser(); "
        "print(sorted({'torch', 'rerun'} & set(sys.modules)))"
    )
    root = Path(__file__).parents[1]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root)
    assert out.stdout.strip() == "[]"
