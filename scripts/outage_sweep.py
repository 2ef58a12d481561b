#!/usr/bin/env python3
"""The outage sweep of docs/strapdown.md (issue 17): the real drive with a 20 s GNSS outage
(every GNSS record dropped) starting every 10 s from the first straight fast epoch to the end;
per window, the forward and smoothed heading − GNSS course RMS over the straight fast epochs
inside it, by the shared tool.

    cargo build --release && target/refenv/bin/python scripts/outage_sweep.py

(needs the refenv of docs/results.md plus matplotlib; ~2 min on 2 cores). Every figure is
`../shared/tools/heading_vs_course.py` with `WINDOWS=START:20` on the output of
`dgkf process ../shared/data/drive_0708.mcap --smooth --no-passthrough --gnss-outage START:20`.
Rewrites the table between the `outage-sweep` markers of docs/strapdown.md and
docs/img/outage-sweep.png; `--print` only prints the table. `CONFIG=FILE` adds `--config FILE`.
"""
import concurrent.futures, os, pathlib, re, subprocess, sys, tempfile

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

ROOT = pathlib.Path(__file__).resolve().parent.parent
DGKF = os.environ.get("DGKF", str(ROOT / "target" / "release" / "dgkf"))
SHARED = ROOT.parent / "shared"
DRIVE = SHARED / "data" / "drive_0708.mcap"
TOOL = SHARED / "tools" / "heading_vs_course.py"
DOC = ROOT / "docs" / "strapdown.md"
PNG = ROOT / "docs" / "img" / "outage-sweep.png"
LENGTH_S, EVERY_S = 20, 10
# The targets: forward mean, forward worst, smoothed mean, smoothed worst (deg).
TARGETS = (0.45, 0.8, 0.25, 0.5)
MIN_EPOCHS = 5


def course_epochs():
    """GNSS stamps (s from the first) of the straight fast epochs, as the tool selects them
    (speed > 5 m/s, course rate < 2°/s over ±1 epoch), and the last stamp."""
    t, ve, vn = [], [], []
    with open(DRIVE, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=["/gnss/fix_velocity"],
                                                         log_time_order=True):
            st = msg.header.stamp
            t.append(st.sec + st.nanosec * 1e-9)
            ve.append(msg.twist.twist.linear.x)
            vn.append(msg.twist.twist.linear.y)
    t, ve, vn = map(np.array, (t, ve, vn))
    course = np.degrees(np.arctan2(ve, vn)) % 360
    d = (np.diff(course) + 180) % 360 - 180
    r = np.abs(d / np.maximum(np.diff(t), 1e-3))
    rate = np.full_like(course, 1e9)
    rate[1:-1] = np.maximum(r[:-1], r[1:])
    sel = (np.hypot(ve, vn) > 5) & (rate < 2)
    return (t - t[0])[sel], t[-1] - t[0]


def tool(out, topic, start):
    """(RMS deg, epochs) inside the window from the shared tool's printed line."""
    env = dict(os.environ, WINDOWS=f"{start}:{LENGTH_S}")
    p = subprocess.run([sys.executable, str(TOOL), str(DRIVE), str(out), topic],
                       capture_output=True, text=True, env=env)
    m = re.search(r"(\d+) straight fast epochs.*RMS ([\d.]+) deg", p.stdout)
    if not m:
        raise SystemExit(f"{TOOL.name} printed: {p.stdout}{p.stderr}")
    return float(m.group(2)), int(m.group(1))


def epochs_word(n):
    return f"{n} epoch" if n == 1 else f"{n} epochs"


def window(start):
    config = ["--config", os.environ["CONFIG"]] if os.environ.get("CONFIG") else []
    with tempfile.TemporaryDirectory() as d:
        out = pathlib.Path(d) / "out.mcap"
        subprocess.run([DGKF, "process", str(DRIVE), "--smooth", "--no-passthrough", "-o",
                        str(out), "--gnss-outage", f"{start}:{LENGTH_S}", *config],
                       check=True, capture_output=True)
        fwd, n = tool(out, "/dgkf/forward/heading", start)
        smo, _ = tool(out, "/dgkf/smoothed/heading", start)
        return start, n, fwd, smo


