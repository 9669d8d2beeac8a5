//! The map for the tools robots are debugged with.
//!
//! - **GeoJSON** ([`to_geojson`]): a `FeatureCollection`, one `LineString` per segment,
//!   with the segment's fields of `lines.json` (`r`, `alpha`, `support`, `cov`,
//!   `length_m`, `seen_from`), by the same names, as properties, and the foreign members
//!   `frame` (the map's frame) and `method`. Without an origin the coordinates are the
//!   map's own metres, not longitude and latitude: the document says so with
//!   `"crs": null` (GeoJSON 2008's "no CRS can be assumed", which GDAL and so QGIS
//!   honour, where RFC 7946 would have them read as WGS 84) and `"units": "m"`. With
//!   `build --geo-origin LAT,LON,HEADING` ([`super::geo`]) they are WGS 84 longitude and
//!   latitude as RFC 7946 wants, `"units": "deg"`, and the origin is kept in
//!   `geo_origin`.
//! - **ROS map_server map** ([`to_ros_map`]): the filter's occupancy grid as the YAML
//!   and PGM pair navigation stacks load (`map_server`, `nav2_map_server`). Trinary: a
//!   cell the filter calls occupied (or persistent, glass) is black (0), a cell a beam
//!   passed through and that is not occupied is free (254), a cell no beam touched is
//!   unknown (205); with `negate: 0`, `occupied_thresh: 0.65` and `free_thresh: 0.196`
//!   they read back as 100, 0 and -1. The PGM's first row is the grid's top (largest y),
//!   `origin` is the lower-left corner of cell (0, 0).
//! - **MCAP for Foxglove and RViz** ([`to_mcap`]): one message on each of three topics,
//!   in the map's frame, stamped (log time, publish time and header stamps) at the
//!   recording's last scan, so the map sits on the recording's timeline when both are
//!   opened together (0 for inputs without stamps): `/linemap/scene` as `foxglove.SceneUpdate` (JSON
//!   encoding; one entity `linemap` with one `LINE_LIST` line primitive, two points per
//!   segment, and the method, segment count and error as metadata), `/linemap/markers` as
//!   `visualization_msgs/msg/MarkerArray` in CDR (one `LINE_LIST` marker, the layout of
//!   ROS 2 Humble and later, with the texture and mesh-file fields), and
//!   `/linemap/points` as `sensor_msgs/msg/PointCloud2` (the static points, `x y z`
//!   float32). Foxglove opens the file directly; `ros2 bag play` replays it into RViz.

use serde_json::json;

use super::geo::GeoOrigin;
use crate::error::Result;
use crate::grid::OccupancyGrid;
use crate::io::ros2::cdr::{self, Header, Planar, Writer};
use crate::io::ros2::mcap_error;
use crate::segment::Segment;

/// The GeoJSON `FeatureCollection` of `segments` in `frame` (see the module docs):
/// WGS 84 longitude and latitude when `origin` places the map on the Earth, else the
/// map's metres with `"crs": null`.
pub fn to_geojson(
    segments: &[Segment],
    frame: &str,
    method: &str,
    origin: Option<&GeoOrigin>,
) -> serde_json::Value {
    let place = |p: crate::geom::Point2| match origin {
        Some(o) => o.lon_lat(p),
        None => [p.x, p.y],
    };
    let features: Vec<_> = segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            // The properties are lines.json's segment fields, by the same names.
            let mut properties = serde_json::to_value(s.to_json()).unwrap_or_default();
            if let Some(m) = properties.as_object_mut() {
                m.remove("start");
                m.remove("end");
            }
            json!({
                "type": "Feature",
                "id": i,
                "geometry": {
                    "type": "LineString",
                    "coordinates": [place(s.start), place(s.end)],
                },
                "properties": properties,
            })
        })
        .collect();
    let mut doc = json!({
        "type": "FeatureCollection",
        "frame": frame,
        "units": "m",
        "method": method,
        "features": features,
    });
    match origin {
        Some(o) => {
            doc["units"] = json!("deg");
            doc["geo_origin"] = json!({
                "lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "heading_deg": o.heading_deg,
            });
        }
        None => doc["crs"] = serde_json::Value::Null,
    }
    doc
}

