#!/usr/bin/env python3
"""Bags written by the `rosbags` Python library (an independent implementation of the
rosbag2 and ROS 1 bag formats and of CDR and ROS 1 serialisation), for linemap's tests.

    pip install rosbags==0.10.9

    # A CARMEN log (FLASER lines) as a bag: LaserScan on /scan, map -> base_link on /tf
    # at each scan's stamp, base_link -> laser (identity) on /tf_static; each message
    # logged at its stamp.
    python3 tools/rosbags_bag.py LOG[.gz] OUT --kind mcap|sqlite3|ros1
        [--compression none|file|message]   # rosbag2's zstd (mcap, sqlite3)
        [--ros1-compression none|bz2|lz4]   # ROS 1 chunks
        [--split]                           # rosbag2: two files, one recording
        [--scans N]                         # the first N scans only
        [--no-return-from METRES]           # readings at or above: +inf (no return)

For mcap and sqlite3, OUT is a rosbag2 folder (metadata.yaml and the files); for ros1 a
`.bag` file. With --split the first half of the messages goes to one file, the rest to
another, and OUT/metadata.yaml lists both (as `ros2 bag record --max-bag-size` leaves
them). Readings that are zero, negative or not finite are written as NaN. FLASER beams
span 180 degrees from -90 degrees, as in linemap's loader.
"""

import argparse
import itertools
import json
import math
import shutil
import sys
from pathlib import Path

from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from flaser import flaser_angles, read_flaser


def messages(scans, ros1, ts, cut=None):
    """(topic, type, ns, message) in log order."""
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Vector3, Quaternion = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Transform, Stamped = T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/TransformStamped"]
    TF, Scan = T["tf2_msgs/msg/TFMessage"], T["sensor_msgs/msg/LaserScan"]

    def header(ns, frame, seq):
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        if ros1:
            return Header(seq=seq, stamp=stamp, frame_id=frame)
        return Header(stamp=stamp, frame_id=frame)

    def tf(parent, child, ns, x, y, yaw, seq):
        q = Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
        t = Transform(translation=Vector3(x=x, y=y, z=0.0), rotation=q)
        return TF(transforms=[Stamped(header=header(ns, parent, seq), child_frame_id=child, transform=t)])

    import numpy as np

    last = None
    for i, (t, ranges, (x, y, theta)) in enumerate(scans):
        ns = max(0, round(t * 1e9))
        if last is not None and ns <= last:
            ns = last + 1
        last = ns
        if i == 0:
            yield "/tf_static", TF.__msgtype__, ns, tf("base_link", "laser", ns, 0.0, 0.0, 0.0, 0)
        yield "/tf", TF.__msgtype__, ns, tf("map", "base_link", ns, x, y, theta, i)
        lo, inc = flaser_angles(len(ranges))
        out = [
            (math.inf if cut is not None and r >= cut else r) if math.isfinite(r) and r > 0.0 else math.nan
            for r in ranges
        ]
        yield "/scan", Scan.__msgtype__, ns, Scan(
            header=header(ns, "laser", i),
            angle_min=lo,
            angle_max=lo + (len(ranges) - 1) * inc,
            angle_increment=inc,
            time_increment=0.0,
            scan_time=0.0,
            range_min=0.0,
            range_max=1000.0,
            ranges=np.array(out, dtype=np.float32),
            intensities=np.array([], dtype=np.float32),
        )


def write_ros1(msgs, out, compression, ts):
    out = Path(out)
    out.unlink(missing_ok=True)
    w = Writer1(out)
    if compression != "none":
        w.set_compression(Writer1.CompressionFormat[compression.upper()])
    conns = {}
    with w:
        for topic, ty, ns, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, ty, typestore=ts)
            w.write(conns[topic], ns, ts.serialize_ros1(msg, ty))


def write_ros2(msgs, out, storage, compression, ts):
    out = Path(out)
    shutil.rmtree(out, ignore_errors=True)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    w = Writer(out, version=8, storage_plugin=plugin)
    if compression != "none":
        w.set_compression(CompressionMode[compression.upper()], CompressionFormat.ZSTD)
    conns = {}
    with w:
        for topic, ty, ns, msg in msgs:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, ty, typestore=ts)
            w.write(conns[topic], ns, ts.serialize_cdr(msg, ty))


def split_ros2(msgs, out, storage, compression, ts):
    """Two bags of half the messages each, moved into one folder under one yaml."""
    from ruamel.yaml import YAML

    out = Path(out)
    half = len(msgs) // 2
    parts = []
    for k, chunk in enumerate([msgs[:half], msgs[half:]]):
        part = out.with_name(f"{out.name}.part{k}")
        write_ros2(chunk, part, storage, compression, ts)
        parts.append(part)
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    yaml = YAML()
    metas = [yaml.load((p / "metadata.yaml").read_text()) for p in parts]
    info = metas[0]["rosbag2_bagfile_information"]
    names = []
    for k, (p, m) in enumerate(zip(parts, metas)):
        (name,) = m["rosbag2_bagfile_information"]["relative_file_paths"]
        new = f"{out.name}_{k}{Path(name).suffix}" if not name.endswith(".zstd") else f"{out.name}_{k}.{name.split('.', 1)[1]}"
        shutil.move(p / name, out / new)
        names.append(new)
        shutil.rmtree(p)
    info["relative_file_paths"] = names
    info["message_count"] = len(msgs)
    with open(out / "metadata.yaml", "w") as f:
        yaml.dump(metas[0], f)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log")
    p.add_argument("out")
    p.add_argument("--kind", choices=["mcap", "sqlite3", "ros1"], required=True)
    p.add_argument("--compression", choices=["none", "file", "message"], default="none")
    p.add_argument("--ros1-compression", choices=["none", "bz2", "lz4"], default="none")
    p.add_argument("--split", action="store_true")
    p.add_argument("--scans", type=int, default=0)
    p.add_argument("--no-return-from", type=float)
    args = p.parse_args()
    scans = list(itertools.islice(read_flaser(args.log), args.scans or None))
    if not scans:
        sys.exit(f"{args.log}: no FLASER lines")
    if args.kind == "ros1":
        ts = get_typestore(Stores.ROS1_NOETIC)
        tf = "geometry_msgs/TransformStamped[] transforms\n"
        ts.register(get_types_from_msg(tf, "tf2_msgs/msg/TFMessage"))
        write_ros1(list(messages(scans, True, ts, args.no_return_from)), args.out, args.ros1_compression, ts)
    else:
        ts = get_typestore(Stores.ROS2_HUMBLE)
        msgs = list(messages(scans, False, ts, args.no_return_from))
        if args.split:
            split_ros2(msgs, args.out, args.kind, args.compression, ts)
        else:
            write_ros2(msgs, args.out, args.kind, args.compression, ts)
    print(json.dumps({"scans": len(scans)}))


if __name__ == "__main__":
    main()
