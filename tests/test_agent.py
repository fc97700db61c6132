"""The closed-loop GR-MG agent on real tiny checkpoints in the real simulator: regeneration every n
steps, progress fed back into the goal prompt, first action or temporal ensemble, the ablations, and
the unseen-instructions file."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from _tiny_agent import IMAGE_SIZE, TinyModels, train_tiny

from grmg.agents.ensemble import TemporalEnsemble
from grmg.agents.factory import GRMGAgentFactory
from grmg.agents.grmg_agent import GRMGAgent, GRMGSettings, generation_seed, regeneration_interval
from grmg.agents.instructions import load_instructions
from grmg.evaluation.chains import evaluate
from grmg.goalgen import GoalGenerator
from grmg.goalgen.model import GoalDiffusion, widen_input
from grmg.images import resize_square
from grmg.policy import Policy
from grmg.policy.model import PolicyModel
from grmg.progress import bin_of_progress, progress_prompt
from grmg.sim.env import EnvConfig
from grmg.sim.expert import ExpertAgent
from grmg.sim.runner import reset_for, run_subtask
from grmg.sim.tasks import TASKS, get_task


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> TinyModels:
    return train_tiny(tmp_path_factory.mktemp("tiny-agent"))


@pytest.fixture
def env(env_cache):
    return env_cache("D", render=True, image_size=IMAGE_SIZE)


class RecordingEncoder:
    """Passes every prompt through to the real text encoder and keeps the ones the sampler got."""

    def __init__(self, inner) -> None:
        self.inner, self.prompts = inner, []

    def encode(self, prompts):
        self.prompts += [p for p in prompts if p]  # "" is the classifier-free null prompt
        return self.inner.encode(prompts)


def load(models: TinyModels) -> tuple[Policy, GoalGenerator, RecordingEncoder]:
    gen = GoalGenerator.from_checkpoint(models.goalgen, device="cpu")
    gen.text = spy = RecordingEncoder(gen.text)
    return Policy.load(models.policy / "checkpoints/step_00000002"), gen, spy


def run(env, agent, task: str, steps: int, seed: int = 0) -> tuple[list[dict], object]:
    """Run one subtask from a feasible reset; the agent's state after every act()."""
    records: list[dict] = []

    def on_step(obs, action) -> None:
        s = agent.state
        records.append({"step": s.step - 1, "generated": s.generated_now, "progress": s.progress,
                        "prompt": s.prompt, "action": action.copy(), "chunk": s.chunk.copy()})  # fmt: skip

    reset_for(env, get_task(task), seed)
    result = run_subtask(env, agent, get_task(task), max_steps=steps, on_step=on_step)
    return records, result


def test_goal_regenerated_every_n_steps_from_the_fed_back_progress(models: TinyModels, env) -> None:
    policy, gen, spy = load(models)
    agent = GRMGAgent(policy, gen, GRMGSettings(regenerate_every=3, seed=5))
    records, result = run(env, agent, "open_drawer", steps=11)
    steps = result.steps
    assert [r["step"] for r in records] == list(range(steps))
    assert [r["step"] for r in records if r["generated"]] == list(range(0, steps, 3))
    assert agent.state.generations == math.ceil(steps / 3) == len(spy.prompts)
    # The first goal of a subtask uses progress 0; each later one the policy's prediction of the step
    # before, floored to its bin: the sampler's text input says so.
    instruction = get_task("open_drawer").instructions[0]
    expected = [progress_prompt(instruction, 0)] + [
        progress_prompt(instruction, bin_of_progress(records[k - 1]["progress"])) for k in range(3, steps, 3)
    ]
    assert spy.prompts == expected
    assert any(bin_of_progress(records[k - 1]["progress"]) != 0 for k in range(3, steps, 3))  # feedback is visible
    # Only the chunk's first action is executed.
    assert all(np.array_equal(r["action"], r["chunk"][0]) for r in records)

    # A new subtask starts over: progress 0 in its first prompt, history and counters reset.
    spy.prompts.clear()
    records, _ = run(env, agent, "close_drawer", steps=2)
    assert spy.prompts[0] == progress_prompt(get_task("close_drawer").instructions[0], 0)
    assert agent.state.subtask == 1 and agent.state.generations == 1 and len(agent.state.history) == 2
    assert agent.state.total_generations == math.ceil(steps / 3) + 1


