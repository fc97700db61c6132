"""Reading the headline figures out of each benchmark script's JSON result.

One function per script of benchmarks/speed/, named after it: it takes the script's JSON (as ``--out``
wrote it) and returns its headline figures, in the order the report lists them. A figure measured
against a baseline in the same run (fast vs default rendering, cache vs none, ...) carries the
baseline's value and the speed-up, both from the JSON: nothing here computes a figure of its own
beyond that division. A missing key raises KeyError, which run_all reports against the script.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Figure:
    name: str
    value: float
    unit: str
    baseline: str = ""  # what the figure is compared with, and its value ("" when there is none)
    speedup: float | None = None  # how many times faster than the baseline (< 1: slower)


def number(x: float) -> str:
    """Three significant figures or so, without scientific notation for the sizes seen here."""
    if x != x:  # NaN: a measurement that never completed (e.g. a latency trial that timed out)
        return "n/a"
    if abs(x) >= 100:
        return f"{x:,.0f}"
    return f"{x:.1f}" if abs(x) >= 10 else f"{x:.2f}"


def compared(name: str, value: float, unit: str, base_name: str, base: float) -> Figure:
    """A figure against a baseline measured in the same run; times are faster when smaller."""
    speedup = base / value if unit.split("/")[0] in ("ms", "s") else value / base
    return Figure(name, value, unit, f"{base_name}: {number(base)} {unit}", speedup)


def sim_speed(d: dict) -> list[Figure]:
    c = d["control"]
    out = [
        Figure(f"control steps/s, IK + {c['substeps']} physics substeps, no rendering", c["control"], "steps/s"),
        Figure("IK solves alone (mink, daqp)", c["ik"], "solves/s"),
        Figure(f"physics alone ({c['substeps']} substeps)", c["physics"], "steps/s"),
    ]
    for size, r in d["render"].items():
        out.append(compared(f"static camera {size} px, fast settings", r["fast_fps"], "frames/s",
                            "MuJoCo default settings", r["default_fps"]))  # fmt: skip
    return out


def data_generate(d: dict) -> list[Figure]:
    out = []
    for name, r in d["rows"].items():
        where = f"`grmg data generate`, {name}, {d['image_size']} px, {r['episodes']} episodes"
        out.append(Figure(f"{where}: frames written", r["frames_per_s"], "frames/s"))
        out.append(Figure(f"MCAP size written by `grmg data generate`, {name}", r["kb_per_frame"], "kB/frame"))
    return out


def dataset_speed(d: dict) -> list[Figure]:
    px = d["settings"]["image_size"]
    out = []
    for name, r in d["rows"].items():
        out.append(compared(f"{name} dataset samples, {px} px, frame cache", r["cache_per_s"], "samples/s",
                            "JPEG decoding on access", r["no_cache_per_s"]))  # fmt: skip
        built = f"building the {name} frame cache ({r['samples_in_dataset']} samples)"
        out.append(Figure(built, r["cache_build_s"], "s"))
    return out


def folder_speed(d: dict) -> list[Figure]:
    n, frames = d["settings"]["episodes"], d["settings"]["frames"]
    return [
        Figure(f"`grmg data list`, {n} episodes", d["list_ms"], "ms"),
        Figure(f"`grmg data verify`, {n} x {frames} frames", d["verify_frames_per_s"], "frames/s"),
        Figure(f"`grmg data label` (relabel), one {frames}-frame episode", d["relabel_ms"], "ms"),
        Figure("episode writing (JPEG, MCAP, fsyncs)", d["write_frames_per_s"], "frames/s"),
        Figure("`grmg data import-video`, 640x480 mp4", d["import_frames_per_s"], "frames/s"),
        Figure(f"MCAP size of a {frames}-frame episode, 128 px", d["mb_per_episode"], "MB"),
    ]


def teleop_loop(d: dict) -> list[Figure]:
    settings = list(d["results"])
    base_name, base = settings[0], d["results"][settings[0]]
    keys = (("control steps/s", "steps/s"), ("3D pushes/s", "pushes/s"), ("unpaced loop rate /s", "steps/s"),
            ("3D view moved 5 mm: median ms", "ms"), ("EE within 1 cm: median ms", "ms"))  # fmt: skip
    labels = {
        "control steps/s": "teleop control loop (paced at 10 Hz)",
        "3D pushes/s": "3D view updates while dragging",
        "unpaced loop rate /s": "teleop loop unpaced (step + 2 renders + scene push)",
        "3D view moved 5 mm: median ms": "gizmo-to-arm latency, 3D view moved 5 mm (median)",
        "EE within 1 cm: median ms": "gizmo-to-arm latency, EE within 1 cm (median)",
    }
    out = []
    for setting in settings:
        for key, unit in keys:
            name, value = f"{labels[key]}, {setting}", d["results"][setting][key]
            if setting == base_name:
                out.append(Figure(name, value, unit))
            else:
                out.append(compared(name, value, unit, base_name, base[key]))
    return out


def workbench_load(d: dict) -> list[Figure]:
    out = []
    browser = " (one headless Chromium)" if d["settings"]["browser"] else ""
    tabs = f"{d['settings']['tabs']} tabs watching{browser}"
    for r in d["recordings"]:
        what = f"workbench, {r['name']} recording of {r['seconds']:.0f} s, {tabs}"
        out += [
            Figure(f"{what}: control loop rate", r["rate"]["rate_hz"], "Hz"),
            Figure(f"{what}: slowest 10 s of the control loop", r["rate"]["window_min_hz"], "Hz"),
            Figure(f"{what}: frames saved minus control steps run", r["frames_minus_steps"], "frames"),
            Figure(f"{what}: server memory growth", r["rss"]["growth_mb"], "MB"),
            Figure(f"{what}: peak memory of verifying the file", r["verify"]["peak_rss_mb"], "MB"),
        ]
    return out


def text_encoder(d: dict) -> list[Figure]:
    out = [Figure("MiniLM first call (import, load, encode one)", d["first_call_ms"], "ms")]
    for r in d["rows"]:
        if r["batch"] in (1, 32):
            where = f"MiniLM, batch {r['batch']}, {r['threads']} thread(s)"
            out.append(Figure(f"{where}, uncached", r["uncached_ms"], "ms"))
            if r["batch"] == 32:
                out.append(compared(f"{where}, from the prompt cache", r["cached_ms"], "ms", "uncached",
                                    r["uncached_ms"]))  # fmt: skip
    return out


def goalgen_speed(d: dict) -> list[Figure]:
    out = []
    for name, r in d["rows"].items():
        where = f"goal generator `{name}`"
        size = f"{r['image_size']} px, {r['params_m']:.1f} M params, batch {r['train_batch']}"
        out.append(Figure(f"{where} training ({size})", r["train_samples_per_s"], "samples/s"))
        out.append(Figure(f"{where}: one goal image, {r['sampler']}, batch 1", r["ms_per_goal_batch1"], "ms/goal"))
        out.append(Figure(f"{where}: per goal image in a batch of 8", r["ms_per_goal_batch8"], "ms/goal"))
    return out


def policy_speed(d: dict) -> list[Figure]:
    out = []
    for r in d["rows"]:
        where = f"policy `{r['config']}` ({r['params_M']:.1f} M params)"
        out.append(Figure(f"{where}: training, batch {r['batch']}", r["train_samples_per_s"], "samples/s"))
        out.append(Figure(f"policy `{r['config']}`: `Policy.act`, full history (T = h)", r["act_ms_full"], "ms/call"))
        out.append(Figure(f"policy `{r['config']}`: `Policy.act`, first step (T = 1)", r["act_ms_first"], "ms/call"))
    return out


def agent_speed(d: dict) -> list[Figure]:
    out = []
    for name, row in d["configs"].items():
        modes = row["modes"]
        base = modes["no goal input"]["steps_per_s"]
        for mode, r in modes.items():
            label = f"agent `{name}` closed loop, {mode}"
            if mode == "no goal input":
                out.append(Figure(label, r["steps_per_s"], "steps/s"))
            else:
                out.append(compared(label, r["steps_per_s"], "steps/s", "no goal input", base))
        c = row["chains"]
        measured = f"{c['measured_chains']} untrained chain(s), failing at 150 steps"
        out.append(Figure(f"agent `{name}`: chains/h, {measured}", c["measured_chains_per_hour"], "chains/h"))
        paced = f"5 successes at the expert's pace ({c['successful_chain_steps']:.0f} steps)"
        out.append(Figure(f"agent `{name}`: chains/h, {paced}", c["successful_chains_per_hour"], "chains/h"))
    return out
