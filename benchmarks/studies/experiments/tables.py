"""The experiments' tables and the sentences under them: chain and goal-image rows, the paper's order
against the measured one, chance, and what limits a comparison at each scale. Pure functions of the
eval JSON that `grmg eval` writes, so they are tested on real reports without training anything."""

from __future__ import annotations

import itertools
import math
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # benchmarks/: the shared report.py
from report import markdown_table

from grmg.evaluation.tasks import interval_text, paired_difference

CEILING, FLOOR = "scripted expert (ceiling)", "random agent (floor)"


def data_lines(sizes: dict) -> list[str]:
    """'Data, seed 0: train (A-C) 200 full episodes / 9,876 frames; ...' for each seed."""
    lines = []
    for seed, parts in sizes.items():
        described = [
            f"{part} " + " + ".join(f"{v['episodes']} {a} episodes / {v['frames']:,} frames" for a, v in anns.items())
            for part, anns in parts.items()
        ]
        lines.append(f"Data, seed {seed}: " + "; ".join(described) + ".\n")
    return lines


def mean_sd(values: list[float]) -> tuple[float, float]:
    return statistics.fmean(values), (statistics.stdev(values) if len(values) > 1 else 0.0)


def chain_se(report: dict) -> float:
    """Standard error of the average length over one evaluation's chains (from 1..5 success rates)."""
    rates, n = report["success_rates"], report["chains"]
    counts = [rates[i] - (rates[i + 1] if i + 1 < len(rates) else 0.0) for i in range(len(rates))]
    mean = report["avg_len"]
    var = sum(c * (k + 1 - mean) ** 2 for k, c in enumerate(counts)) + (1 - rates[0]) * mean**2
    return math.sqrt(var / n)


def task_cell(reports: list[dict]) -> str:
    """Mean single-task success over seeds, ± the sd over seeds (for one seed the binomial standard
    error over its attempts)."""
    rates = [r["mean_task_success"] for r in reports]
    m, sd = mean_sd(rates)
    if len(reports) == 1:
        attempts = sum(v["attempts"] for v in reports[0]["per_task"].values())
        sd = math.sqrt(m * (1 - m) / attempts) if attempts else 0.0
    return f"{100 * m:.1f}% ± {100 * sd:.1f}"


def chain_rows(
    rows: dict[str, list[dict]], paper: dict[str, float | None], tasks: dict[str, list[dict]] | None = None
) -> list[list[str]]:
    """One table row per agent: success of 1..5 in a row (mean over seeds), average length (mean,
    and over seeds the sd, or for one seed the standard error over chains), with `tasks` the mean
    single-task success, and the paper's number."""
    out = []
    for label, reports in rows.items():
        rates = [statistics.fmean(r["success_rates"][i] for r in reports) for i in range(5)]
        m, sd = mean_sd([r["avg_len"] for r in reports])
        spread = sd if len(reports) > 1 else chain_se(reports[0])
        ref = paper.get(label)
        single = [task_cell(tasks[label]) if tasks.get(label) else ""] if tasks is not None else []
        out.append(
            [
                label,
                *[f"{100 * x:.0f}%" for x in rates],
                f"{m:.2f} ± {spread:.2f}",
                *single,
                "" if ref is None else f"{ref:.2f}",
            ]
        )
    return out


CHAIN_HEADERS = ["agent", "1", "2", "3", "4", "5", "avg len", "paper"]


def chain_table(
    rows: dict[str, list[dict]],
    paper: dict[str, float | None],
    where: str = "on D",
    tasks: dict[str, list[dict]] | None = None,
) -> str:
    title = f"Chains of 5 {where} (success of 1..5 in a row, average length)"
    headers = CHAIN_HEADERS if tasks is None else [*CHAIN_HEADERS[:-1], "single tasks on D", CHAIN_HEADERS[-1]]
    return markdown_table(title, headers, chain_rows(rows, paper, tasks)).replace("# ", "## ", 1)


