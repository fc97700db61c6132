"""The paper's Table II on our benchmark: goal images generated with and without the progress
sentence in the prompt, scored by MSE, PSNR and SSIM against the true frame N steps ahead, on the
full frame and on the region where the scene changes.

    MUJOCO_GL=egl python benchmarks/studies/experiments/goal_images.py --scale tiny [--seeds N] [--work DIR]

Per seed: expert demonstrations of A-C and of the held-out variant D (`grmg data generate`), two goal
generators on the A-C data (`grmg train goalgen`, with and without `--no-progress`; the same runs the
ablations experiment uses when --work is shared), each scored with `grmg eval --goal-images` on the
held-out episodes of the A-C folder and on every D episode. The prompt's progress is the true one
(its bin), as in training. Writes benchmarks/results/experiments/goal_images.{json,md}.
"""

from __future__ import annotations

import functools

import lab
import tables

PAPER = {"with progress": (19.12, 0.730), "w/o progress": (18.82, 0.721)}
COPY = tables.COPY
WHERE = ("Held-out episodes of A-C", "Variant D (never trained on)")


def scores(x: lab.Lab, label: str, seed: int) -> tuple[dict, dict]:
    """A row's scores on `seed`'s held-out A-C episodes and on its D episodes. The copy row reads them
    from the with-progress generator's evaluation, which scores copying on exactly the frames it
    scores the generator on (only the generator's image size and goal offset matter to it)."""
    full, test = x.data("full", seed), x.data("test", seed)
    goalgen = x.goalgen(full, seed, progress=label != "w/o progress")
    if label == COPY:
        return x.copy_current(goalgen, full, "heldout", seed), x.copy_current(goalgen, test, "all", seed)
    return (
        x.goal_images(goalgen, full, "heldout", seed, name=label),
        x.goal_images(goalgen, test, "all", seed, name=label),
    )


def reading(rows: dict[str, list[dict]], where: str) -> list[str]:
    """The sentences comparing the rows of one table that every seed has run."""
    out = []
    if all(k in rows for k in PAPER):
        for region, metric in (("full", "psnr"), ("full", "ssim"), ("changed", "psnr")):
            values = {k: tables.mean_sd([e["generated"][region][metric] for e in rows[k]])[0] for k in PAPER}
            what = f"{metric.upper()}{', changed region' if region == 'changed' else ''}"
            out.append(f"{what} on {where}: {tables.ordering(values, list(PAPER), digits=3)}")
        out.append(f"Paired on {where}, {tables.paired(rows, *PAPER)}.")
    if COPY in rows and len(rows) > 1:
        out.append(f"Against the reference on {where}: {tables.versus_copy(rows)}")
    return out


def main() -> None:
    x = lab.Lab("goal_images", lab.parse_args(__doc__))
    scored: tuple[dict[str, list[dict]], ...] = ({k: [] for k in [*PAPER, COPY]}, {k: [] for k in [*PAPER, COPY]})
    sizes = {}
    for seed in x.seeds:
        for label in x.rows([*PAPER, COPY], seed):
            if done := x.row(label, seed, scores, x, label, seed):
                for table, report in zip(scored, done, strict=True):
                    table[label].append(report)
        if x.only is None:
            parts = {"train (A-C)": "full", "test (D)": "test"}
            sizes[seed] = x.sizes_made({name: functools.partial(x.data, part, seed) for name, part in parts.items()})
    held, on_d = (x.complete(t) for t in scored)
    later = dict(zip(("heldout", "D"), (x.partial(t) for t in scored), strict=True))
    paper = ", ".join(f"{k} PSNR {p:.2f} / SSIM {s:.3f}" for k, (p, s) in PAPER.items())
    said = [*reading(held, "held-out A-C"), *reading(on_d, "D")]
    partial = [
        tables.goal_table(f"{title}, {lab.LATER}", rows)
        for title, rows in zip(WHERE, later.values(), strict=True)
        if rows
    ]
    x.write(
        "Table II: goal images with and without progress",
        [
            *(tables.goal_table(title, rows) for title, rows in zip(WHERE, (held, on_d), strict=True) if rows),
            f"Paper (CALVIN): {paper}.\n",
            "## Reading\n",
            tables.bullets(said),
            "What limits it: " + x.goal_limits() + "\n",
            *([*partial, lab.NOT_COMPARED] if partial else []),
        ],
        {
            "data": sizes,
            "paper_psnr_ssim": PAPER,
            "results": {"heldout": held, "D": on_d},
            **({"partial_results": later} if partial else {}),
        },
    )


if __name__ == "__main__":
    main()
