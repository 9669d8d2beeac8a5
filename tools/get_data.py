#!/usr/bin/env python3
"""Fetch and check the public laser logs that linemap's tests and examples read.

The logs live beside the checkout in ../shared/data/<folder>/<file>, one folder per
dataset (the layout the tests expect). tools/data_sources.tsv names every file with its
size, sha256 and upstream source, pinned to a commit.

    python3 tools/get_data.py              # fetch what is missing, check all
    python3 tools/get_data.py --check      # check only, no network
    python3 tools/get_data.py --list       # where each file comes from
    python3 tools/get_data.py --dest DIR   # another data folder

A download goes to a temp file beside its target and is renamed into place only when
its size and sha256 match, so an interrupted run leaves no half file. Files marked
"convert:" in the table are our CARMEN conversions of MRPT simplemaps: the script fetches
the simplemap and says how the conversion was made; it does not convert (that needs
libmrpt).

Exit status: 0 when every fetchable file is present and matches; 1 when a file does not
match its sha256 or a download failed; 2 with --check when a fetchable file is missing.
"""

import argparse
import hashlib
import os
import sys
import urllib.request
from pathlib import Path

HERE = Path(__file__).resolve().parent
TABLE = HERE / "data_sources.tsv"
CONVERSION = (
    "converted to CARMEN ROBOTLASER1 with libmrpt's CSimpleMap (pose = mean of each "
    "keyframe's pose PDF, laser pose = robot pose + the scan's sensorPose, invalid "
    "ranges written as 0.0)"
)


def rows(table):
    out = []
    for n, line in enumerate(table.read_text().splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        cols = line.split("\t")
        if len(cols) != 5:
            sys.exit(f"{table}: line {n}: expected 5 tab-separated columns, got {len(cols)}")
        folder, name, size, sha, source = cols
        out.append((folder, name, int(size), sha, source))
    return out


def digest(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def state(path, size, sha):
    if not path.is_file():
        return "missing"
    if path.stat().st_size != size or digest(path) != sha:
        return "MISMATCH"
    return "ok"


def fetch(url, target, size, sha):
    """Downloads url into target through a temp file; returns an error text or None."""
    target.parent.mkdir(parents=True, exist_ok=True)
    part = target.with_name(f".{target.name}.part-{os.getpid()}")
    try:
        with urllib.request.urlopen(url, timeout=60) as r, open(part, "wb") as f:
            while block := r.read(1 << 20):
                f.write(block)
        if state(part, size, sha) != "ok":
            return f"{url}: the download does not match the table's size and sha256"
        os.replace(part, target)
        return None
    except OSError as e:
        return f"{url}: {e}"
    finally:
        part.unlink(missing_ok=True)
        if not any(target.parent.iterdir()):
            target.parent.rmdir()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dest", default=str(HERE.parent.parent / "shared" / "data"),
                    help="the data folder (default: ../shared/data beside the checkout)")
    ap.add_argument("--check", action="store_true", help="check only, no network")
    ap.add_argument("--list", action="store_true", help="print each file's source")
    ap.add_argument("--table", default=str(TABLE), help=argparse.SUPPRESS)
    args = ap.parse_args()
    dest = Path(args.dest)
    table = rows(Path(args.table))
    if args.list:
        for folder, name, size, _, source in table:
            how = f"our conversion of {source[8:]}" if source.startswith("convert:") else source
            print(f"{folder}/{name} ({size} bytes): {how}")
        return 0
    bad, missing = 0, 0
    for folder, name, size, sha, source in table:
        path = dest / folder / name
        now = state(path, size, sha)
        convert = source.startswith("convert:")
        if now == "missing" and not args.check and not convert:
            err = fetch(source, path, size, sha)
            now = "fetched" if err is None else "FAILED"
            if err:
                print(f"  {err}", file=sys.stderr)
        if now in ("MISMATCH", "FAILED"):
            bad += 1
        if now == "missing" and not convert:
            missing += 1
        note = f" (needs conversion: {source[8:]} {CONVERSION})" if convert and now == "missing" else ""
        print(f"{now:<9} {folder}/{name}{note}")
    print(f"{len(table)} files in {dest}: {bad} wrong or failed, {missing} fetchable missing")
    if bad:
        return 1
    return 2 if missing and args.check else 0


if __name__ == "__main__":
    sys.exit(main())
