#!/usr/bin/env python3
"""Rewrites the figures of docs/vehicles.md: the simulated multirotor, fixed-wing and walker
(seeds 1-3) against their truth, the real copter flight against the autopilot's yaw (by
../shared/tools/heading_vs_reference.py) and the real drive against its GNSS course (by
../shared/tools/heading_vs_course.py), every run `dgkf process LOG --smooth` with no
configuration.

    cargo build --release && target/refenv/bin/python scripts/vehicle_figures.py

(needs the refenv of docs/results.md: numpy, mcap, mcap-ros2-support; ~1 min on 2 cores).
"""
import concurrent.futures, json, os, pathlib, re, subprocess, sys, tempfile

import numpy as np
from mcap.reader import make_reader

ROOT = pathlib.Path(__file__).resolve().parent.parent
DGKF = os.environ.get("DGKF", str(ROOT / "target" / "release" / "dgkf"))
SHARED = ROOT.parent / "shared"
DOC = ROOT / "docs" / "vehicles.md"
# (name in the table, --scenario): the built-ins, and the hover after a short manoeuvre.
VEHICLES = [("multirotor", "multirotor"), ("fixed-wing", "fixed-wing"), ("walker", "walker"),
            ("multirotor-hover", str(ROOT / "data" / "scenarios" / "multirotor-hover.toml"))]
SEEDS = [1, 2, 3]
FLIGHT = SHARED / "data" / "flight_copter_1018.mcap"
FLIGHT_REF = SHARED / "data" / "flight_copter_1018.reference.csv"
DRIVE = SHARED / "data" / "drive_0708.mcap"


