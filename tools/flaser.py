"""The FLASER lines of a CARMEN log, for the test bag writers (ros2_bag.py,
rosbags_bag.py): the same reading as linemap's loader, beams over 180 degrees from -90."""

import gzip
import math


def flaser_angles(n):
    """angle_min and angle_increment of an n-beam FLASER scan."""
    if n in (180, 181):
        return -math.pi / 2, math.radians(1.0)
    if n in (360, 361):
        return -math.pi / 2, math.radians(0.5)
    return -math.pi / 2, math.pi / (n - 1)


def read_flaser(path):
    """Yields (stamp, ranges, (x, y, theta)) per FLASER line of a plain or gzipped log."""
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        for line in f:
            t = line.split()
            if not t or t[0] != "FLASER":
                continue
            n = int(t[1])
            ranges = [float(v) for v in t[2 : 2 + n]]
            x, y, theta = (float(v) for v in t[2 + n : 5 + n])
            stamp = float(t[8 + n]) if len(t) > 8 + n else 0.0
            yield stamp, ranges, (x, y, theta)