def versus_first(rows: dict[str, list[dict]], expected: list[str], tasks: dict[str, list[dict]] | None = None) -> str:
    """The first of `expected` (GR-MG) against each other one: the gap in mean average length and
    whether it exceeds the seeds' spread (the larger sd over seeds of the two rows; for one seed, of
    the chains), with the paired per-seed differences, and the same for single-task success."""
    first, parts = expected[0], []
    for other in expected[1:]:
        gaps = [a["avg_len"] - b["avg_len"] for a, b in zip(rows[first], rows[other], strict=True)]
        if len(gaps) > 1:
            spread = max(mean_sd([r["avg_len"] for r in rows[k]])[1] for k in (first, other))
            what = "the seeds' spread"
        else:
            spread, what = max(chain_se(rows[k][0]) for k in (first, other)), "one standard error of the chains"
        gap = statistics.fmean(gaps)
        verdict = "more" if abs(gap) > spread else "less"
        text = (
            f"{first} minus {other}: {gap:+.2f} in average length (per seed {', '.join(f'{g:+.2f}' for g in gaps)}), "
            f"{verdict} than {what} ({spread:.2f})"
        )
        if tasks and tasks.get(first) and tasks.get(other):
            text += f"; {single_tasks_versus(tasks[first], tasks[other])}"
        parts.append(text)
    return "; ".join(parts) + "."


def single_tasks_versus(ours: list[dict], theirs: list[dict]) -> str:
    """Two rows' single-task success per seed, paired: the gap in points, and where both reports kept
    their outcomes the 95% interval of the attempts' paired differences (`paired_difference`), which
    says whether one seed's gap is more than its resets' luck."""
    pairs = list(zip(ours, theirs, strict=True))
    gaps = [100 * (a["mean_task_success"] - b["mean_task_success"]) for a, b in pairs]
    differences = [paired_difference(a, b) for a, b in pairs]
    cells = [f"{g:+.1f}" + (f" {interval_text(d)}" if d else "") for g, d in zip(gaps, differences, strict=True)]
    why = "; in brackets the 95% interval of the attempts' paired differences" if any(differences) else ""
    return f"{statistics.fmean(gaps):+.1f} points of single-task success (per seed {', '.join(cells)}{why})"


MODEL_PX = {"tiny": 16, "cpu": 64, "gpu": 128}  # the goal generator configs' image sizes
GOAL_LIMITS = (
    "{n} goal images per score and {seeds} seed(s): a gap of a few tenths of a dB between two training runs "
    "can be run-to-run variation (the paired per-seed differences show how much it varies). Scores are at the "
    "generator's {px} px, where a blurred copy of the scene already scores well; copying the current frame is "
    "the bar a useful goal generator has to clear."
)


def full_frame(report: dict) -> dict:
    """The full-frame scores of a `grmg eval --goal-images` report (the paper's Table II metrics)."""
    return report["generated"]["full"]


# PSNR of the mean MSE, so a frame where nothing moved cannot inflate it. The changed region: the pixels
# where the true goal differs from the current frame (`grmg eval --goal-images` says how it is drawn).
GOAL_HEADERS = [
    "goal generator",
    "MSE (full frame)",
    "PSNR of the mean MSE (dB)",
    "SSIM",
    "PSNR, changed region (dB)",
    "SSIM, changed region",
]


def goal_rows(rows: dict[str, list[dict]]) -> list[list[str]]:
    """MSE, PSNR and SSIM of the full frame, then PSNR and SSIM of the changed region (blank in a
    report without it), each the mean ± sd over seeds (the value alone for one seed)."""
    out = []
    for label, evals in rows.items():
        cells = []
        metrics = [("full", "mse", "{:.1f}"), ("full", "psnr", "{:.2f}"), ("full", "ssim", "{:.3f}")]
        for region, metric, fmt in [*metrics, ("changed", "psnr", "{:.2f}"), ("changed", "ssim", "{:.3f}")]:
            if not all(region in e["generated"] for e in evals):
                cells.append("")
                continue
            m, sd = mean_sd([e["generated"][region][metric] for e in evals])
            cells.append(f"{fmt.format(m)} ± {fmt.format(sd)}" if len(evals) > 1 else fmt.format(m))
        out.append([label, *cells])
    return out


