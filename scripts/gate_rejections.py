#!/usr/bin/env python3
"""The updates the chi-square gate rejects on the real drive (issue 17): `dgkf process` with no
configuration (the gate is on for IMU logs), then, per rejected update, its time (from the first epoch), NIS against
the gate's threshold, the speed and turn rate there (from /dgkf/location), and the innovation
(velocity north/east m/s, position north/east m; zero rate and course when measured), and
how far the record's velocity is off its neighbours' (|v_k − (v_k−1 + v_k+1)/2| over the white
noise that difference has, sqrt(1.5) × the report's `gnss.velocity_noise.measured_mps`): a
record well off its neighbours is a jump in the receiver's velocity, or in the vehicle's (a jerk
the IMU saw too). The test that decides is in the next columns: the NIS of the next two
updates this run's gate passed after the record (not one taken with no gate: after two rejected
in a row, at rest), with the record rejected (this run) and with it used (a second run with the
gate off and this run's GNSS noise fixed: `[gnss] velocity_sigma_scale`,
`velocity_sigma_per_accel_s`, `position_sigma_scale` from its report). Rejections with fewer
than AFTER such updates between them are judged together, as the second run uses them all (and
as the run's look-ahead gate, `[imu] gate_look_ahead`, judges them). A record that makes the
following updates worse when used is an outlier; one that makes them better agreed with what
came after it — or shares an error with the records after it (a receiver error lasting several
records would look the same); within TIE of each other the updates cannot tell. The last
column is what the run did.

    cargo build --release && target/refenv/bin/python scripts/gate_rejections.py

(DGKF= picks another binary.)
"""
import json, os, pathlib, subprocess, sys, tempfile

import numpy as np
from mcap.reader import make_reader

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import outage_sweep  # noqa: E402  (the drive and the binary)

AFTER = 2  # a group of rejections is judged by the next AFTER updates the gate passed after it
TIE = 0.1  # NIS sums within this share of the smaller: the updates cannot tell


