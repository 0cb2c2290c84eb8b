#!/usr/bin/env python3
"""Reads `sea run --out run.mcap` with Python's `mcap` reader (independent of the Rust crate) and
checks that every sample of the same run's CSV is there, value for value.

Usage: python3 scripts/check_mcap.py path/to/sea [SCENARIO]
"""
import csv
import json
import os
import subprocess
import sys
import tempfile

from mcap.reader import make_reader

sea = sys.argv[1]
scenario = sys.argv[2] if len(sys.argv) > 2 else "fig4"
with tempfile.TemporaryDirectory() as d:
    paths = {ext: os.path.join(d, f"run.{ext}") for ext in ("csv", "mcap")}
    for p in paths.values():
        subprocess.run([sea, "run", scenario, "--out", p], check=True, stdout=subprocess.DEVNULL)
    with open(paths["csv"]) as f:
        rows = list(csv.DictReader(f))
    samples, runs, topics = [], [], {}
    with open(paths["mcap"], "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            topics[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
            body = json.loads(message.data)
            if channel.topic == "/sea/sample":
                samples.append((message.log_time, body))
            elif channel.topic == "/sea/run":
                runs.append(body)
    sizes = {ext: os.path.getsize(p) for ext, p in paths.items()}

fail = []
if len(samples) != len(rows):
    fail.append(f"{len(samples)} samples in the MCAP, {len(rows)} rows in the CSV")
bad = 0
for k, ((log_time, s), r) in enumerate(zip(samples, rows)):
    for name, cell in r.items():
        want = None if cell == "" else float(cell)
        got = s.get(name)
        if want != got:
            bad += 1
            if bad <= 5:
                fail.append(f"sample {k} {name}: CSV {cell!r}, MCAP {got!r}")
    if log_time != round(float(r["t"]) * 1e9):
        fail.append(f"sample {k}: log time {log_time} for t = {r['t']}")
        break
if bad:
    fail.append(f"{bad} values differ")
if topics.get("/sea/sample") != ("sea.Sample", "jsonschema", "json"):
    fail.append(f"/sea/sample channel: {topics.get('/sea/sample')}")
if [r.get("event") for r in runs] != ["start", "end"]:
    fail.append(f"/sea/run messages: {runs}")
if summary is None or summary.statistics is None or summary.statistics.message_count != len(samples) + 2:
    fail.append("no summary with statistics (file not finalised?)")
chunks = len(summary.chunk_indexes) if summary else 0
print(f"{scenario}: {len(samples)} samples in MCAP == CSV ({len(rows[0])} columns), {chunks} zstd chunks; "
      f"MCAP {sizes['mcap']} bytes, CSV {sizes['csv']} bytes")
if fail:
    print("FAIL:\n  " + "\n  ".join(fail))
    sys.exit(1)
print("PASS: python mcap reader")
