"""The provenance of a dgkf output read by the `mcap` Python package (issue 16): its metadata
records and attachments, as an independent reader sees them.

    target/refenv/bin/python scripts/provenance.py OUT.mcap

(target/refenv: `python3 -m venv target/refenv && target/refenv/bin/pip install mcap`, as
../shared/tools/README.md sets it up.)
"""
import json
import sys

from mcap.reader import make_reader

with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for m in reader.iter_metadata():
        print(f"metadata {m.name}:")
        for k, v in sorted(m.metadata.items()):
            shown = v if "\n" not in v else f"({len(v.splitlines())} lines)"
            print(f"  {k:<14} {shown}")
    for a in reader.iter_attachments():
        print(f"attachment {a.name:<12} {a.media_type:<18} {len(a.data):>6} bytes")
        if a.name == "report.json":
            r = json.loads(a.data)
            print(f"  report.json: model {r['model']}, {r['epochs']} epochs, "
                  f"final gamma {r['final']['gamma_arcmin']:.2f} ± {r['final']['gamma_sigma_arcmin']:.2f} arcmin")
