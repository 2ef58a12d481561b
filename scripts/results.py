#!/usr/bin/env python3
"""Rewrites the table in docs/results.md: every data/scenarios/*.toml × both models × SEEDS.

    cargo build --release && python3 scripts/results.py        (stdlib only; ~1 min)

For each run: `dgkf simulate --scenario S (+ device_model) --seed N --config-out` then
`dgkf process --smooth --report`, and the report's `truth` metrics are averaged over seeds.
"""
import json, os, pathlib, statistics, subprocess, sys, tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
DGKF = os.environ.get("DGKF", str(ROOT / "target" / "release" / "dgkf"))
SEEDS = range(1, 11)
MODELS = ["dg9", "dg9-consistent"]
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def run(scenario: pathlib.Path, model: str, seed: int, tmp: pathlib.Path) -> dict:
    sc = tmp / "scenario.toml"
    sc.write_text(scenario.read_text() + f'\ndevice_model = "{model}"\n')
    log, cfg, out, rep = tmp / "log.mcap", tmp / "cfg.toml", tmp / "out.mcap", tmp / "r.json"
    subprocess.run([DGKF, "simulate", "--scenario", str(sc), "--seed", str(seed), "-o", str(log),
                    "--config-out", str(cfg)], check=True, capture_output=True)
    subprocess.run([DGKF, "process", str(log), "-o", str(out), "--config", str(cfg), "--smooth",
                    "--no-passthrough", "--report", str(rep)], check=True, capture_output=True)
    return json.loads(rep.read_text())["truth"]


def cell(values):
    return f"{statistics.mean(values):.1f} ± {statistics.stdev(values):.1f}"


def main():
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        for scenario in sorted((ROOT / "data" / "scenarios").glob("*.toml")):
            for model in MODELS:
                runs = [run(scenario, model, s, tmp) for s in SEEDS]
                get = lambda track, m: [r[track][m] for r in runs]
                rows.append(f"| `{scenario.stem}` | {model} | "
                            f"{cell(get('raw', 'mean_abs_last_50s_arcmin'))} | "
                            f"{cell(get('forward', 'mean_abs_last_50s_arcmin'))} | "
                            f"{cell(get('smoothed', 'mean_abs_last_50s_arcmin'))} | "
                            f"{cell(get('forward', 'rms_arcmin'))} | "
                            f"{cell(get('smoothed', 'rms_arcmin'))} |")
                print(rows[-1], file=sys.stderr)
    table = "\n".join([
        BEGIN,
        f"Mean ± standard deviation over seeds {SEEDS.start}–{SEEDS.stop - 1}, arcmin. "
        "The model is both the closed-loop device's filter and the one `process` replays with.",
        "",
        "| scenario | model | DG's own error, last 50 s | forward, last 50 s | smoothed, last 50 s "
        "| forward RMS | smoothed RMS |",
        "|---|---|---|---|---|---|---|",
        *rows,
        END,
    ])
    doc = ROOT / "docs" / "results.md"
    text = doc.read_text()
    a, b = text.index(BEGIN), text.index(END) + len(END)
    doc.write_text(text[:a] + table + text[b:])


if __name__ == "__main__":
    main()
