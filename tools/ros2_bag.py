#!/usr/bin/env python3
"""ROS 2 bags written and read by the official Python MCAP ROS 2 library, for linemap's
tests: a second writer and a second reader beside linemap's own.

    pip install mcap-ros2-support

    # A CARMEN log (FLASER lines) as a ROS 2 bag: LaserScan on /scan, map -> base_link
    # on /tf at each scan's stamp, base_link -> laser (identity) on /tf_static.
    python3 tools/ros2_bag.py write LOG[.gz] OUT.mcap [--no-return-from METRES]

    # What a linemap --mcap output holds, decoded by the library from the file's own
    # schema texts: the marker's line points, the point cloud's size, the scene's lines.
    python3 tools/ros2_bag.py read MAP.mcap

Readings at or above --no-return-from are written as +inf (no return), readings that
are zero, negative or not finite as NaN. FLASER beams span 180 degrees from -90 degrees,
as in linemap's loader.
"""

import argparse
import json
import math
import sys

from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer
from mcap.reader import make_reader

from flaser import flaser_angles, read_flaser

TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
SEP = "=" * 80 + "\n"

LASER_SCAN = (
    "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
    "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
    "float32[] ranges\nfloat32[] intensities\n" + SEP + HEADER + SEP + TIME
)

TF_MESSAGE = (
    "geometry_msgs/TransformStamped[] transforms\n" + SEP
    + "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "Transform transform\n" + SEP
    + "MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n" + SEP
    + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n" + SEP
    + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n" + SEP
    + HEADER + SEP + TIME
)


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def transform(parent, child, ns, x, y, yaw):
    return {
        "header": {"stamp": stamp(ns), "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": x, "y": y, "z": 0.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
        },
    }


def write(args):
    scans = list(read_flaser(args.log))
    if not scans:
        sys.exit(f"{args.log}: no FLASER lines")
    cut = args.no_return_from
    with open(args.out, "wb") as f:
        w = Writer(f)
        scan_schema = w.register_msgdef("sensor_msgs/msg/LaserScan", LASER_SCAN)
        tf_schema = w.register_msgdef("tf2_msgs/msg/TFMessage", TF_MESSAGE)
        last = None
        for i, (t, ranges, (x, y, theta)) in enumerate(scans):
            ns = max(0, round(t * 1e9))
            if last is not None and ns <= last:
                ns = last + 1
            last = ns
            if i == 0:
                w.write_message(
                    "/tf_static", tf_schema,
                    {"transforms": [transform("base_link", "laser", ns, 0.0, 0.0, 0.0)]},
                    log_time=ns,
                )
            w.write_message(
                "/tf", tf_schema,
                {"transforms": [transform("map", "base_link", ns, x, y, theta)]},
                log_time=ns,
            )
            lo, inc = flaser_angles(len(ranges))
            out = []
            for r in ranges:
                if not math.isfinite(r) or r <= 0.0:
                    out.append(math.nan)
                elif cut is not None and r >= cut:
                    out.append(math.inf)
                else:
                    out.append(r)
            w.write_message(
                "/scan", scan_schema,
                {
                    "header": {"stamp": stamp(ns), "frame_id": "laser"},
                    "angle_min": lo,
                    "angle_max": lo + (len(ranges) - 1) * inc,
                    "angle_increment": inc,
                    "time_increment": 0.0,
                    "scan_time": 0.0,
                    "range_min": 0.0,
                    "range_max": 1000.0,
                    "ranges": out,
                    "intensities": [],
                },
                log_time=ns,
            )
        w.finish()
    print(json.dumps({"scans": len(scans)}))


def read(args):
    summary = {"topics": {}}
    with open(args.map, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            summary["topics"][channel.topic] = schema.name
            if schema.encoding == "ros2msg":
                decoder = DecoderFactory().decoder_for(channel.message_encoding, schema)
                msg = decoder(message.data)
                if schema.name == "visualization_msgs/msg/MarkerArray":
                    m = msg.markers[0]
                    summary["marker_type"] = m.type
                    summary["marker_frame"] = m.header.frame_id
                    summary["marker_points"] = [[p.x, p.y] for p in m.points]
                elif schema.name == "sensor_msgs/msg/PointCloud2":
                    summary["cloud_points"] = msg.width * msg.height
                    summary["cloud_fields"] = [fl.name for fl in msg.fields]
            elif schema.name == "foxglove.SceneUpdate":
                scene = json.loads(message.data)
                line = scene["entities"][0]["lines"][0]
                summary["scene_type"] = line["type"]
                summary["scene_points"] = len(line["points"])
    print(json.dumps(summary))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    pw = sub.add_parser("write")
    pw.add_argument("log")
    pw.add_argument("out")
    pw.add_argument("--no-return-from", type=float)
    pr = sub.add_parser("read")
    pr.add_argument("map")
    args = p.parse_args()
    write(args) if args.cmd == "write" else read(args)


if __name__ == "__main__":
    main()
