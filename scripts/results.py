#!/usr/bin/env python3
"""Rewrites the table in docs/results.md: the paper scenarios of data/scenarios/ × both
integrator truths × both models × ten seeds.

    cargo build --release && python3 scripts/results.py        (stdlib only; ~2 min on 2 cores)

For each run: `dgkf simulate --scenario S (+ integrator, device_model) --seed N --config-out`,
then `dgkf process --smooth --report` with that config; the report's `truth` metrics are
averaged over the seeds. The model is both the closed-loop device's filter and the one
`process` replays with.
"""
import concurrent.futures, json, os, pathlib, statistics, subprocess, sys, tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
DGKF = os.environ.get("DGKF", str(ROOT / "target" / "release" / "dgkf"))
SEEDS = range(1, 11)
SCENARIOS = ["paper-basic", "paper-compensated", "paper-drift-2degh", "paper-north", "paper-turns"]
TRUTHS = ["projection", "physical"]
MODELS = ["dg9", "dg9-consistent"]
# The seed's figures (DG heading error, mean over the last 50 s), arcmin.
PAPER = {"paper-basic": "6.7", "paper-compensated": "1.7", "paper-drift-2degh": "3",
         "paper-north": "~30", "paper-turns": "—"}
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def run(job):
    scenario, truth, model, seed = job
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        sc = tmp / "scenario.toml"
        text = (ROOT / "data" / "scenarios" / f"{scenario}.toml").read_text()
        sc.write_text(text + f'\nintegrator = "{truth}"\ndevice_model = "{model}"\n')
        log, cfg, out, rep = tmp / "log.mcap", tmp / "cfg.toml", tmp / "out.mcap", tmp / "r.json"
        subprocess.run([DGKF, "simulate", "--scenario", str(sc), "--seed", str(seed), "-o",
                        str(log), "--config-out", str(cfg)], check=True, capture_output=True)
        subprocess.run([DGKF, "process", str(log), "-o", str(out), "--config", str(cfg),
                        "--smooth", "--no-passthrough", "--report", str(rep)],
                       check=True, capture_output=True)
        return json.loads(rep.read_text())["truth"]


def cell(values):
    return f"{statistics.mean(values):.1f} ± {statistics.stdev(values):.1f}"


def main():
    cases = [(s, t, m) for s in SCENARIOS for t in TRUTHS for m in MODELS]
    jobs = [(s, t, m, seed) for (s, t, m) in cases for seed in SEEDS]
    with concurrent.futures.ThreadPoolExecutor(os.cpu_count() or 2) as pool:
        results = dict(zip(jobs, pool.map(run, jobs)))
    rows = []
    for (s, t, m) in cases:
        runs = [results[(s, t, m, seed)] for seed in SEEDS]
        get = lambda track, metric: [r[track][metric] for r in runs]
        rows.append(f"| `{s}` | {t} | {m} | {PAPER[s]} | "
                    f"{cell(get('raw', 'mean_abs_last_50s_arcmin'))} | "
                    f"{cell(get('forward', 'mean_abs_last_50s_arcmin'))} | "
                    f"{cell(get('smoothed', 'mean_abs_last_50s_arcmin'))} | "
                    f"{cell(get('forward', 'rms_arcmin'))} | "
                    f"{cell(get('smoothed', 'rms_arcmin'))} |")
        print(rows[-1], file=sys.stderr)
    table = "\n".join([
        BEGIN,
        f"Mean ± standard deviation over seeds {SEEDS.start}–{SEEDS.stop - 1}, arcmin "
        "(`python3 scripts/results.py`).",
        "",
        "| scenario | truth | model | paper | DG's own error, last 50 s | forward, last 50 s "
        "| smoothed, last 50 s | forward RMS | smoothed RMS |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        END,
    ])
    doc = ROOT / "docs" / "results.md"
    text = doc.read_text()
    a, b = text.index(BEGIN), text.index(END) + len(END)
    doc.write_text(text[:a] + table + text[b:])


if __name__ == "__main__":
    main()