/// Occupied, free and unknown grey levels of the map_server PGM.
pub const PGM_OCCUPIED: u8 = 0;
/// Free.
pub const PGM_FREE: u8 = 254;
/// Unknown.
pub const PGM_UNKNOWN: u8 = 205;

/// The map_server YAML (naming `image`) and PGM of `grid` (see the module docs).
pub fn to_ros_map(grid: &OccupancyGrid, image: &str, frame: &str) -> (String, Vec<u8>) {
    let (w, h) = (grid.width, grid.height);
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.reserve(w * h);
    for j in (0..h).rev() {
        for i in 0..w {
            let idx = grid.index(i, j);
            let state = grid.cell_state(idx);
            pgm.push(
                if state & (crate::grid::CELL_OCCUPIED | crate::grid::CELL_PERSISTENT) != 0 {
                    PGM_OCCUPIED
                } else if grid.misses[idx] > 0 {
                    PGM_FREE
                } else {
                    PGM_UNKNOWN
                },
            );
        }
    }
    // map_server takes the frame as a parameter, not from the file: a comment names it.
    let frame: String = frame.chars().filter(|c| !c.is_control()).collect();
    let yaml = format!(
        "# frame: {frame}\nimage: {image}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\n\
         occupied_thresh: 0.65\nfree_thresh: 0.196\n",
        grid.resolution_m, grid.origin_m[0], grid.origin_m[1]
    );
    (yaml, pgm)
}

/// Schema name of the Foxglove scene.
pub const SCENE_UPDATE: &str = "foxglove.SceneUpdate";
/// Schema name of the RViz markers.
pub const MARKER_ARRAY: &str = "visualization_msgs/msg/MarkerArray";
/// Schema name of the points.
pub const POINT_CLOUD2: &str = "sensor_msgs/msg/PointCloud2";

/// Line width of the map in Foxglove and RViz, metres.
pub const LINE_WIDTH_M: f64 = 0.05;

