#!/usr/bin/env python3
"""The updates a chi-square gate rejects on the real drive (issue 17): `dgkf process` with
`[imu] gate = true`, then, per rejected update, its time (from the first epoch), NIS against
the gate's threshold, the speed and turn rate there (from /dgkf/location), and the innovation
(velocity north/east m/s, position north/east m; zero rate and course when measured).

    cargo build --release && target/refenv/bin/python scripts/gate_rejections.py

(DGKF= picks another binary.)
"""
import json, os, pathlib, subprocess, sys, tempfile

import numpy as np
from mcap.reader import make_reader

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import outage_sweep  # noqa: E402  (the drive and the binary)


def main():
    with tempfile.TemporaryDirectory() as d:
        d = pathlib.Path(d)
        (d / "c.toml").write_text("[imu]\ngate = true\n")
        run = subprocess.run([outage_sweep.DGKF, "process", str(outage_sweep.DRIVE), "--no-passthrough",
                              "-o", str(d / "o.mcap"), "--config", str(d / "c.toml")],
                             check=True, capture_output=True, text=True)
        print(run.stderr.strip().splitlines()[-1])
        inn, loc = [], {}
        with open(d / "o.mcap", "rb") as f:
            for _, ch, m in make_reader(f).iter_messages(topics=["/dgkf/innovation", "/dgkf/location"]):
                j = json.loads(m.data)
                t = j["timestamp"]["sec"] * 10**9 + j["timestamp"]["nsec"]
                if ch.topic == "/dgkf/innovation":
                    inn.append((t, j))
                else:
                    loc[t] = j
    t0 = inn[0][0]
    lt = np.array(sorted(loc))
    heading = np.unwrap(np.array([loc[t]["heading"] for t in lt]))
    print("| t, s | NIS | gate | speed, m/s | turn rate, °/s | innovation |")
    print("|---|---|---|---|---|---|")
    for t, j in inn:
        if not j["rejected"]:
            continue
        i = int(np.searchsorted(lt, t))
        a, b = max(i - 2, 0), min(i + 2, len(lt) - 1)
        rate = np.degrees((heading[b] - heading[a]) / ((lt[b] - lt[a]) * 1e-9))
        v = loc.get(t, {}).get("velocity", {"x": float("nan"), "y": float("nan")})
        comps = ", ".join(f"{x:+.3f}" for x in j["innovation"] if x != 0.0)
        print(f"| {(t - t0) * 1e-9:.2f} | {j['nis']:.1f} | {j['gate_nis']:.1f} | "
              f"{np.hypot(v['x'], v['y']):.2f} | {rate:+.1f} | {comps} |")


if __name__ == "__main__":
    main()
