#!/usr/bin/env python3
"""Rewrites the figures of docs/strapdown.md: the real drive (heading vs GNSS course, by the
shared tool) with the defaults, velocity only, three 20 s GNSS outages, and one setting changed
at a time; the simulated drive against its truth in both encodings.

    cargo build --release && target/refenv/bin/python scripts/strapdown_figures.py

(needs the refenv of docs/results.md: numpy, mcap, mcap-ros2-support; ~1 min on 2 cores).
Every real-drive figure is `../shared/tools/heading_vs_course.py` on `dgkf process
../shared/data/drive_0708.mcap --smooth [--config C] [--gnss-outage ...]`.
"""
import concurrent.futures, json, os, pathlib, re, subprocess, sys, tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
DGKF = os.environ.get("DGKF", str(ROOT / "target" / "release" / "dgkf"))
SHARED = ROOT.parent / "shared"
DRIVE = SHARED / "data" / "drive_0708.mcap"
TOOL = SHARED / "tools" / "heading_vs_course.py"
OUTAGES = ["150:20", "300:20", "420:20"]
# (label, config TOML): the defaults, then one change at a time.
CASES = [
    ("defaults (no configuration)", ""),
    ("velocity only: `[gnss] use_positions = false`", "[gnss]\nuse_positions = false\n"),
    ("`[imu] heading_sigma0_deg = 0.2` (default 0.3)", "[imu]\nheading_sigma0_deg = 0.2\n"),
    ("`[imu] heading_sigma0_deg = 0.5`", "[imu]\nheading_sigma0_deg = 0.5\n"),
    ("`[imu] accel_noise_mps_rt_h = 1.2` (measured from the log: 2.3)", "[imu]\naccel_noise_mps_rt_h = 1.2\n"),
    ("`[imu] accel_noise_mps_rt_h = 3.5`", "[imu]\naccel_noise_mps_rt_h = 3.5\n"),
    ("`[imu] course_aid = \"never\"` (default `auto`: on, on this drive)", "[imu]\ncourse_aid = \"never\"\n"),
    ("`[imu] alignment = \"course\"` (default `yaw-bank`)", "[imu]\nalignment = \"course\"\n"),
    ("`[imu] gyro_bias_walk_deg_h_rt_h = 5` (default 10)", "[imu]\ngyro_bias_walk_deg_h_rt_h = 5.0\n"),
    ("`[imu] gyro_bias_walk_deg_h_rt_h = 20`", "[imu]\ngyro_bias_walk_deg_h_rt_h = 20.0\n"),
    ("`[imu] tilt_sigma0_deg = 0.5` (default 0.1)", "[imu]\ntilt_sigma0_deg = 0.5\n"),
    ("`[gnss] time_offset_s = -0.05` (default 0)", "[gnss]\ntime_offset_s = -0.05\n"),
    ("`[gnss] time_offset_s = 0.05`", "[gnss]\ntime_offset_s = 0.05\n"),
    ("`[gnss] antenna_lever_arm_m = [0.0, 0.05, 0.0]` (the public filter's antenna offset)",
     "[gnss]\nantenna_lever_arm_m = [0.0, 0.05, 0.0]\n"),
    ("velocity only, `[gnss] time_offset_s = -0.05`",
     "[gnss]\nuse_positions = false\ntime_offset_s = -0.05\n"),
]


def tool(out, topic, windows=None):
    """(RMS deg, mean deg, epochs) from the shared tool's printed line."""
    env = dict(os.environ)
    if windows:
        env["WINDOWS"] = " ".join(windows)
    p = subprocess.run([sys.executable, str(TOOL), str(DRIVE), str(out), topic],
                       capture_output=True, text=True, env=env)
    m = re.search(r"(\d+) straight fast epochs.*mean ([-+\d.]+) deg, RMS ([\d.]+) deg", p.stdout)
    if not m:
        raise SystemExit(f"{TOOL.name} printed: {p.stdout}{p.stderr}")
    return float(m.group(3)), float(m.group(2)), int(m.group(1))


def real_drive(case):
    label, config = case
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        args = []
        if config:
            (tmp / "c.toml").write_text(config)
            args = ["--config", str(tmp / "c.toml")]
        full, cut = tmp / "full.mcap", tmp / "cut.mcap"
        subprocess.run([DGKF, "process", str(DRIVE), "--smooth", "-o", str(full), *args],
                       check=True, capture_output=True)
        outage_args = [a for w in OUTAGES for a in ("--gnss-outage", w)]
        subprocess.run([DGKF, "process", str(DRIVE), "--smooth", "-o", str(cut), *args,
                        *outage_args], check=True, capture_output=True)
        facts = alignment_facts(full) if not config else None
        return {
            "facts": facts,
            "forward": tool(full, "/dgkf/forward/heading"),
            "smoothed": tool(full, "/dgkf/smoothed/heading"),
            "outage_forward": tool(cut, "/dgkf/forward/heading", OUTAGES),
            "outage_smoothed": tool(cut, "/dgkf/smoothed/heading", OUTAGES),
        }


