#!/usr/bin/env python3
"""Heading sweep (issue 5): `paper-basic-east` turned to headings 0°, 15°, … 345° at fixed
cruise speed, for the four models — dg9 and dg15 on the seed's projection truth, dg9-consistent
and dg15-consistent on a physical integrator — five seeds each. Rewrites the table between
<!-- sweep:begin/end --> in docs/results.md and plots docs/img/heading-sweep.png.

    cargo build --release
    target/refenv/bin/python scripts/sweep.py        (needs matplotlib; ~4 min on 2 cores)
"""
import concurrent.futures, os, pathlib, statistics, sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))
from results import simulate_and_process  # noqa: E402  (one simulate+process for both scripts)
HEADINGS = list(range(0, 360, 15))
SEEDS = range(1, 6)
MODELS = [("projection", "dg9"), ("projection", "dg15"),
          ("physical", "dg9-consistent"), ("physical", "dg15-consistent")]


def run(job):
    heading, truth, model, seed = job
    t = simulate_and_process("paper-basic-east", {
        "heading_base_deg": f"{heading}.0",
        "integrator": f'"{truth}"',
        "device_model": f'"{model}"',
    }, seed)
    return t["forward"]["mean_abs_last_50s_arcmin"], t["smoothed"]["rms_arcmin"]


def main():
    jobs = [(h, t, m, s) for h in HEADINGS for (t, m) in MODELS for s in SEEDS]
    with concurrent.futures.ThreadPoolExecutor(os.cpu_count() or 2) as pool:
        res = dict(zip(jobs, pool.map(run, jobs)))
    mean = lambda h, t, m, k: statistics.mean(res[(h, t, m, s)][k] for s in SEEDS)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, k, title in [(axes[0], 0, "forward corrected heading error, last 50 s"),
                         (axes[1], 1, "smoothed corrected heading error, RMS over the run")]:
        for (t, m) in MODELS:
            ax.plot(HEADINGS, [mean(h, t, m, k) for h in HEADINGS], marker="o", ms=3,
                    label=f"{m} ({t} truth)")
        ax.set_yscale("log")
        ax.set_xlabel("heading, deg")
        ax.set_ylabel("arcmin, mean of seeds 1–5")
        ax.set_xticks(range(0, 361, 45))
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("paper-basic-east at every heading (start from rest, 20 m/s, 600 s)", fontsize=10)
    fig.tight_layout()
    img = ROOT / "docs" / "img" / "heading-sweep.png"
    img.parent.mkdir(exist_ok=True)
    fig.savefig(img, dpi=90)
    rows = [f"| {h} | " + " | ".join(f"{mean(h, t, m, 0):.1f}" for (t, m) in MODELS) + " |"
            for h in HEADINGS]
    begin, end = "<!-- sweep:begin -->", "<!-- sweep:end -->"
    table = "\n".join([
        begin,
        "Forward corrected heading error over the last 50 s, mean of seeds 1–5, arcmin "
        "(`target/refenv/bin/python scripts/sweep.py`).",
        "",
        "| heading, deg | " + " | ".join(f"{m} ({t})" for (t, m) in MODELS) + " |",
        "|---" * (len(MODELS) + 1) + "|",
        *rows,
        end,
    ])
    doc = ROOT / "docs" / "results.md"
    text = doc.read_text()
    a, b = text.index(begin), text.index(end) + len(end)
    doc.write_text(text[:a] + table + text[b:])
    print(img)


if __name__ == "__main__":
    main()
