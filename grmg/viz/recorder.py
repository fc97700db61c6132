"""Following an agent through subtasks and chains into Rerun (a ``ChainObserver``).

``RolloutRecorder`` logs into one recording: every control step the cameras the agent saw, the
action it took and the EE position; for the GR-MG agent also its predicted progress and, at each
regeneration, the new goal image and the progress bin its prompt used; subtask starts, outcomes and
chain ends as events. The ``step`` timeline runs on across subtasks, so boundaries show.

``EvalRecorder`` gives every chain of an evaluation its own recording (its own file while it runs,
in whichever worker runs it) and merges them, in seed order, into one .rrd: the viewer lists them by
``chain_<seed>`` and each opens in the default layout.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import rerun as rr

from grmg.progress import bin_of_progress
from grmg.viz.logger import StepLogger
from grmg.viz.sinks import merge_rrds, save_recording

EVAL_APP = "grmg_eval"


class RolloutRecorder:
    def __init__(self, rec: rr.RecordingStream) -> None:
        self.log = StepLogger(rec)
        self.step = 0
        self.env = None
        self.agent = None
        self._chain_length = 0

    def start_chain(self, seed: int, tasks: list, env) -> None:
        self.env, self._chain_length = env, len(tasks)
        self.log.set_step(self.step)
        self.log.break_path()
        self.log.event(f"reset from seed {seed}" + (": " + " -> ".join(t.name for t in tasks) if tasks else ""))

    def start_subtask(self, index: int, task, instruction: str, agent) -> None:
        self.agent = agent
        self.log.set_step(self.step)
        self.log.instruction(instruction)
        of = f"/{self._chain_length}" if self._chain_length else ""
        name = f" ({task.name})" if task is not None else ""
        self.log.event(f"subtask {index + 1}{of}{name}: {instruction!r}")

    def on_step(self, obs, action: np.ndarray) -> None:
        log = self.log
        log.set_step(self.step)
        for cam, image in obs.images.items():
            log.camera(cam, image)
        log.action(action)
        log.ee(obs.ee_pos)
        if self.env is not None:
            log.blocks({c: b.pos for c, b in self.env.world_state().blocks.items()})
        state = getattr(self.agent, "state", None)
        if state is not None:
            log.progress(state.progress)
            if state.generated_now and state.goal is not None:
                log.goal("static", state.goal)
                log.progress(bin_of_progress(state.prompt_progress) / 10, kind="prompt")
                log.event(f"goal {state.generations} at step {state.goal_step}: {state.prompt!r}", level="DEBUG")
        self.step += 1

    def end_subtask(self, result) -> None:
        self.log.set_step(self.step)
        outcome = "succeeded" if result.success else "failed"
        self.log.event(f"{result.task or 'subtask'} {outcome} after {result.steps} steps",
                       level="INFO" if result.success else "WARN")  # fmt: skip

    def end_chain(self, result) -> None:
        self.log.set_step(self.step)
        self.log.event(f"chain from seed {result.seed}: {result.completed}/{len(result.tasks)} tasks in a row")


class EvalRecorder:
    """One recording per chain, written under a scratch folder, merged by ``merge``."""

    def __init__(self, folder: str | Path | None = None) -> None:
        self.folder = Path(folder or tempfile.mkdtemp(prefix="grmg-eval-rrd-"))
        self.folder.mkdir(parents=True, exist_ok=True)
        self._rec: rr.RecordingStream | None = None
        self._chain: RolloutRecorder | None = None

    def __getstate__(self) -> dict:
        return {"folder": self.folder, "_rec": None, "_chain": None}

    def _file(self, seed: int) -> Path:
        return self.folder / f"chain_{seed:06d}.rrd"

    def start_chain(self, seed: int, tasks: list, env) -> None:
        self._rec = save_recording(EVAL_APP, self._file(seed), recording_id=f"chain_{seed:06d}")
        self._chain = RolloutRecorder(self._rec)
        self._chain.start_chain(seed, tasks, env)

    def start_subtask(self, index: int, task, instruction: str, agent) -> None:
        assert self._chain is not None
        self._chain.start_subtask(index, task, instruction, agent)

    def on_step(self, obs, action: np.ndarray) -> None:
        assert self._chain is not None
        self._chain.on_step(obs, action)

    def end_subtask(self, result) -> None:
        assert self._chain is not None
        self._chain.end_subtask(result)

    def end_chain(self, result) -> None:
        assert self._chain is not None and self._rec is not None
        self._chain.end_chain(result)
        self._rec.flush()
        self._rec.disconnect()
        self._rec = self._chain = None

    def merge(self, out: str | Path, seeds: list[int]) -> Path:
        """Write the chains' recordings, in seed order, to ``out``; the scratch folder is removed."""
        merge_rrds([self._file(s) for s in seeds], out)
        shutil.rmtree(self.folder, ignore_errors=True)
        return Path(out)