def test_default_n_is_below_the_goal_offset_and_bad_n_is_refused(models: TinyModels, env) -> None:
    policy, gen, spy = load(models)
    fixed = GRMGAgent(policy, gen, GRMGSettings(regenerate_every=0))
    records, _ = run(env, fixed, "open_drawer", steps=5)
    assert [r["generated"] for r in records] == [True, False, False, False, False] and len(spy.prompts) == 1
    n_goal = gen.config.goal_offset[0]
    assert GRMGAgent(policy, gen).interval == n_goal - 1
    for bad in (-1, n_goal, n_goal + 5):
        with pytest.raises(ValueError, match=r"regenerate_every must be in 1\.\.N-1"):
            regeneration_interval(GRMGSettings(regenerate_every=bad), n_goal)


def test_goal_noise_is_seeded_by_chain_subtask_and_generation(models: TinyModels, env) -> None:
    policy, gen, _ = load(models)
    goals = []
    for seed in (3, 3, 4):
        agent = GRMGAgent(policy, gen, GRMGSettings(seed=seed))
        run(env, agent, "open_drawer", steps=1)
        goals.append(agent.state.goal)
    assert goals[0].shape == (16, 16, 3) and goals[0].dtype == np.uint8
    assert np.array_equal(goals[0], goals[1]) and not np.array_equal(goals[0], goals[2])
    assert len({generation_seed(0, s, g) for s in range(3) for g in range(3)}) == 9


def test_a_goal_generator_that_reads_motion_gets_the_frame_past_offset_steps_back(models: TinyModels, env) -> None:
    """Regenerating every step, each goal's past frame is the frame the agent generated from two steps
    earlier (`past_offset` 2); a subtask's first steps, with nothing that far back, get its first."""
    policy, gen, _ = load(models)
    model = GoalDiffusion(replace(gen.config, past_offset=2))
    model.load_state_dict(widen_input(gen.model.state_dict(), model))
    motion = GoalGenerator(model, device="cpu")
    calls: list[tuple[np.ndarray, np.ndarray]] = []
    generate = motion.generate

    def spy(image, *args, past=None, **kwargs):
        calls.append((image.copy(), past.copy()))
        return generate(image, *args, past=past, **kwargs)

    motion.generate = spy
    agent = GRMGAgent(policy, motion, GRMGSettings(regenerate_every=1))
    run(env, agent, "open_drawer", steps=5)
    assert len(calls) == 5 and not np.array_equal(calls[0][0], calls[4][0])  # the arm moved
    for k, (_, past) in enumerate(calls):
        np.testing.assert_array_equal(past, calls[max(k - 2, 0)][0])
    calls.clear()
    run(env, agent, "close_drawer", steps=1)
    np.testing.assert_array_equal(calls[0][1], calls[0][0])


def test_temporal_ensemble_weights_overlapping_chunks() -> None:
    ens = TemporalEnsemble(chunk=3, decay=0.5)
    chunks = [np.full((3, 7), float(i)) + np.arange(3)[:, None] * 10 for i in range(3)]
    for c in chunks:
        c[:, 6] = [1, 0, 0]
    first = ens.add(chunks[0])
    assert np.allclose(first[:6], chunks[0][0, :6]) and first[6] == 1
    ens.add(chunks[1])
    third = ens.add(chunks[2])
    w = np.exp(-0.5 * np.arange(3))  # oldest first
    rows = np.stack([chunks[0][2], chunks[1][1], chunks[2][0]])
    assert np.allclose(third[:6], (w @ rows / w.sum())[:6])
    assert third[6] == 0  # gripper: weighted mean 1*w2/sum < 0.5 -> closed
    ens.reset()
    assert np.allclose(ens.add(chunks[2])[:6], chunks[2][0, :6])
    with pytest.raises(ValueError, match=r"\(3, 7\) action chunk"):
        ens.add(np.zeros((2, 7)))


