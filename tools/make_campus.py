#!/usr/bin/env python3
"""Make a "campus" CARMEN log: copies of one real log side by side, for benchmarks.

    tools/make_campus.py IN.log[.gz] OUT.log[.gz] [--copies N] [--per-row K]
                         [--dx M] [--dy M]

Copy c (0-based) is the whole input translated by ((c % K) * dx, (c // K) * dy)
metres: K copies to a row, dx apart in x (default 70 m), rows dy apart in y (default
50 m). fr079 fits in a 70 m x 50 m box, so ten copies of it ten to a row make a strip of
ten buildings over 700 m x 50 m (issue 30's "ten buildings").

What is shifted, line by line (layouts as in src/io/carmen.rs):

- ``FLASER n r1..rn x y theta odom_x odom_y odom_theta ipc_timestamp hostname
  logger_timestamp``: ``x y`` and ``odom_x odom_y`` move by the copy's offset; the
  headings stay (a pure translation).
- ``ROBOTLASER1 ... n r1..rn n_rem rem1..rem_nrem laser_x laser_y laser_theta robot_x
  robot_y robot_theta tv rv forward_safety side_safety turn_axis timestamp hostname
  logger_timestamp``: the laser pose and the robot pose move.
- ``ODOM x y theta tv rv accel timestamp hostname logger_timestamp``: ``x y`` move.

Time: the copies are written one after another (copy 0 whole, then copy 1, ...), so
every copy's timestamps (the ``timestamp`` and ``logger_timestamp`` fields of the three
messages above) are shifted by ``c * (span + 1 s)``, span being the input's time span
in that field (some logs count the logger's time from 0, others in Unix time): time keeps
increasing through the file, as in one long log.

Other lines: ``PARAM`` lines and ``#`` comments are copied once, from copy 0 (they
describe the robot, not a place); every other message (``NEFF``, ``SYNC``, ``RLASER``,
``TRUEPOS``, ...) is dropped, because those that carry a pose would keep it unshifted
(linemap skips all of them anyway). Fields of shifted values are written with six
decimals (micrometres, microseconds); copy 0's lines are written as they were read.

The input is read into memory once (one log: fr079 is 22 MB of text); the output is
streamed, gzipped when its name ends in ``.gz``, and written to a temporary file that is
renamed into place, so a killed run leaves no half-written log. Python 3 standard
library only.
"""

import argparse
import gzip
import os
import sys
import tempfile

SHIFTED = ("FLASER", "ROBOTLASER1", "ODOM")
KEPT_ONCE = ("PARAM",)


def open_text(path, mode, gz):
    if gz:
        return gzip.open(path, mode + "t", encoding="utf-8", newline="\n")
    return open(path, mode, encoding="utf-8", newline="\n")


def pose_indices(fields, lineno):
    """Indices of (x fields, y fields, time fields) of one shifted message."""
    kind = fields[0]
    try:
        if kind == "FLASER":
            n = int(fields[1])
            p = 2 + n  # x y theta odom_x odom_y odom_theta
            xs, ys = [p, p + 3], [p + 1, p + 4]
            rest = p + 6  # ipc_timestamp hostname logger_timestamp
        elif kind == "ROBOTLASER1":
            n = int(fields[8])
            n_rem = int(fields[9 + n])
            p = 10 + n + n_rem  # laser_x laser_y laser_theta robot_x robot_y robot_theta
            xs, ys = [p, p + 3], [p + 1, p + 4]
            rest = p + 11  # after tv rv forward_safety side_safety turn_axis
        else:  # ODOM x y theta tv rv accel timestamp hostname logger_timestamp
            xs, ys = [1], [2]
            rest = 7
    except (ValueError, IndexError):
        sys.exit(f"make_campus: line {lineno}: cannot read the counts of {kind}")
    if max(xs + ys) >= len(fields):
        sys.exit(f"make_campus: line {lineno}: {kind} ends before its pose fields")
    times = [i for i in (rest, rest + 2) if i < len(fields)]
    return xs, ys, times


