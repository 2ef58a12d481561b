#!/usr/bin/env python3
"""How honest the stated sigma is on the real drive (issue 17), one configuration per row:
the normalised innovation squared against its dimension, the share of straight fast epochs
whose heading − GNSS course lies inside ±2σ, and the heading − course RMS (forward and
smoothed). The course is itself a measurement: "±2σ" is the heading's sigma alone, and
"±2σ with the course's" adds the course's own noise, the velocity noise the records show
(the report's `gnss.velocity_noise.measured_mps`, from their second differences) over the
speed.

    cargo build --release && target/refenv/bin/python scripts/consistency.py

(the refenv of docs/results.md; ~1 min). Each row is `dgkf process ../shared/data/drive_0708.mcap
--smooth --no-passthrough --config C --report R`; NIS and its dimension per update are read
from `/dgkf/innovation` (the dimension: the innovation's non-zero entries), the heading and
its sigma from `/dgkf/forward/heading` and `/dgkf/smoothed/heading`, interpolated at the GNSS epochs the shared tool uses
(speed > 5 m/s, course rate < 2°/s).
"""
import concurrent.futures, json, os, pathlib, subprocess, sys, tempfile

import numpy as np
from mcap.reader import make_reader

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import outage_sweep  # noqa: E402  (the drive, the binary, the course epochs)

STATED = "[gnss]\nvelocity_sigma_scale = 1.0\nposition_sigma_scale = 1.0\nvelocity_sigma_per_accel_s = 0.0\n"  # the receiver's sigmas as it states them
CASES = [
    ("defaults (no configuration)", ""),
    ("the gate off: `[imu] gate = false`", "[imu]\ngate = false\n"),
    ("no look-ahead (a rejection is final): `[imu] gate_look_ahead = 0`", "[imu]\ngate_look_ahead = 0\n"),
    ("no acceleration term: `[gnss] velocity_sigma_per_accel_s = 0`", "[gnss]\nvelocity_sigma_per_accel_s = 0.0\n"),
    ("the receiver's stated sigmas (scales 1, no acceleration term), gate off (before issue 17's matching)",
     STATED + "[imu]\ngate = false\n"),
    ("stated sigmas, gate off, no velocity lag (before issue 17)",
     STATED + "velocity_lag_s = 0.0\n[imu]\ngate = false\n"),
    ("velocity only: `[gnss] use_positions = false`", "[gnss]\nuse_positions = false\n"),
    ("`[gnss] position_sigma_floor_m = 0.05`", "[gnss]\nposition_sigma_floor_m = 0.05\n"),
    ("`[gnss] antenna_lever_arm_m = [0.5, 0.0, 0.0]`", "[gnss]\nantenna_lever_arm_m = [0.5, 0.0, 0.0]\n"),
    ("`[gnss] antenna_lever_arm_m = [-0.5, 0.0, 0.0]`", "[gnss]\nantenna_lever_arm_m = [-0.5, 0.0, 0.0]\n"),
    ("`[gnss] antenna_lever_arm_m = [0.0, 0.5, 0.0]`", "[gnss]\nantenna_lever_arm_m = [0.0, 0.5, 0.0]\n"),
    ("`[gnss] antenna_lever_arm_m = [0.0, -0.5, 0.0]`", "[gnss]\nantenna_lever_arm_m = [0.0, -0.5, 0.0]\n"),
]


def course():
    """GNSS stamps (ns), course (deg) and the straight fast selection, as the tool's."""
    from mcap_ros2.decoder import DecoderFactory
    t, ve, vn = [], [], []
    with open(outage_sweep.DRIVE, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, m in reader.iter_decoded_messages(topics=["/gnss/fix_velocity"],
                                                       log_time_order=True):
            t.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            ve.append(m.twist.twist.linear.x)
            vn.append(m.twist.twist.linear.y)
    t, ve, vn = np.array(t), np.array(ve), np.array(vn)
    c = np.degrees(np.arctan2(ve, vn)) % 360
    r = np.abs(((np.diff(c) + 180) % 360 - 180) / np.maximum(np.diff(t) * 1e-9, 1e-3))
    rate = np.full_like(c, 1e9)
    rate[1:-1] = np.maximum(r[:-1], r[1:])
    speed = np.hypot(ve, vn)
    return t, c, (speed > 5) & (rate < 2), speed


def row(case, reference):
    label, config = case
    t, c, sel, speed = reference
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        (tmp / "c.toml").write_text(config)
        out, rep = tmp / "out.mcap", tmp / "r.json"
        subprocess.run([outage_sweep.DGKF, "process", str(outage_sweep.DRIVE), "--smooth",
                        "--no-passthrough", "-o", str(out), "--config", str(tmp / "c.toml"),
                        "--report", str(rep)], check=True, capture_output=True)
        report = json.loads(rep.read_text())
        nis, dim, series = [], [], {"/dgkf/forward/heading": [], "/dgkf/smoothed/heading": []}
        with open(out, "rb") as f:
            for _, ch, m in make_reader(f).iter_messages(topics=["/dgkf/innovation", *series]):
                j = json.loads(m.data)
                ts = j["timestamp"]["sec"] * 10**9 + j["timestamp"]["nsec"]
                if ch.topic == "/dgkf/innovation":
                    nis.append(j["nis"])
                    dim.append(sum(1 for x in j["innovation"] if x != 0.0))
                else:
                    series[ch.topic].append((ts, j["heading_deg"], j["heading_sigma_deg"]))
    ratio = float(np.mean(nis) / np.mean(dim))
    course_noise_deg = np.degrees(report["gnss"]["velocity_noise"]["measured_mps"]
                                  / np.maximum(speed, 1e-3))
    # Updates with the course (the largest dimension: fast straight epochs) and without.
    nis, dim = np.array(nis), np.array(dim)
    medians = (float(np.median(nis[dim < dim.max()])), float(np.median(nis[dim == dim.max()])))
    figures = {}
    for topic, s in series.items():
        s = np.array(sorted(s))
        inside = sel & (t >= s[0, 0]) & (t <= s[-1, 0])
        h = np.interp(t[inside], s[:, 0], np.degrees(np.unwrap(np.radians(s[:, 1])))) % 360
        sig = np.interp(t[inside], s[:, 0], s[:, 2])
        e = (h - c[inside] + 180) % 360 - 180
        both = np.hypot(sig, course_noise_deg[inside])
        figures[topic] = (float(np.sqrt(np.mean(e**2))), float(np.mean(np.abs(e) <= 2 * sig)),
                          float(np.mean(np.abs(e) <= 2 * both)))
    return label, report["gnss"]["nis_mean"], float(np.mean(dim)), ratio, medians, figures


def main():
    reference = course()
    with concurrent.futures.ThreadPoolExecutor(os.cpu_count() or 2) as pool:
        rows = list(pool.map(lambda c: row(c, reference), CASES))
    print("| configuration | NIS mean | mean dimension | NIS / dimension | median NIS without / "
          "with the course | forward RMS | forward inside ±2σ / with the course's | "
          "smoothed RMS | smoothed inside ±2σ / with the course's |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, nis, dim, ratio, med, f in rows:
        fw, sm = f["/dgkf/forward/heading"], f["/dgkf/smoothed/heading"]
        print(f"| {label} | {nis:.2f} | {dim:.2f} | {ratio:.2f} | {med[0]:.2f} / {med[1]:.2f} "
              f"| {fw[0]:.3f}° | {fw[1]:.0%} / {fw[2]:.0%} | {sm[0]:.3f}° | {sm[1]:.0%} / {sm[2]:.0%} |")


if __name__ == "__main__":
    main()
