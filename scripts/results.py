#!/usr/bin/env python3
"""Rewrites the tables in docs/results.md: the paper scenarios of data/scenarios/ × both
integrator truths × both models × ten seeds, and the same cases with the east channel
(dg9 vs dg15 on the projection truth, dg9-consistent vs dg15-consistent on the physical one).

    cargo build --release && python3 scripts/results.py        (stdlib only; ~4 min on 2 cores)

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
PAPER.update({f"{k}-east": v for k, v in PAPER.items()})
PAPER["north-south-speed-east"] = "—"
# (marker, cases): the paper table, then the east-channel table.
TABLES = [
    ("results", [(s, t, m) for s in SCENARIOS for t in TRUTHS for m in MODELS]),
    ("east", [(f"{s}-east", t, m) for s in SCENARIOS[:4]
              for (t, m) in [("projection", "dg9"), ("projection", "dg15"),
                             ("physical", "dg9-consistent"), ("physical", "dg15-consistent")]]
     + [("north-south-speed-east", "physical", m) for m in ["dg9-consistent", "dg15-consistent"]]),
]


def simulate_and_process(scenario, overrides, seed):
    """`dgkf simulate` data/scenarios/SCENARIO.toml with `overrides` (key -> TOML value text,
    replacing the file's own lines for those keys) and `--seed`, then `dgkf process --smooth`
    with the scenario's config: the report's `truth`."""
    text = (ROOT / "data" / "scenarios" / f"{scenario}.toml").read_text()
    keep = [l for l in text.splitlines() if not l.startswith(tuple(overrides))]
    keep += [f"{k} = {v}" for k, v in overrides.items()]
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        sc = tmp / "scenario.toml"
        sc.write_text("\n".join(keep) + "\n")
        log, cfg, out, rep = tmp / "log.mcap", tmp / "cfg.toml", tmp / "out.mcap", tmp / "r.json"
        subprocess.run([DGKF, "simulate", "--scenario", str(sc), "--seed", str(seed), "-o",
                        str(log), "--config-out", str(cfg)], check=True, capture_output=True)
        subprocess.run([DGKF, "process", str(log), "-o", str(out), "--config", str(cfg),
                        "--smooth", "--no-passthrough", "--report", str(rep)],
                       check=True, capture_output=True)
        return json.loads(rep.read_text())["truth"]


def run(job):
    scenario, truth, model, seed = job
    # The truth and model of this row replace the file's own.
    return simulate_and_process(
        scenario, {"integrator": f'"{truth}"', "device_model": f'"{model}"'}, seed)


def cell(values):
    return f"{statistics.mean(values):.1f} ± {statistics.stdev(values):.1f}"


def main():
    jobs = [(s, t, m, seed) for _, cases in TABLES for (s, t, m) in cases for seed in SEEDS]
    with concurrent.futures.ThreadPoolExecutor(os.cpu_count() or 2) as pool:
        results = dict(zip(jobs, pool.map(run, jobs)))
    doc = ROOT / "docs" / "results.md"
    text = doc.read_text()
    for marker, cases in TABLES:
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
        begin, end = f"<!-- {marker}:begin -->", f"<!-- {marker}:end -->"
        table = "\n".join([
            begin,
            f"Mean ± standard deviation over seeds {SEEDS.start}–{SEEDS.stop - 1}, arcmin "
            "(`python3 scripts/results.py`).",
            "",
            "| scenario | truth | model | paper | DG's own error, last 50 s | forward, last 50 s "
            "| smoothed, last 50 s | forward RMS | smoothed RMS |",
            "|---|---|---|---|---|---|---|---|---|",
            *rows,
            end,
        ])
        a, b = text.index(begin), text.index(end) + len(end)
        text = text[:a] + table + text[b:]
    doc.write_text(text)


if __name__ == "__main__":
    main()