/// The JSON Schema of the `foxglove.SceneUpdate` messages linemap writes: Foxglove's
/// field names and types for the parts it fills (entities with line primitives).
fn scene_update_schema() -> String {
    let vec3 = json!({"type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}},
        "required": ["x", "y", "z"]});
    let color = json!({"type": "object", "properties": {
        "r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"},
        "a": {"type": "number"}}, "required": ["r", "g", "b", "a"]});
    let quat = json!({"type": "object", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"},
        "w": {"type": "number"}}, "required": ["x", "y", "z", "w"]});
    let time = json!({"type": "object", "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}});
    let line = json!({"title": "foxglove.LinePrimitive", "type": "object", "properties": {
        "type": {"title": "foxglove.LineType", "oneOf": [
            {"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1},
            {"title": "LINE_LIST", "const": 2}]},
        "pose": {"title": "foxglove.Pose", "type": "object",
            "properties": {"position": vec3, "orientation": quat}},
        "thickness": {"type": "number"},
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": vec3},
        "color": color,
        "colors": {"type": "array", "items": color},
        "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}}}});
    let any_array = json!({"type": "array"});
    json!({
        "title": SCENE_UPDATE,
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": any_array,
            "entities": {"type": "array", "items": {
                "title": "foxglove.SceneEntity", "type": "object", "properties": {
                    "timestamp": time, "frame_id": {"type": "string"},
                    "id": {"type": "string"}, "lifetime": time,
                    "frame_locked": {"type": "boolean"},
                    "metadata": {"type": "array", "items": {"type": "object", "properties": {
                        "key": {"type": "string"}, "value": {"type": "string"}}}},
                    "arrows": any_array, "cubes": any_array, "spheres": any_array,
                    "cylinders": any_array, "lines": {"type": "array", "items": line},
                    "triangles": any_array, "texts": any_array, "models": any_array}}}
        }
    })
    .to_string()
}

const SEP: &str =
    "================================================================================\n";

fn marker_array_schema() -> String {
    format!(
        "visualization_msgs/Marker[] markers\n{SEP}MSG: visualization_msgs/Marker\n\
         int32 ARROW=0\nint32 LINE_LIST=5\nint32 ADD=0\n\
         std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
         geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
         builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n\
         std_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n\
         UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\n\
         bool mesh_use_embedded_materials\n\
         {SEP}MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
         {SEP}MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n\
         {SEP}MSG: builtin_interfaces/Duration\nint32 sec\nuint32 nanosec\n\
         {SEP}MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n\
         {SEP}MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n\
         {SEP}MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n\
         {SEP}MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n\
         {SEP}MSG: std_msgs/ColorRGBA\nfloat32 r\nfloat32 g\nfloat32 b\nfloat32 a\n\
         {SEP}MSG: sensor_msgs/CompressedImage\nstd_msgs/Header header\nstring format\nuint8[] data\n\
         {SEP}MSG: visualization_msgs/UVCoordinate\nfloat32 u\nfloat32 v\n\
         {SEP}MSG: visualization_msgs/MeshFile\nstring filename\nuint8[] data\n"
    )
}

fn point_cloud2_schema() -> String {
    format!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n\
         bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n\
         {SEP}MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
         {SEP}MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n\
         {SEP}MSG: sensor_msgs/PointField\nuint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\n\
         uint8 UINT16=4\nuint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\n\
         string name\nuint32 offset\nuint8 datatype\nuint32 count\n"
    )
}

/// The map colour: a dark blue, RGBA in 0..1.
const COLOR: [f32; 4] = [0.12, 0.31, 0.71, 1.0];

/// A message header in `frame` at `stamp_ns`.
fn header_at(frame: &str, stamp_ns: u64) -> Header {
    Header {
        stamp_s: stamp_ns as f64 * 1e-9,
        frame_id: frame.into(),
        stamp_ns: stamp_ns as i64,
    }
}

fn marker_array(segments: &[Segment], frame: &str, stamp_ns: u64) -> Vec<u8> {
    let mut w = Writer::new();
    w.reserve(200 + segments.len() * 48);
    w.u32(1);
    let header = header_at(frame, stamp_ns);
    cdr::write_header(&mut w, &header);
    w.string("linemap");
    w.i32(0); // id
    w.i32(5); // LINE_LIST
    w.i32(0); // ADD
    cdr::write_pose(
        &mut w,
        &Planar {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        },
    );
    for v in [LINE_WIDTH_M, 1.0, 1.0] {
        w.f64(v); // scale: x is the line width
    }
    for c in COLOR {
        w.f32(c);
    }
    w.i32(0); // lifetime: forever
    w.u32(0);
    w.bool(false);
    w.u32(2 * segments.len() as u32);
    for s in segments {
        for p in [s.start, s.end] {
            w.f64(p.x);
            w.f64(p.y);
            w.f64(0.0);
        }
    }
    w.u32(0); // colors
    w.string(""); // texture_resource
    cdr::write_header(&mut w, &header); // texture: CompressedImage
    w.string("");
    w.bytes(&[]);
    w.u32(0); // uv_coordinates
    w.string(""); // text
    w.string(""); // mesh_resource
    w.string(""); // mesh_file.filename
    w.bytes(&[]);
    w.bool(false);
    w.finish()
}

fn point_cloud(points: &[crate::geom::Point2], frame: &str, stamp_ns: u64) -> Vec<u8> {
    let mut data = Vec::with_capacity(points.len() * 12);
    for p in points {
        for v in [p.x as f32, p.y as f32, 0.0] {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    let mut w = Writer::new();
    w.reserve(data.len() + 200);
    cdr::write_header(&mut w, &header_at(frame, stamp_ns));
    w.u32(1); // height
    w.u32(points.len() as u32); // width
    w.u32(3);
    for (i, name) in ["x", "y", "z"].iter().enumerate() {
        w.string(name);
        w.u32(4 * i as u32);
        w.u8(7); // FLOAT32
        w.u32(1);
    }
    w.bool(false);
    w.u32(12);
    w.u32(data.len() as u32);
    w.bytes(&data);
    w.bool(true);
    w.finish()
}

fn scene_update(
    segments: &[Segment],
    frame: &str,
    stamp_ns: u64,
    metadata: &[(&str, String)],
) -> Vec<u8> {
    let points: Vec<_> = segments
        .iter()
        .flat_map(|s| [s.start, s.end])
        .map(|p| json!({"x": p.x, "y": p.y, "z": 0.0}))
        .collect();
    let [r, g, b, a] = COLOR;
    let zero = json!({"sec": 0, "nsec": 0});
    let time = json!({"sec": stamp_ns / 1_000_000_000, "nsec": stamp_ns % 1_000_000_000});
    let msg = json!({
        "deletions": [],
        "entities": [{
            "timestamp": time, "frame_id": frame, "id": "linemap", "lifetime": zero,
            "frame_locked": false,
            "metadata": metadata.iter().map(|(k, v)| json!({"key": k, "value": v})).collect::<Vec<_>>(),
            "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
            "lines": [{
                "type": 2,
                "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                         "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                "thickness": LINE_WIDTH_M, "scale_invariant": false,
                "points": points, "color": {"r": r, "g": g, "b": b, "a": a},
                "colors": [], "indices": [],
            }],
            "triangles": [], "texts": [], "models": [],
        }],
    });
    msg.to_string().into_bytes()
}

/// The map as an MCAP file (see the module docs): `segments` and the static `points` in
/// `frame`, stamped `stamp_ns`, with `metadata` (method, segments, error) on the scene
/// entity.
pub fn to_mcap(
    segments: &[Segment],
    points: &[crate::geom::Point2],
    frame: &str,
    stamp_ns: u64,
    metadata: &[(&str, String)],
) -> Result<Vec<u8>> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("ros2")
        .library(concat!("linemap ", env!("CARGO_PKG_VERSION")))
        .create(std::io::Cursor::new(Vec::new()))
        .map_err(mcap_error)?;
    let none = std::collections::BTreeMap::new();
    let scene = w
        .add_schema(SCENE_UPDATE, "jsonschema", scene_update_schema().as_bytes())
        .map_err(mcap_error)?;
    let markers = w
        .add_schema(MARKER_ARRAY, "ros2msg", marker_array_schema().as_bytes())
        .map_err(mcap_error)?;
    let cloud = w
        .add_schema(POINT_CLOUD2, "ros2msg", point_cloud2_schema().as_bytes())
        .map_err(mcap_error)?;
    let channels = [
        (
            scene,
            "/linemap/scene",
            "json",
            scene_update(segments, frame, stamp_ns, metadata),
        ),
        (
            markers,
            "/linemap/markers",
            "cdr",
            marker_array(segments, frame, stamp_ns),
        ),
        (
            cloud,
            "/linemap/points",
            "cdr",
            point_cloud(points, frame, stamp_ns),
        ),
    ];
    for (seq, (schema, topic, encoding, data)) in channels.into_iter().enumerate() {
        let ch = w
            .add_channel(schema, topic, encoding, &none)
            .map_err(mcap_error)?;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq as u32 + 1,
                log_time: stamp_ns,
                publish_time: stamp_ns,
            },
            &data,
        )
        .map_err(mcap_error)?;
    }
    w.finish().map_err(mcap_error)?;
    Ok(w.into_inner().into_inner())
}