def run(*args):
    p = subprocess.run([DGKF, *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"dgkf {' '.join(map(str, args))}: {p.stderr}")


def messages(path, topic):
    with open(path, "rb") as f:
        for _, _, m in make_reader(f).iter_messages(topics=[topic]):
            yield json.loads(m.data)


def stamp(m):
    return m["timestamp"]["sec"] + m["timestamp"]["nsec"] * 1e-9


def against_truth(out, topic):
    """(RMS deg, share inside ±3σ, epochs) of topic's heading against the passed-through truth."""
    truth = [(stamp(m), m["heading_deg"]) for m in messages(out, "/truth")]
    t = np.array([x for x, _ in truth])
    h = np.unwrap(np.radians([x for _, x in truth]))
    est = list(messages(out, topic))
    te = np.array([stamp(m) for m in est])
    ref = np.degrees(np.interp(te, t, h))
    e = (np.array([m["heading_deg"] for m in est]) - ref + 540.0) % 360.0 - 180.0
    s = np.array([m["heading_sigma_deg"] for m in est])
    return (float(np.sqrt(np.mean(e**2))), float(np.mean(np.abs(e) <= 3 * s)), len(e),
            float(s[-1]))


def vehicle(tmp, name, scenario, seed):
    log = tmp / f"{name}.{seed}.mcap"
    out = tmp / f"{name}.{seed}.out.mcap"
    rep = tmp / f"{name}.{seed}.json"
    run("simulate", "--scenario", scenario, "--seed", seed, "-o", log)
    run("process", log, "-o", out, "--smooth", "--report", rep)
    r = json.loads(rep.read_text())
    t0 = stamp(next(messages(out, "/truth")))
    return {
        "forward": against_truth(out, "/dgkf/forward/heading"),
        "smoothed": against_truth(out, "/dgkf/smoothed/heading"),
        "aligned_s": r["alignment"]["time_s"] - t0,
        "noise": r["imu_noise"],
        "latency_s": r["gnss"]["latency"]["latency_s"],
    }


def flight(tmp):
    out, rep = tmp / "flight.mcap", tmp / "flight.json"
    run("process", FLIGHT, "-o", out, "--smooth", "--report", rep)
    tool = SHARED / "tools" / "heading_vs_reference.py"
    p = subprocess.run([sys.executable, str(tool), str(out), str(FLIGHT_REF)],
                       capture_output=True, text=True, check=True)
    rows = {}
    for line in p.stdout.splitlines():
        m = re.match(r"(\S+)\s+heading\s+all: n=\s*\d+ RMS\s+([\d.]+).*speed>3: n=\s*\d+ RMS\s+([\d.]+)", line)
        if m:
            rows[m.group(1)] = (float(m.group(2)), float(m.group(3)))
    r = json.loads(rep.read_text())
    rest = r["rest_periods_s"]
    return {
        "forward": rows["/dgkf/forward/heading"],
        "smoothed": rows["/dgkf/smoothed/heading"],
        "after_takeoff_s": r["alignment"]["time_s"] - rest[0][1],
        "rest": rest[0][1] - rest[0][0],
        "noise": r["imu_noise"],
        "latency": r["gnss"]["latency"],
    }


def drive(tmp):
    """{(config label, outages?, topic): RMS deg} on the real drive."""
    rows = {}
    tool = SHARED / "tools" / "heading_vs_course.py"
    outages = ["--gnss-outage", "150:20", "--gnss-outage", "300:20", "--gnss-outage", "420:20"]
    for case, (label, toml) in enumerate(DRIVE_CASES):
        config = tmp / f"drive.{case}.toml"
        config.write_text(toml)
        for part, extra in [("all", []), ("outages", outages)]:
            out = tmp / f"drive.{case}.{part}.mcap"
            run("process", DRIVE, "-o", out, "--smooth", "--config", config, *extra)
            env = dict(os.environ)
            if part == "outages":
                env["WINDOWS"] = "150:20 300:20 420:20"
            for topic in ["forward", "smoothed"]:
                p = subprocess.run([sys.executable, str(tool), str(DRIVE), str(out),
                                    f"/dgkf/{topic}/heading"], capture_output=True, text=True,
                                   env=env)
                # The tool's exit status is its own pass/fail limit: only its figure counts.
                m = re.search(r"RMS ([\d.]+) deg", p.stdout)
                if not m:
                    raise SystemExit(f"{tool.name} on {label}: {p.stdout}{p.stderr}")
                rows[(label, part, topic)] = float(m.group(1))
    return rows


DRIVE_CASES = [
    ("defaults", ""),
    ("`[imu] course_aid = \"never\"`", "[imu]\ncourse_aid = \"never\"\n"),
    ("one gyro noise for all axes, `[imu] gyro_noise_deg_rt_h = [14.5, 14.5, 14.5]`",
     "[imu]\ngyro_noise_deg_rt_h = [14.5, 14.5, 14.5]\n"),
    ("the old noise defaults, `gyro_noise_deg_rt_h = [1.2, 1.2, 1.2]`, `accel_noise_mps_rt_h = 1.2`",
     "[imu]\ngyro_noise_deg_rt_h = [1.2, 1.2, 1.2]\naccel_noise_mps_rt_h = 1.2\n"),
    ("`[gnss] latency_s = 0.1` (estimated: 0)", "[gnss]\nlatency_s = 0.1\n"),
]


def main():
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
            sims = {(v, s): pool.submit(vehicle, tmp, v, sc, s) for v, sc in VEHICLES
                    for s in SEEDS}
            fl = pool.submit(flight, tmp)
            dr = pool.submit(drive, tmp)
            sims = {k: f.result() for k, f in sims.items()}
            fl, dr = fl.result(), dr.result()
    lines = ["Simulated vehicles (`dgkf simulate --scenario NAME --seed N`, then `dgkf process "
             "--smooth` with no configuration) against their truth, from the alignment on: "
             "heading RMS, the share of epochs inside the filter's own ±3σ and the smoothed heading's "
             "σ at the last epoch "
             "(`target/refenv/bin/python scripts/vehicle_figures.py`).", "",
             "| scenario | seed | aligned at | smoothed RMS | inside ±3σ | σ at the end | forward RMS | inside ±3σ | gyro noise used (x/y/z) | accel noise used |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for (v, s), r in sims.items():
        lines.append(
            f"| `{v}` | {s} | {r['aligned_s']:.1f} s | {r['smoothed'][0]:.2f}° | "
            f"{100 * r['smoothed'][1]:.0f} % | {r['smoothed'][3]:.2f}° | {r['forward'][0]:.2f}° | "
            f"{100 * r['forward'][1]:.0f} % | "
            f"{'/'.join(f'{g:.1f}' for g in r['noise']['gyro_noise_deg_rt_h'])}°/√h | "
            f"{r['noise']['accel_noise_mps_rt_h']:.1f} m/s/√h |")
    lines += ["| *issue 13 target* | | | *< 2° (walker < 5°; hover: none)* | *≥ 95 %* | | | *≥ 95 %* | | |",
              ""]
    lat = fl["latency"]
    lines += [
        "Real copter flight (`dgkf process ../shared/data/flight_copter_1018.mcap --smooth`, then "
        "`../shared/tools/heading_vs_reference.py OUT ../shared/data/flight_copter_1018.reference.csv`): "
        "heading − the autopilot's (magnetometer-aided) yaw, RMS.", "",
        "| | all epochs once aligned | above 3 m/s |", "|---|---|---|",
        f"| forward | {fl['forward'][0]:.2f}° | {fl['forward'][1]:.2f}° |",
        f"| smoothed | {fl['smoothed'][0]:.2f}° | {fl['smoothed'][1]:.2f}° |",
        "| *issue 13 target* | *smoothed < 8°* | *smoothed < 6.5°, forward < 10°* |", "",
        f"On the ground for {fl['rest']:.1f} s (the first rest period); heading acquired "
        f"{fl['after_takeoff_s']:.1f} s after it ended. Noise used: gyro (x/y/z) "
        f"{'/'.join(f'{g:.1f}' for g in fl['noise']['gyro_noise_deg_rt_h'])}°/√h, accelerometer "
        f"{fl['noise']['accel_noise_mps_rt_h']:.1f} m/s/√h; GNSS latency estimated "
        f"{lat['latency_s']:.2f} s (mean NIS by latency: "
        + ", ".join(f"{l:.2f} s → {n:.2f}" for l, n in lat["nis_by_latency"]) + ").", "",
        "Real drive (`dgkf process ../shared/data/drive_0708.mcap --smooth [--gnss-outage 150:20 "
        "--gnss-outage 300:20 --gnss-outage 420:20]`, then `../shared/tools/heading_vs_course.py`): "
        "heading − GNSS course on the straight fast epochs, RMS.", "",
        "| | forward | smoothed | forward, in outages | smoothed, in outages |", "|---|---|---|---|---|",
    ] + [
        f"| {label} | {dr[(label, 'all', 'forward')]:.3f}° | {dr[(label, 'all', 'smoothed')]:.3f}° | "
        f"{dr[(label, 'outages', 'forward')]:.3f}° | {dr[(label, 'outages', 'smoothed')]:.3f}° |"
        for label, _ in DRIVE_CASES
    ] + [
        "| *issue 13: no regression from* | *0.639°* | *0.224°* | *0.307°* | *0.261°* |",
    ]
    text = DOC.read_text()
    begin, end = "<!-- vehicles:begin -->\n", "<!-- vehicles:end -->"
    i, j = text.index(begin) + len(begin), text.index(end)
    DOC.write_text(text[:i] + "\n".join(lines) + "\n" + text[j:])
    print("\n".join(lines))


if __name__ == "__main__":
    main()