def alignment_facts(output):
    """What the drive's start looks like: the rest before GNSS first reports 0.2 m/s, the gyro
    scatter in its first 10 s of IMU samples (per sample and of 1 s means, IMU axes — what the
    simulated drive's gyro noise is modelled on), the course rate at the first record above
    5 m/s, and at the alignment (the output's first epoch) the course rate and smoothed
    heading − course."""
    import numpy as np
    from mcap.reader import make_reader
    ti, w, tg, ve, vn = read_drive()
    speed, course = np.hypot(ve, vn), np.degrees(np.arctan2(ve, vn))
    rest_end = tg[np.argmax(speed >= 0.2)]
    rest = np.degrees(w[ti < min(rest_end, ti[0] + 10.0)])
    per_sample = rest.std(axis=0)
    n = len(rest) // 100 * 100
    per_second = rest[:n].reshape(-1, 100, 3).mean(axis=1).std(axis=0)
    hs = {}
    with open(output, "rb") as f:
        for _, _, m in make_reader(f).iter_messages(topics=["/dgkf/smoothed/heading"]):
            j = json.loads(m.data)
            hs[j["timestamp"]["sec"] * 10**9 + j["timestamp"]["nsec"]] = j["heading_deg"]
    first_out = min(hs)
    rate = lambda k: abs((course[k] - course[k - 1] + 180) % 360 - 180) / (tg[k] - tg[k - 1])
    k5 = int(np.argmax(speed > 5.0))
    ka = int(np.argmin(abs(tg * 1e9 - first_out)))
    return {"rest_s": rest_end - tg[0], "per_sample": per_sample, "per_second": per_second,
            "first5": (tg[k5] - tg[0], rate(k5)),
            "aligned": (tg[ka] - tg[0], rate(ka), (hs[first_out] - course[ka] + 180) % 360 - 180)}


