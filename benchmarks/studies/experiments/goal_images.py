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

import lab
import tables

PAPER = {"with progress": (19.12, 0.730), "w/o progress": (18.82, 0.721)}
COPY = tables.COPY


def main() -> None:
    x = lab.Lab("goal_images", lab.parse_args(__doc__))
    held: dict[str, list[dict]] = {k: [] for k in [*PAPER, COPY]}
    on_d: dict[str, list[dict]] = {k: [] for k in [*PAPER, COPY]}
    sizes = {}
    for seed in x.seeds:
        full, test = x.data("full", seed), x.data("test", seed)
        sizes[seed] = {"train (A-C)": x.sizes(full), "test (D)": x.sizes(test)}
        for label, progress in (("with progress", True), ("w/o progress", False)):
            goalgen = x.goalgen(full, seed, progress=progress)
            held[label].append(x.goal_images(goalgen, full, "heldout", seed, name=label))
            on_d[label].append(x.goal_images(goalgen, test, "all", seed, name=label))
        # goalgen: either run serves, only its image size and goal offset are used
        held[COPY].append(x.copy_current(goalgen, full, "heldout", seed))
        on_d[COPY].append(x.copy_current(goalgen, test, "all", seed))
    sections = []
    for title, rows in (("Held-out episodes of A-C", held), ("Variant D (never trained on)", on_d)):
        sections.append(
            tables.markdown_table(title, tables.GOAL_HEADERS, tables.goal_rows(rows)).replace("# ", "## ", 1)
        )
    paper = ", ".join(f"{k} PSNR {p:.2f} / SSIM {s:.3f}" for k, (p, s) in PAPER.items())
    reading = []
    for where, rows in (("held-out A-C", held), ("D", on_d)):
        for region, metric in (("full", "psnr"), ("full", "ssim"), ("changed", "psnr")):
            values = {k: tables.mean_sd([e["generated"][region][metric] for e in rows[k]])[0] for k in PAPER}
            what = f"{metric.upper()}{', changed region' if region == 'changed' else ''}"
            reading.append(f"{what} on {where}: {tables.ordering(values, list(PAPER), digits=3)}")
        reading.append(f"Paired on {where}, {tables.paired(rows, *PAPER)}.")
        reading.append(f"Against the reference on {where}: {tables.versus_copy(rows)}")
    x.write(
        "Table II: goal images with and without progress",
        [
            *sections,
            f"Paper (CALVIN): {paper}.\n",
            "## Reading\n",
            "\n".join(f"- {r}" for r in reading) + "\n",
            "What limits it: " + x.goal_limits() + "\n",
        ],
        {"data": sizes, "paper_psnr_ssim": PAPER, "results": {"heldout": held, "D": on_d}},
    )


if __name__ == "__main__":
    main()
