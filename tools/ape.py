#!/usr/bin/env python3
"""APE of a TUM trajectory written by `linemap build --register ...` against the
registered laser poses of the CARMEN log it was drifted from (its FLASER lines, matched
by order; the stamps must agree): RMSE of the positions after the best rigid 2-D
alignment, as `evo_ape --align` and `linemap::register::ate_rmse`, in metres.

    python3 tools/ape.py OUT/x.incremental.poses.tum ../shared/data/aces-gfs/aces-corrected.log.gz
"""
import gzip
import math
import sys


def tum(path):
    out = []
    for line in open(path):
        if line.startswith("#") or not line.strip():
            continue
        f = line.split()
        out.append((float(f[0]), float(f[1]), float(f[2])))
    return out


def flaser(path):
    out = []
    with (gzip.open if path.endswith(".gz") else open)(path, "rt") as log:
        for line in log:
            f = line.split()
            if not f or f[0] != "FLASER":
                continue
            n = int(f[1])
            out.append((float(f[8 + n]), float(f[2 + n]), float(f[3 + n])))
    return out


def main():
    est, ref = tum(sys.argv[1]), flaser(sys.argv[2])
    if len(est) != len(ref):
        sys.exit(f"{len(est)} poses against {len(ref)} FLASER lines")
    if any(abs(e[0] - r[0]) > 1e-3 for e, r in zip(est, ref)):
        sys.exit("the stamps differ")
    n = len(est)
    me = [sum(p[i] for p in est) / n for i in (1, 2)]
    mr = [sum(p[i] for p in ref) / n for i in (1, 2)]
    sxx = sxy = 0.0
    for e, r in zip(est, ref):
        ex, ey, rx, ry = e[1] - me[0], e[2] - me[1], r[1] - mr[0], r[2] - mr[1]
        sxx += ex * rx + ey * ry
        sxy += ex * ry - ey * rx
    c, s = math.cos(math.atan2(sxy, sxx)), math.sin(math.atan2(sxy, sxx))
    err = 0.0
    for e, r in zip(est, ref):
        ex, ey = e[1] - me[0], e[2] - me[1]
        err += (c * ex - s * ey + mr[0] - r[1]) ** 2 + (s * ex + c * ey + mr[1] - r[2]) ** 2
    print(f"{math.sqrt(err / n):.3f}")


main()
