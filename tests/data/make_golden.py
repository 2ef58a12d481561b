"""Regenerates the golden dg9 fixture from the independent Python reference.

    python3 -m venv target/refenv && target/refenv/bin/pip install numpy scipy mcap
    target/refenv/bin/python tests/data/make_golden.py

writes tests/data/golden_control.mcap (a 60 s closed-loop log from
../shared/tools/dg9_reference.py `make`), golden.toml (its `config`) and
golden_expected.csv: per epoch the reference's forward and smoothed state and sigma.
"""
import os, sys
import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "..", "..", "shared", "tools"))
import dg9_reference as ref  # noqa: E402

log = os.path.join(here, "golden_control.mcap")
ref.make(log, control=True, seed=7, T=60.0)
open(os.path.join(here, "golden.toml"), "w").write(ref.CFG)
rec, xs, Ps = ref.reference(log)
with open(os.path.join(here, "golden_expected.csv"), "w") as f:
    names = ["t_ns", "raw_heading_deg"]
    for kind in ("fx", "fs", "sx", "ss"):
        names += [f"{kind}{i}" for i in range(9)]
    f.write(",".join(names) + "\n")
    for r, sx, sp in zip(rec, xs, Ps):
        t_ns = int(round(r["t"] * 1e9))
        row = [str(t_ns), repr(float(r["raw"]))]
        row += [repr(float(v)) for v in r["x"]]
        row += [repr(float(v)) for v in np.sqrt(np.diag(r["P"]))]
        row += [repr(float(v)) for v in sx]
        row += [repr(float(v)) for v in np.sqrt(np.diag(sp))]
        f.write(",".join(row) + "\n")
print(f"wrote {len(rec)} epochs")
