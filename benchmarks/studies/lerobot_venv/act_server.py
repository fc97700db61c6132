"""Runs INSIDE the LeRobot side environment: a LeRobot policy checkpoint answering our harness's
observations over stdin/stdout (benchmarks/studies/lerobot_act.py's ``LeRobotAgent`` starts it).

    python act_server.py CHECKPOINT   # CHECKPOINT: a lerobot-train .../pretrained_model folder

Protocol, one request at a time. A request is one JSON line, then for ``act`` the raw bytes of the
two camera images (uint8, H x W x 3 each, static then wrist); the answer is one JSON line.

    {"cmd": "reset"}                                           -> {"ok": true}
    {"cmd": "act", "size": [H, W], "state": [15], "task": s}   -> {"action": [7 floats]}

The policy is LeRobot's own: ``PreTrainedPolicy.from_pretrained`` and the pre/post-processor
pipelines ``lerobot-train`` saved with it (normalisation with the dataset's stats, batching), then
``select_action`` as ``lerobot-eval`` calls it, which for ACT pops the next action of its chunk.
stdout carries only the protocol: everything LeRobot prints goes to stderr.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

CAMERAS = ("observation.images.static", "observation.images.wrist")


def main() -> None:
    protocol = os.fdopen(os.dup(1), "wb", buffering=0)
    os.dup2(2, 1)  # anything printed by LeRobot or torch lands on stderr
    requests = sys.stdin.buffer
    checkpoint = sys.argv[1]
    config = PreTrainedConfig.from_pretrained(checkpoint)
    config.device = "cpu"
    policy = get_policy_class(config.type).from_pretrained(checkpoint, config=config)
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        config, pretrained_path=checkpoint, preprocessor_overrides={"device_processor": {"device": "cpu"}}
    )
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))

    def answer(message: dict) -> None:
        protocol.write((json.dumps(message) + "\n").encode())

    answer({"ready": True, "type": config.type})
    while line := requests.readline():
        request = json.loads(line)
        if request["cmd"] == "reset":
            policy.reset()
            answer({"ok": True})
            continue
        height, width = request["size"]
        observation: dict = {"task": request["task"]}
        for key in CAMERAS:
            pixels = np.frombuffer(requests.read(height * width * 3), np.uint8).reshape(height, width, 3)
            observation[key] = torch.from_numpy(pixels.copy()).permute(2, 0, 1).float() / 255.0
        observation["observation.state"] = torch.tensor(request["state"], dtype=torch.float32)
        with torch.inference_mode():
            action = postprocessor(policy.select_action(preprocessor(observation)))
        answer({"action": action.reshape(-1).tolist()})


if __name__ == "__main__":
    main()