def bullets(sentences: list[str]) -> str:
    """A reading's sentences as a list, or what to say when no two rows can be compared yet."""
    return "\n".join(f"- {r}" for r in sentences) + "\n" if sentences else "No two rows have run on every seed yet.\n"


def goal_table(title: str, rows: dict[str, list[dict]]) -> str:
    """A section's table of goal-image scores (`goal_rows`) under the heading `title`."""
    return markdown_table(title, GOAL_HEADERS, goal_rows(rows)).replace("# ", "## ", 1)


COPY = "copy the current frame (reference)"


def paired(rows: dict[str, list[dict]], a: str, b: str) -> str:
    """Per-seed differences a - b in PSNR and SSIM: both were scored on the same frames of a seed, so
    these say more than the spread of either row, which also carries how the seeds' data differ."""

    def diffs(metric: str, fmt: str) -> str:
        pairs = zip(rows[a], rows[b], strict=True)
        return ", ".join(fmt.format(full_frame(x)[metric] - full_frame(y)[metric]) for x, y in pairs)

    return f"per seed, {a} minus {b}: PSNR {diffs('psnr', '{:+.2f}')} dB, SSIM {diffs('ssim', '{:+.3f}')}"


def versus_copy(rows: dict[str, list[dict]]) -> str:
    """How each generator's PSNR and SSIM compare with copying the current frame (the `COPY` row)."""

    def mean(label: str, metric: str) -> float:
        return statistics.fmean(full_frame(e)[metric] for e in rows[label])

    parts = []
    for label in (k for k in rows if k != COPY):
        above = [m.upper() for m in ("psnr", "ssim") if mean(label, m) > mean(COPY, m)]
        parts.append(
            f"{label} beats copying the current frame on {' and '.join(above)}"
            if above
            else f"{label} does not beat copying the current frame (PSNR {mean(label, 'psnr'):.2f} vs "
            f"{mean(COPY, 'psnr'):.2f} dB, SSIM {mean(label, 'ssim'):.3f} vs {mean(COPY, 'ssim'):.3f})"
        )
    return "; ".join(parts) + "."


def ordering(values: dict[str, float], expected: list[str], digits: int = 2, whose: str = "the paper's order") -> str:
    """Whether `values` fall in the paper's order `expected` (best first), said in a sentence. Values are
    compared as printed (to `digits`), so two rows the sentence lists as equal are level, never out of order."""
    got = sorted(values, key=lambda k: -values[k])
    listed = ", ".join(f"{k} {values[k]:.{digits}f}" for k in got)
    if len(expected) < 2:  # a table built over sessions, one of its rows in so far
        return f"Measured: {listed}. One row alone has no order to hold against {whose}."
    ranked = [round(values[k], digits) for k in expected]
    if len(set(ranked)) == 1:
        verdict = "cannot show"  # all level as printed: no order to compare
    elif all(a > b for a, b in itertools.pairwise(ranked)):
        verdict = "matches"
    else:
        verdict = "does not match"
    return f"Measured order (best first): {listed}. It {verdict} {whose} ({' > '.join(expected)})."


LIMITS = {
    "tiny": "Both models are the `tiny` configurations (16 px images; a 2-layer policy of width 32, a goal "
    "generator UNet of 16/32 channels), trained a few hundred steps on 200 demonstrations (10 per task, 20 tasks); "
    "the paper trains far larger models, initialised from pretrained MAE and InstructPix2Pix weights, on CALVIN's "
    "~18k annotated trajectories and 1M frames of play, and evaluates 1000 chains.",
    "small": "Both models are the `tiny` configurations (16 px images; a 2-layer policy of width 32, a goal "
    "generator UNet of 16/32 channels), trained 1500 steps on 200 demonstrations (10 per task, 20 tasks); the "
    "paper trains far larger models, initialised from pretrained MAE and InstructPix2Pix weights, on CALVIN's "
    "~18k annotated trajectories and 1M frames of play, and evaluates 1000 chains.",
    "cpu": "The `cpu` configurations (64 px) with their full training presets on a few hundred demonstrations: "
    "still two orders of magnitude less data than CALVIN and no pretrained image weights.",
    "gpu": "The `gpu` configurations (128 px) with their presets; still far less data than CALVIN and no "
    "pretrained image weights.",
    "shipped": "Every model is trained as the shipped default is (the `cpu` configurations, ~2,400 demonstrations "
    "of A-C, a frozen ImageNet EfficientNet-Lite0 under the policy, no pretrained goal generator weights): about "
    "a tenth of CALVIN's annotated data and none of its play, 20 chains per seed where the paper runs 1000.",
}


