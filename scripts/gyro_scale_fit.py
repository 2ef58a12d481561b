#!/usr/bin/env python3
"""Is the real drive's z gyro off in scale (issue 17's "gyro scale factor in tight turns")?
An offline fit, independent of dgkf: the gyro-integrated heading (the /imu/data rates turned
into base_link by the /tf_static rotation, heading rate = −z) against the GNSS course on every
straight fast epoch (the shared tool's selection), as

    course − heading_gyro = c − ∫ b(t) dt − s₊ P(t) − s₋ N(t)

with `b` a piecewise-linear bias (knots every KNOT_S seconds, default 30), `P`, `N` the
heading turned so far clockwise and anticlockwise (deg), and `s₊`, `s₋` the scale-factor
errors for each turn direction. Prints the fitted scale factors, the residual RMS with and
without them, and the residual at the epochs named by `AT="350.25 ..."` (s from the first
GNSS record).

    target/refenv/bin/python scripts/gyro_scale_fit.py
"""
import os, pathlib, sys

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import outage_sweep  # noqa: E402  (the drive)
from consistency import course  # noqa: E402  (the tool's straight fast selection)


def rotation(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def main():
    knot_s = float(os.environ.get("KNOT_S", "30"))
    t, w, r = [], [], None
    with open(outage_sweep.DRIVE, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, ch, _, m in reader.iter_decoded_messages(topics=["/imu/data", "/tf_static"],
                                                       log_time_order=True):
            if ch.topic == "/tf_static":
                q = m.transforms[0].transform.rotation
                r = rotation((q.x, q.y, q.z, q.w))
                continue
            t.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
            w.append((m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z))
    gt, c, sel, _ = course()
    t0 = gt[0] * 1e-9
    t = np.array(t) - t0
    rate = -(np.array(w) @ r.T)[:, 2]  # heading rate, rad/s clockwise
    dt = np.diff(t, prepend=t[0])
    heading = np.cumsum(rate * dt)
    turned_cw = np.cumsum(np.maximum(rate, 0) * dt)
    turned_acw = np.cumsum(np.minimum(rate, 0) * dt)
    te = gt[sel] * 1e-9 - t0
    y = np.unwrap(np.radians(c[sel])) - np.interp(te, t, heading)
    y -= 2 * np.pi * np.round((y - y[0]) / (2 * np.pi))
    knots = np.arange(0.0, t[-1] + knot_s, knot_s)
    grid = np.linspace(0.0, t[-1], 20001)
    hats = np.maximum(0, 1 - np.abs(grid[:, None] - knots[None, :]) / knot_s)
    integrals = np.cumsum(hats, axis=0) * (grid[1] - grid[0])
    bias = np.column_stack([np.interp(te, grid, integrals[:, j]) for j in range(len(knots))])
    base = np.column_stack([np.ones_like(te), bias])
    scale = np.column_stack([-np.interp(te, t, turned_cw), -np.interp(te, t, turned_acw)])
    at = [float(a) for a in os.environ.get("AT", "350.25").split()]
    print(f"{len(te)} straight fast epochs, bias knots every {knot_s:g} s; "
          f"turned {np.degrees(turned_cw[-1]):.0f}° clockwise, {np.degrees(-turned_acw[-1]):.0f}° anticlockwise")
    for label, a in [("bias only", base), ("bias + a scale factor per turn direction",
                                           np.column_stack([base, scale]))]:
        x, *_ = np.linalg.lstsq(a, y, rcond=None)
        e = np.degrees(y - a @ x)
        line = f"{label}: residual RMS {np.sqrt(np.mean(e ** 2)):.3f}°"
        if a.shape[1] > base.shape[1]:
            line += f", scale factor clockwise {x[-2] * 100:+.3f} %, anticlockwise {x[-1] * 100:+.3f} %"
        for q in at:
            k = int(np.argmin(np.abs(te - q)))
            if abs(te[k] - q) < 0.01:
                line += f"; at {q:g} s {e[k]:+.2f}°"
        print(line)


if __name__ == "__main__":
    main()