def test_agent_with_ensembling_executes_the_blend(models: TinyModels, env) -> None:
    policy, gen, _ = load(models)
    agent = GRMGAgent(policy, gen, GRMGSettings(temporal_ensemble=True, ensemble_decay=0.1))
    records, _ = run(env, agent, "open_drawer", steps=4)
    assert np.allclose(records[0]["action"][:6], records[0]["chunk"][0, :6])
    w = np.exp(-0.1 * np.arange(2))  # tiny policy: k = 2 overlapping chunks
    for prev, now in itertools.pairwise(records):
        blend = (w[0] * prev["chunk"][1, :6] + w[1] * now["chunk"][0, :6]) / w.sum()
        assert np.allclose(now["action"][:6], blend)
    assert any(not np.allclose(r["action"][:6], r["chunk"][0, :6]) for r in records[1:])


def test_ablation_checkpoints_just_work(models: TinyModels, env, tmp_path: Path) -> None:
    no_progress = train_tiny(tmp_path / "noprog", goalgen_overrides={"use_progress": False}, data=models.data)
    policy, _, _ = load(models)
    gen = GoalGenerator.from_checkpoint(no_progress.goalgen)
    gen.text = spy = RecordingEncoder(gen.text)
    run(env, GRMGAgent(policy, gen, GRMGSettings(regenerate_every=2)), "open_drawer", steps=5)
    assert spy.prompts == [get_task("open_drawer").instructions[0]] * 3  # bare instruction, no progress sentence

    blind = train_tiny(tmp_path / "nogoal", policy_overrides={"use_goal_image": False}, data=models.data)
    factory = GRMGAgentFactory(blind.policy, None)
    agent = factory(0)
    _, result = run(env, agent, "open_drawer", steps=4)
    assert result.steps == 4 and agent.state.total_generations == 0 and agent.state.goal is None
    assert factory.describe()["goalgen"] is None and factory.describe()["regenerate_every"] is None
    with pytest.raises(ValueError, match="takes a goal image"):
        GRMGAgentFactory(models.policy, None)(0)

    mute = train_tiny(tmp_path / "notext", policy_overrides={"use_text": False}, data=models.data)
    agent = GRMGAgentFactory(mute.policy, models.goalgen)(0)
    assert run(env, agent, "open_drawer", steps=3)[1].steps == 3 and agent.state.generations == 1


def test_a_chain_runs_end_to_end_with_the_instruction_override(models: TinyModels) -> None:
    override = {name: f"please {name.replace('_', ' ')} right now" for name in TASKS}
    factory = GRMGAgentFactory(models.policy, models.goalgen, GRMGSettings(regenerate_every=4))
    config = EnvConfig("D", IMAGE_SIZE, render=True)
    report = evaluate(factory, chains=2, max_steps=9, instructions=override, env_config=config, progress=False)
    assert report.agent == "grmg" and len(report.results) == 2
    for r in report.results:
        assert r.subtasks and all(s.instruction == override[s.task] for s in r.subtasks)
        assert all(s.steps == 9 or s.success for s in r.subtasks)
    assert report.settings["instructions"] == override
    # Per-chain agents: the same seed gives the same chain, whatever ran before it.
    again = evaluate(factory, chains=1, seed=1, max_steps=9, instructions=override, env_config=config, progress=False)
    assert again.results[0] == report.results[1]