def _solved(reports: list[dict]) -> dict[str, tuple[int, int]]:
    """Tasks with at least one success in these chain reports: (successes, attempts) summed."""
    total: dict[str, list[int]] = {}
    for r in reports:
        for task, v in r["per_task"].items():
            row = total.setdefault(task, [0, 0])
            row[0] += int(v["successes"])
            row[1] += int(v["attempts"])
    return {task: (s, a) for task, (s, a) in total.items() if s}


def unseen_cost(seen: dict[str, list[dict]], unseen: dict[str, list[dict]], labels: list[str]) -> str:
    """Each agent's average length with unseen phrasings against the training ones, paired per seed."""
    parts = []
    for k in labels:
        gaps = [u["avg_len"] - s["avg_len"] for s, u in zip(seen[k], unseen[k], strict=True)]
        means = statistics.fmean(r["avg_len"] for r in unseen[k]), statistics.fmean(r["avg_len"] for r in seen[k])
        per_seed = ", ".join(f"{g:+.2f}" for g in gaps)
        parts.append(f"{k} {means[0]:.2f} against {means[1]:.2f} ({statistics.fmean(gaps):+.2f}; per seed {per_seed})")
    return "; ".join(parts) + "."


def chain_reading(
    rows: dict[str, list[dict]],
    expected: list[str],
    chains: int,
    seeds: int,
    scale: str,
    whose: str = "the paper's order",
    tasks: dict[str, list[dict]] | None = None,
    limits: bool = True,
) -> str:
    """The paragraph under a chain table: the order against the paper's, how big chance is, the
    first agent's gap to each other one, the bounds and (`limits`) what limits the scale; `chains`
    per agent and seed, `seeds` seeds, `scale` the preset's name, `tasks` the single-task reports
    where there are some."""
    means = {k: statistics.fmean(r["avg_len"] for r in rows[k]) for k in expected}
    se = max(chain_se(r) for k in expected for r in rows[k])
    n = chains * seeds
    solved = "; ".join(
        f"{k}: " + ", ".join(f"{task} {s}/{a}" for task, (s, a) in sorted(done.items()))
        for k in expected
        if (done := _solved(rows[k]))
    )
    solved = f" Subtasks the learnt agents solved (successes/attempts over all seeds): {solved}." if solved else ""
    none = (
        ""
        if any(means.values())
        else (
            f" No learnt agent completed a single subtask in its {n} chains; a first-task success rate as high as "
            f"{1 - 0.05 ** (1 / n):.0%} would still give that with 5% probability."
        )
    )
    bound = {k: statistics.fmean(r["avg_len"] for r in rows[k]) for k in (CEILING, FLOOR)}
    floor = (
        " Chain success at the random floor says how small the run is, not which variant of the method is better."
        if all(m - bound[FLOOR] <= 2 * se for m in means.values())
        else ""
    )
    return (
        f"{ordering(means, expected, whose=whose)} {chains} chains per agent and seed, {seeds} seed(s)"
        + (
            f": the standard error of one average length is up to {se:.2f}, so gaps below about {2 * se:.2f} "
            "are within chance."
            if se
            else "."
        )
        + (f" {versus_first(rows, expected, tasks)}" if len(expected) > 1 else "")
        + " On the same chains the scripted expert reaches "
        f"{bound[CEILING]:.2f} and the random agent {bound[FLOOR]:.2f}.{none}{solved}\n"
        + (f"\nWhat limits it: {LIMITS[scale]}{floor}\n" if limits else "")
    )
