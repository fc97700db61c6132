"""`grmg rollout`: run the GR-MG agent on one task or instruction and stream it to Rerun."""

from __future__ import annotations

import argparse

from grmg.commands.agent_options import add_agent_options, agent_factory
from grmg.commands.rerun_output import add_output_options, finish_output, open_output
from grmg.sim.variants import HELD_OUT_VARIANT

_DESCRIPTION = """\
Run the GR-MG agent closed-loop in the simulator on one task (its success predicate decides when
it is done) or on a free-form instruction (it runs --max-steps), and log every step to Rerun: both
cameras, each generated goal image beside the static camera, the predicted progress, the 7 action
values, the end effector's path in 3D, and the instruction, subtask boundaries and success as
events, in a default layout. --save writes an .rrd file (open it with `rerun OUT.rrd`); without it
(or with --serve) Rerun's web viewer is served on 127.0.0.1, its URL printed, and streamed to live.
A progress bar (stderr; --quiet hides it) shows the subtask, the step and, at the end, the outcome.

With --task the scene is reset from --seed, or from the next seed on which the task is feasible.
"""


def _resolve_task(args: argparse.Namespace):
    from grmg.sim.tasks import get_task

    if not args.task and not args.instruction:
        raise SystemExit("grmg rollout: give --task NAME or --instruction TEXT (or both)")
    try:
        return get_task(args.task) if args.task else None
    except ValueError as e:
        raise SystemExit(f"grmg rollout: {e}") from None


class _StepBar:
    """The rollout's progress: one bar of --max-steps steps for the subtask, with the goal images
    generated so far, and the outcome once it ends (the run stops early on success)."""

    def __init__(self, name: str, max_steps: int, agent, quiet: bool) -> None:
        from tqdm import tqdm

        self.agent = agent
        self.bar = tqdm(total=max_steps, desc=f"subtask 1/1 {name}", unit="step", disable=quiet)

    def step(self) -> None:
        self.bar.update(1)
        self.bar.set_postfix(goals=self.agent.state.generations, refresh=False)

    def close(self, outcome: str) -> None:
        self.bar.set_postfix(goals=self.agent.state.generations, outcome=outcome)
        self.bar.close()


def _cmd_rollout(args: argparse.Namespace) -> int:
    task = _resolve_task(args)
    from grmg.episodes.labels import validate_label
    from grmg.sim.env import EnvConfig, TabletopEnv
    from grmg.sim.runner import reset_for, run_subtask
    from grmg.sim.variants import get_variant

    try:
        get_variant(args.variant)
        instruction = validate_label(args.instruction) if args.instruction else task.instructions[0]
    except ValueError as e:
        raise SystemExit(f"grmg rollout: {e}") from None
    factory = agent_factory(args, "grmg rollout")
    agent = factory(args.seed)
    env = TabletopEnv(EnvConfig(variant=args.variant.upper(), image_size=args.image_size, render=True))
    seed = reset_for(env, task, args.seed) if task is not None else args.seed
    if task is None:
        env.reset(seed)
    elif seed != args.seed:
        print(f"{task.name} is not feasible from seed {args.seed}; starting from seed {seed}")

    from grmg.viz import RolloutRecorder

    out = open_output(args, "grmg_rollout", f"seed_{seed}")
    recorder = RolloutRecorder(out.rec)
    recorder.start_chain(seed, [task] if task is not None else [], env)
    recorder.start_subtask(0, task, instruction, agent)
    bar = _StepBar(task.name if task is not None else repr(instruction), args.max_steps, agent, args.quiet)

    def on_step(obs, action) -> None:
        recorder.on_step(obs, action)
        bar.step()

    try:
        result = run_subtask(env, agent, task, instruction, args.max_steps, on_step=on_step)
    except BaseException:  # Ctrl+C or SIGTERM: the bar says so rather than stopping mid-line
        bar.close("interrupted")
        raise
    success = None if task is None else ("success" if result.success else "failure")
    bar.close(success or "no success predicate")
    recorder.end_subtask(result)
    outcome = success or "no success predicate (free-form instruction)"
    print(f"{instruction!r}: {outcome} after {result.steps} steps, {agent.state.generations} goal images generated")
    finish_output(out)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rollout",
        help="run the GR-MG agent on a task or instruction, streamed to Rerun",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--task", help="task name (`grmg tasks` lists them); its success predicate ends the run")
    p.add_argument("--instruction", help="the text given to the agent (default: the task's first phrasing)")
    p.add_argument(
        "--variant", default=HELD_OUT_VARIANT, help=f"scene variant A-D (default {HELD_OUT_VARIANT}, the held-out one)"
    )
    p.add_argument("--seed", type=int, default=0, help="reset seed, and the seed of the diffusion noise (default 0)")
    p.add_argument("--max-steps", type=int, default=150, help="control steps allowed (default 150 = 15 s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_output_options(p)
    add_agent_options(p)
    p.set_defaults(func=_cmd_rollout)
