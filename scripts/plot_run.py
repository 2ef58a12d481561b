#!/usr/bin/env python3
"""Plots one simulated run: the DG's own heading error (raw) and the forward / smoothed
corrected heading errors against truth, with the filter's ±1σ, for two cases of the paper
scenario: the seed's model on the seed's projection truth, and the consistent model on a
physical integrator's truth. Writes docs/img/paper-basic-seed1.png.

    cargo build --release
    python3 -m venv target/plotenv && target/plotenv/bin/pip install mcap matplotlib
    target/plotenv/bin/python scripts/plot_run.py [SCENARIO] [SEED]
"""
import json, os, pathlib, subprocess, sys, tempfile

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from mcap.reader import make_reader

ROOT = pathlib.Path(__file__).resolve().parent.parent
DGKF = os.environ.get("DGKF", str(ROOT / "target" / "release" / "dgkf"))


def wrap_arcmin(d_deg):
    return ((d_deg + 180.0) % 360.0 - 180.0) * 60.0


def channels(path):
    out = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def run(scenario, seed, truth, model, tmp):
    sc = tmp / f"{truth}-{model}.toml"
    base = ROOT / "data" / "scenarios" / f"{scenario}.toml"
    sc.write_text(base.read_text() + f'\nintegrator = "{truth}"\ndevice_model = "{model}"\n')
    log, cfg, out = tmp / "log.mcap", tmp / "cfg.toml", tmp / "out.mcap"
    subprocess.run([DGKF, "simulate", "--scenario", str(sc), "--seed", str(seed), "-o", str(log),
                    "--config-out", str(cfg)], check=True, capture_output=True)
    subprocess.run([DGKF, "process", str(log), "-o", str(out), "--config", str(cfg), "--smooth"],
                   check=True, capture_output=True)
    ch = channels(out)
    t_ns = lambda m: m["timestamp"]["sec"] * 1_000_000_000 + m["timestamp"]["nsec"]
    truth_at = {t_ns(m): m["heading_deg"] for m in ch["/truth"]}
    t0 = min(truth_at) / 1e9
    series = {}
    for track in ["forward", "smoothed"]:
        rows = [m for m in ch[f"/dgkf/{track}/heading"] if t_ns(m) in truth_at]
        series[track] = (
            [t_ns(m) / 1e9 - t0 for m in rows],
            [wrap_arcmin(m["heading_deg"] - truth_at[t_ns(m)]) for m in rows],
            [m["heading_sigma_deg"] * 60.0 for m in rows],
            [wrap_arcmin(m["raw_heading_deg"] - truth_at[t_ns(m)]) for m in rows],
        )
    return series


def main():
    scenario = sys.argv[1] if len(sys.argv) > 1 else "paper-basic"
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    cases = [("projection", "dg9"), ("physical", "dg9-consistent"), ("physical", "dg9")]
    fig, axes = plt.subplots(len(cases), 1, figsize=(10, 3.2 * len(cases)), sharex=True)
    with tempfile.TemporaryDirectory() as d:
        for ax, (truth, model) in zip(axes, cases):
            s = run(scenario, seed, truth, model, pathlib.Path(d))
            t, err, sig, raw = s["forward"]
            ts, errs, sigs, _ = s["smoothed"]
            ax.plot(t, raw, color="0.6", lw=1, label="DG's own error (raw)")
            ax.fill_between(t, [-x for x in sig], sig, color="tab:blue", alpha=0.15, lw=0)
            ax.plot(t, err, color="tab:blue", lw=1, label="forward corrected (±1σ shaded)")
            ax.fill_between(ts, [-x for x in sigs], sigs, color="tab:red", alpha=0.15, lw=0)
            ax.plot(ts, errs, color="tab:red", lw=1, label="smoothed corrected (±1σ shaded)")
            ax.axhline(0, color="k", lw=0.5)
            ax.set_ylabel("heading error, arcmin")
            ax.set_title(f"{scenario}, seed {seed}: {truth} truth, model {model}", fontsize=10)
            bound = max(3 * max(sig[len(sig) // 10:]), max(abs(x) for x in raw[len(raw) // 10:]))
            ax.set_ylim(-1.2 * bound, 1.2 * bound)
            ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time since the first record, s")
    fig.tight_layout()
    out = ROOT / "docs" / "img" / f"{scenario}-seed{seed}.png"
    out.parent.mkdir(exist_ok=True)
    fig.savefig(out, dpi=90)
    print(out)


if __name__ == "__main__":
    main()