def test_instructions_file_is_validated(tmp_path: Path) -> None:
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"open_drawer": "  pull the drawer out  "}))
    assert load_instructions(good) == {"open_drawer": "pull the drawer out"}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"open_drawer": 3, "fly_away": "go", "close_drawer": ""}))
    with pytest.raises(ValueError) as e:
        load_instructions(bad)
    msg = str(e.value)
    assert str(bad) in msg and "'fly_away'" in msg and "'open_drawer'" in msg and "'close_drawer'" in msg
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="JSON object"):
        load_instructions(tmp_path / "list.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_instructions(tmp_path / "broken.json")


def test_goal_sources_oracle_copy_and_blank(models: TinyModels, env) -> None:
    policy, gen, _ = load(models)
    task = get_task("open_drawer")
    size = gen.config.image_size
    reset_for(env, task, 3)
    start = env.get_state()
    agent = GRMGAgent(policy, gen, GRMGSettings(goal_source="oracle", seed=3))
    agent.start_task(task, "open the drawer", env)
    restored = env.get_state()
    assert np.array_equal(restored.qpos, start.qpos) and restored.light_on == start.light_on  # put back
    run_subtask(env, ExpertAgent(3), task, "open the drawer")  # what the oracle saw: the expert's final frame
    expected = resize_square(env.observe().images["static"], size)
    env.set_state(start)
    agent.act(env.observe())
    assert np.array_equal(agent.state.goal, expected) and agent.state.generations == 1

    for source in ("copy", "blank"):
        env.set_state(start)
        agent = GRMGAgent(policy, gen, GRMGSettings(goal_source=source))
        agent.start_task(task, "open the drawer", env)
        obs = env.observe()
        agent.act(obs)
        want = resize_square(obs.images["static"], size) if source == "copy" else np.zeros((size, size, 3), np.uint8)
        assert np.array_equal(agent.state.goal, want), source
    with pytest.raises(ValueError, match="goal_source must be one of"):
        GRMGSettings(goal_source="dreamt")


class ClosingAt:
    """The real policy's chunks, the gripper commanded open before step ``close_at`` and shut from it on, so the
    test knows where the gripper phases change; records the keypose and the command each call was given."""

    def __init__(self, policy: Policy, close_at: int) -> None:
        self.policy, self.close_at, self.given, self.estimates, self.commands = policy, close_at, [], [], []

    @property
    def config(self):
        return self.policy.config

    @property
    def last_keypose(self):
        return self.policy.last_keypose

    def act(self, *args, keypose=None, command=None):
        chunk, progress = self.policy.act(*args, keypose=keypose, command=command)
        self.given.append(None if keypose is None else keypose.copy())
        self.commands.append(command)
        self.estimates.append(self.policy.last_keypose.copy())
        chunk[:, 6] = 0.0 if len(self.given) > self.close_at else 1.0
        return chunk, progress


@pytest.mark.parametrize("latch", [True, False])
def test_a_keypose_policy_holds_each_gripper_phases_first_estimate(models: TinyModels, env, latch: bool) -> None:
    cfg = Policy.load(models.policy).config.with_(w_keypose=1.0, keypose_input=True)
    torch.manual_seed(0)
    policy = ClosingAt(Policy(PolicyModel(cfg)), close_at=3)
    gen = GoalGenerator.from_checkpoint(models.goalgen, device="cpu")
    agent = GRMGAgent(policy, gen, GRMGSettings(latch_keypose=latch))  # type: ignore[arg-type]
    run(env, agent, "lift_red_block", steps=7)
    given, estimates = policy.given, policy.estimates
    assert len(given) == 7
    assert policy.commands == [None, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]  # the command each step continues
    if not latch:
        assert all(g is None for g in given)
        return
    # Step 0 and the step after the first closed command (step 4) estimate; the others get that estimate.
    assert given[0] is None and given[4] is None
    for t in (1, 2, 3):
        assert np.array_equal(given[t], estimates[0])
    for t in (5, 6):
        assert np.array_equal(given[t], estimates[4])
    assert not np.allclose(estimates[0], estimates[4])  # a new phase's estimate is another one