def main():
    with tempfile.TemporaryDirectory() as d:
        d = pathlib.Path(d)
        run = subprocess.run([outage_sweep.DGKF, "process", str(outage_sweep.DRIVE), "--no-passthrough",
                              "-o", str(d / "o.mcap"), "--report", str(d / "r.json")],
                             check=True, capture_output=True, text=True)
        print(run.stderr.strip().splitlines()[-1])
        gnss = json.loads((d / "r.json").read_text())["gnss"]
        noise = gnss["velocity_noise"]["measured_mps"]
        (d / "used.toml").write_text(
            "[gnss]\n"
            f"velocity_sigma_scale = {gnss['velocity_noise']['sigma_scale']!r}\n"
            f"velocity_sigma_per_accel_s = {gnss['velocity_noise']['sigma_per_accel_s']!r}\n"
            f"position_sigma_scale = {gnss['position_noise']['sigma_scale']!r}\n"
            "[imu]\ngate = false\n")
        subprocess.run([outage_sweep.DGKF, "process", str(outage_sweep.DRIVE), "--no-passthrough",
                        "--config", str(d / "used.toml"), "-o", str(d / "used.mcap")],
                       check=True, capture_output=True, text=True)
        inn, loc = [], {}
        with open(d / "o.mcap", "rb") as f:
            for _, ch, m in make_reader(f).iter_messages(topics=["/dgkf/innovation", "/dgkf/location"]):
                j = json.loads(m.data)
                t = j["timestamp"]["sec"] * 10**9 + j["timestamp"]["nsec"]
                if ch.topic == "/dgkf/innovation":
                    inn.append((t, j))
                else:
                    loc[t] = j
        used = {}
        with open(d / "used.mcap", "rb") as f:
            for _, _, m in make_reader(f).iter_messages(topics=["/dgkf/innovation"]):
                j = json.loads(m.data)
                used[j["timestamp"]["sec"] * 10**9 + j["timestamp"]["nsec"]] = j["nis"]
    from consistency import course  # noqa: E402  (the records, as the tool reads them)
    from mcap_ros2.decoder import DecoderFactory
    rt, rv = [], []
    with open(outage_sweep.DRIVE, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, m in reader.iter_decoded_messages(topics=["/gnss/fix_velocity"], log_time_order=True):
            rt.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            rv.append((m.twist.twist.linear.y, m.twist.twist.linear.x))
    rt, rv = np.array(rt), np.array(rv)
    t0 = inn[0][0]
    lt = np.array(sorted(loc))
    heading = np.unwrap(np.array([loc[t]["heading"] for t in lt]))
    print("| t, s | NIS | gate | speed, m/s | turn rate, °/s | innovation | record off its neighbours, σ "
          "| next 2 updates' NIS: rejected / used | verdict | the run |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    # Rejections with fewer than AFTER updates the gate passed between them are judged together (the
    # gate-off run uses them all): by the next AFTER updates the gate passed after the group's last.
    rejected = [n for n, (_, j) in enumerate(inn) if j["rejected"]]

    def judge(x):
        """An update the gate passed (not one taken with no gate: settling, at rest, after two
        rejected in a row)."""
        return not x["rejected"] and x["gate_nis"] is not None

    clusters = []
    for n in rejected:
        between = sum(judge(x) for _, x in inn[clusters[-1][-1] + 1:n]) if clusters else AFTER
        if between < AFTER:
            clusters[-1].append(n)
        else:
            clusters.append([n])
    judged, by_time = {}, dict(inn)
    for c in clusters:
        after = [u for u, x in inn[c[-1] + 1:] if judge(x)][:AFTER]
        nis_rejected = sum(by_time[u]["nis"] for u in after)
        nis_used = sum(used[u] for u in after)
        if abs(nis_used - nis_rejected) <= TIE * min(nis_used, nis_rejected):
            verdict = "cannot tell"
        elif nis_used > nis_rejected:
            verdict = "outlier"
        else:
            verdict = "agrees with what follows"
        for n in c:
            judged[n] = (nis_rejected, nis_used, verdict, len(c))
    verdicts = [judged[n][2] for n in rejected]
    for n in rejected:
        t, j = inn[n]
        nis_rejected, nis_used, verdict, size = judged[n]
        if size > 1:
            verdict += f" ({size} together)"
        i = int(np.searchsorted(lt, t))
        a, b = max(i - 2, 0), min(i + 2, len(lt) - 1)
        rate = np.degrees((heading[b] - heading[a]) / ((lt[b] - lt[a]) * 1e-9))
        v = loc.get(t, {}).get("velocity", {"x": float("nan"), "y": float("nan")})
        comps = ", ".join(f"{x:+.3f}" for x in j["innovation"] if x != 0.0)
        k = int(np.argmin(np.abs(rt - t)))
        off = np.hypot(*(rv[k] - (rv[k - 1] + rv[k + 1]) / 2)) / (np.sqrt(1.5) * noise)
        print(f"| {(t - t0) * 1e-9:.2f} | {j['nis']:.1f} | {j['gate_nis']:.1f} | "
              f"{np.hypot(v['x'], v['y']):.2f} | {rate:+.1f} | {comps} | {off:.1f} | "
              f"{nis_rejected:.1f} / {nis_used:.1f} | {verdict} | {'used late' if j.get('reinstated') else 'rejected'} |")
    print()
    late = [judged[n][2] for n in rejected if inn[n][1].get("reinstated")]
    kept = [judged[n][2] for n in rejected if not inn[n][1].get("reinstated")]
    print(f"{len(clusters)} groups of rejected records (fewer than {AFTER} updates the gate passed between "
          f"them). The run kept {len(kept)} records rejected: {kept.count('outlier')} in groups that make the "
          f"next {AFTER} updates worse when used (outliers), {kept.count('cannot tell')} where they cannot tell "
          f"(within {TIE:.0%}), {kept.count('agrees with what follows')} in groups that make them better "
          f"(rejected in error). It used {len(late)} late: {late.count('agrees with what follows')} agree with "
          f"what follows, {late.count('cannot tell')} cannot tell, {late.count('outlier')} are outliers "
          f"(used in error).")

if __name__ == "__main__":
    main()