def simulated(name, seed=3):
    """RMS (report) and p95 (from the output) of forward and smoothed heading vs truth, arcmin."""
    from mcap.reader import make_reader
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        log, out, rep = tmp / "log.mcap", tmp / "out.mcap", tmp / "r.json"
        subprocess.run([DGKF, "simulate", "--scenario", name, "--seed", str(seed), "-o", str(log)],
                       check=True, capture_output=True)
        subprocess.run([DGKF, "process", str(log), "--smooth", "-o", str(out), "--report",
                        str(rep)], check=True, capture_output=True)
        truth = json.loads(rep.read_text())["truth"]
        series = {"/truth": [], "/dgkf/forward/heading": [], "/dgkf/smoothed/heading": []}
        with open(out, "rb") as f:
            for _, ch, m in make_reader(f).iter_messages(topics=list(series)):
                j = json.loads(m.data)
                series[ch.topic].append((j["timestamp"]["sec"] * 10**9 + j["timestamp"]["nsec"],
                                         j["heading_deg"]))
        tr = sorted(series["/truth"])
        p95 = {}
        for track in ("forward", "smoothed"):
            errs, k = [], 0
            for t, h in sorted(series[f"/dgkf/{track}/heading"]):
                while k + 1 < len(tr) and tr[k + 1][0] <= t:
                    k += 1
                errs.append(abs((h - tr[k][1] + 540) % 360 - 180) * 60)
            errs.sort()
            p95[track] = errs[len(errs) * 95 // 100]
        return {t: (truth[t]["rms_arcmin"], p95[t]) for t in ("forward", "smoothed")}


def read_drive():
    """The drive's IMU rates (IMU axes, rad/s) and GNSS velocities by header stamp:
    (t_imu, w[n, 3], t_gnss, v_east, v_north) as numpy arrays."""
    import numpy as np
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    ti, w, tg, ve, vn = [], [], [], [], []
    with open(DRIVE, "rb") as f:
        for _, ch, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/imu/data", "/gnss/fix_velocity"], log_time_order=True):
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if ch.topic == "/imu/data":
                a = msg.angular_velocity
                ti.append(t); w.append([a.x, a.y, a.z])
            else:
                tg.append(t); ve.append(msg.twist.twist.linear.x); vn.append(msg.twist.twist.linear.y)
    return tuple(map(np.array, (ti, w, tg, ve, vn)))


def course_lag_ms():
    """The lag (ms) at which the gyro's yaw rate best matches the GNSS course rate: both over
    ±0.25 s around each GNSS record above 3 m/s (course from /gnss/fix_velocity, yaw rate from
    /imu/data rotated by the README's base_from_imu and its at-rest mean removed). Positive:
    the course is late."""
    import numpy as np
    m_base = np.array([[-0.98866, -0.092586, 0.118231], [0.093239, -0.995644, 0.0],
                       [0.117716, 0.011024, 0.992986]])
    ti, w, tg, ve, vn = read_drive()
    wz = (w @ m_base.T)[:, 2]
    course = np.unwrap(np.arctan2(ve, vn))
    rate = -(course[2:] - course[:-2]) / (tg[2:] - tg[:-2])  # counter-clockwise, rad/s
    tm, fast = tg[1:-1], np.hypot(ve, vn)[1:-1] > 3.0
    angle = np.concatenate([[0.0], np.cumsum(wz[:-1] * np.diff(ti))])
    best = None
    for lag in np.arange(-0.2, 0.2001, 0.005):
        r = (np.interp(tm - lag + 0.25, ti, angle) - np.interp(tm - lag - 0.25, ti, angle)) / 0.5
        r -= np.median(r[~fast])
        rms = np.sqrt(np.mean((rate[fast] - r[fast]) ** 2))
        if best is None or rms < best[1]:
            best = (lag, rms)
    return round(best[0] * 1000)


def main():
    with concurrent.futures.ProcessPoolExecutor(max_workers=2) as pool:
        real = list(pool.map(real_drive, CASES))
        sims = list(pool.map(simulated, ["imu-drive", "imu-drive-ros"]))
    lag_ms = course_lag_ms()
    facts = real[0]["facts"]
    fmt3 = lambda v, d=2: "(" + ", ".join(f"{x:.{d}f}" for x in v) + ")"
    rows = []
    for (label, _), r in zip(CASES, real):
        f, s, of, os_ = r["forward"], r["smoothed"], r["outage_forward"], r["outage_smoothed"]
        rows.append(f"| {label} | {f[0]:.3f}° ({f[1]:+.2f}) | {s[0]:.3f}° ({s[1]:+.2f}) | "
                    f"{of[0]:.3f}° | {os_[0]:.3f}° |")
        print(rows[-1], file=sys.stderr)
    n, n_out = real[0]["forward"][2], real[0]["outage_forward"][2]
    sim_rows = [f"| {name} | {s['forward'][0]:.1f}′ | {s['forward'][1]:.1f}′ | "
                f"{s['smoothed'][0]:.1f}′ | {s['smoothed'][1]:.1f}′ |"
                for name, s in zip(["native JSON (`imu-drive`)", "ROS 2 CDR (`imu-drive-ros`)"], sims)]
    block = "\n".join([
        "<!-- strapdown:begin -->",
        f"Heading − GNSS course on the {n} straight fast epochs (RMS, mean in brackets), and on "
        f"the {n_out} of them inside three 20 s GNSS outages at {', '.join(w.split(':')[0] for w in OUTAGES)} s "
        "(`target/refenv/bin/python scripts/strapdown_figures.py`).",
        "",
        "| configuration | forward | smoothed | forward, in outages | smoothed, in outages |",
        "|---|---|---|---|---|",
        *rows,
        "| *issue 6 target* | *< 0.75°* | *< 0.6°* | — | *< 0.6°* |",
        "| *the public Python filter* | *0.73°* | *worse than its forward* | — | *0.46°* |",
        "",
        f"Timing check: the GNSS course rate matches the gyro's yaw rate best with the course "
        f"{lag_ms:+d} ms late (`course_lag_ms` in the script).",
        "",
        f"The start (`alignment_facts`): at rest for the first {facts['rest_s']:.1f} s; gyro scatter "
        f"in its first 10 s per sample {fmt3(facts['per_sample'])} deg/s, of 1 s means "
        f"{fmt3(facts['per_second'], 4)} deg/s (IMU axes). Speed first above 5 m/s at "
        f"{facts['first5'][0]:.2f} s, in a turn of {facts['first5'][1]:.0f}°/s; aligned at "
        f"{facts['aligned'][0]:.2f} s (course rate {facts['aligned'][1]:.1f}°/s), where the "
        f"smoothed heading − course is {facts['aligned'][2]:+.2f}°.",
        "",
        "Simulated drive (seed 3) against the truth, arcmin:",
        "",
        "| encoding | forward RMS | forward p95 | smoothed RMS | smoothed p95 |",
        "|---|---|---|---|---|",
        *sim_rows,
        "<!-- strapdown:end -->",
    ])
    doc = ROOT / "docs" / "strapdown.md"
    text = doc.read_text()
    a, b = text.index("<!-- strapdown:begin -->"), text.index("<!-- strapdown:end -->")
    doc.write_text(text[:a] + block + text[b + len("<!-- strapdown:end -->"):])


if __name__ == "__main__":
    main()