def main():
    epochs, end = course_epochs()
    first = float(np.floor(epochs[0]))
    starts = [int(first + k * EVERY_S) for k in range(int((end - LENGTH_S - first) // EVERY_S) + 1)]
    inside = {s: int(((epochs >= s) & (epochs < s + LENGTH_S)).sum()) for s in starts}
    with concurrent.futures.ThreadPoolExecutor(os.cpu_count() or 2) as pool:
        scored_rows = dict((r[0], r) for r in pool.map(window, [s for s in starts if inside[s]]))
    rows = [scored_rows.get(s, (s, 0, None, None)) for s in starts]
    scored = [r for r in rows if r[1] > 0]
    fwd = np.array([r[2] for r in scored])
    smo = np.array([r[3] for r in scored])
    worst_f, worst_s = scored[int(np.argmax(fwd))], scored[int(np.argmax(smo))]
    # A window with one or two straight fast epochs is those epochs' course, not an RMS.
    full = [r for r in scored if r[1] >= MIN_EPOCHS]
    full_f = max(full, key=lambda r: r[2])
    full_s = max(full, key=lambda r: r[3])
    lines = [
        f"{len(rows)} windows of {LENGTH_S} s, one every {EVERY_S} s from {starts[0]} s (the first "
        f"straight fast epoch) to {starts[-1]} s, {len(scored)} with straight fast epochs inside "
        "(`target/refenv/bin/python scripts/outage_sweep.py`). Heading − GNSS course RMS inside "
        "each window:",
        "",
        "| | forward | smoothed |",
        "|---|---|---|",
        f"| mean over the windows | {fwd.mean():.3f}° | {smo.mean():.3f}° |",
        f"| worst window | {fwd.max():.3f}° (at {worst_f[0]} s: {epochs_word(worst_f[1])}) "
        f"| {smo.max():.3f}° (at {worst_s[0]} s: {epochs_word(worst_s[1])}) |",
        f"| worst of the {len(full)} windows with ≥ {MIN_EPOCHS} epochs | {full_f[2]:.3f}° (at {full_f[0]} s) "
        f"| {full_s[3]:.3f}° (at {full_s[0]} s) |",
        f"| *issue 17 target* | *< {TARGETS[0]}°, worst < {TARGETS[1]}°* "
        f"| *< {TARGETS[2]}°, worst < {TARGETS[3]}°* |",
        "",
        "<details><summary>Every window</summary>",
        "",
        "| start, s | straight fast epochs | forward | smoothed |",
        "|---|---|---|---|",
    ]
    lines += [f"| {s} | {n} | {f:.3f}° | {m:.3f}° |" if n else f"| {s} | 0 | — | — |"
              for s, n, f, m in rows]
    lines += ["", "</details>", "", "![outage sweep](img/outage-sweep.png)"]
    table = "\n".join(lines)
    if "--print" in sys.argv:
        print(table)
        return
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=110)
    xs = [r[0] for r in scored]
    ax.plot(xs, fwd, "o-", label="forward")
    ax.plot(xs, smo, "s-", label="smoothed")
    ax.set_xlabel(f"outage start, s from the first GNSS record ({LENGTH_S} s each)")
    ax.set_ylabel("heading − course RMS, °")
    ax.set_title("Real drive: heading inside a 20 s GNSS outage")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(PNG)
    text = DOC.read_text()
    new, n = re.subn(r"(<!-- outage-sweep:begin -->\n)(?:.*?\n)?(<!-- outage-sweep:end -->)",
                     lambda m: m.group(1) + table + "\n" + m.group(2), text, flags=re.S)
    if n != 1:
        raise SystemExit(f"no outage-sweep markers in {DOC}")
    DOC.write_text(new)
    print(table)


if __name__ == "__main__":
    main()