def parse(path):
    """The input's lines as (text, fields, x/y/time indices), and the time span (seconds)
    of each time field: the message's own timestamp and the logger's, which some logs
    count from 0 and others in Unix time."""
    lines, t_min, t_max = [], [None, None], [None, None]
    with open_text(path, "r", path.endswith(".gz")) as f:
        for lineno, raw in enumerate(f, 1):
            text = raw.rstrip("\r\n")
            fields = text.split()
            if not fields:
                continue
            kind = fields[0]
            if kind in SHIFTED:
                xs, ys, times = pose_indices(fields, lineno)
                for i in xs + ys:
                    try:
                        float(fields[i])
                    except ValueError:
                        sys.exit(f"make_campus: line {lineno}: field {i + 1} is no coordinate")
                for slot, i in enumerate(times):
                    try:
                        t = float(fields[i])
                    except ValueError:
                        sys.exit(f"make_campus: line {lineno}: field {i + 1} is no timestamp")
                    t_min[slot] = t if t_min[slot] is None else min(t_min[slot], t)
                    t_max[slot] = t if t_max[slot] is None else max(t_max[slot], t)
                lines.append((text, fields, (xs, ys, times)))
            elif kind in KEPT_ONCE or kind.startswith("#"):
                lines.append((text, None, None))
    spans = [0.0 if lo is None else hi - lo for lo, hi in zip(t_min, t_max)]
    return lines, spans


def shifted(fields, idx, dx, dy, dts):
    """The message with its poses moved by (dx, dy) and its time fields by dts (checked in
    parse)."""
    xs, ys, times = idx
    out = list(fields)
    for i in xs:
        out[i] = f"{float(fields[i]) + dx:.6f}"
    for i in ys:
        out[i] = f"{float(fields[i]) + dy:.6f}"
    for i, dt in zip(times, dts):
        out[i] = f"{float(fields[i]) + dt:.6f}"
    return " ".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("input", help="CARMEN log, plain or .gz")
    ap.add_argument("output", help="the campus log to write (.gz: gzipped)")
    ap.add_argument("--copies", type=int, default=10, help="copies (default 10)")
    ap.add_argument("--per-row", type=int, default=10, help="copies to a row (default 10)")
    ap.add_argument("--dx", type=float, default=70.0, help="metres between copies in x (70)")
    ap.add_argument("--dy", type=float, default=50.0, help="metres between rows in y (50)")
    a = ap.parse_args()
    if a.copies < 1 or a.per_row < 1:
        sys.exit("make_campus: --copies and --per-row must be at least 1")
    lines, spans = parse(a.input)
    if not any(f is not None for _, f, _ in lines):
        sys.exit(f"make_campus: {a.input} has no FLASER, ROBOTLASER1 or ODOM line")
    steps_s = [span + 1.0 for span in spans]
    out_dir = os.path.dirname(os.path.abspath(a.output))
    fd, tmp = tempfile.mkstemp(prefix=".make_campus-", dir=out_dir)
    os.close(fd)
    scans = 0
    try:
        with open_text(tmp, "w", a.output.endswith(".gz")) as out:
            for c in range(a.copies):
                dx = (c % a.per_row) * a.dx
                dy = (c // a.per_row) * a.dy
                dts = [c * step for step in steps_s]
                for text, fields, idx in lines:
                    if fields is None:
                        if c == 0:
                            out.write(text + "\n")
                        continue
                    if fields[0] != "ODOM":
                        scans += 1
                    out.write((text if c == 0 else shifted(fields, idx, dx, dy, dts)) + "\n")
        os.chmod(tmp, 0o644)
        os.replace(tmp, a.output)
    except BaseException:
        os.unlink(tmp)
        raise
    rows = -(-a.copies // a.per_row)
    print(
        f"{a.output}: {a.copies} copies of {a.input} ({a.per_row} to a row, {rows} rows, "
        f"{a.dx:g} m x {a.dy:g} m apart), {scans} scans, time span {a.copies * steps_s[0]:.0f} s"
    )


if __name__ == "__main__":
    main()
