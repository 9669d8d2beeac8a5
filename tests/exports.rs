//! Integration tests: the exports agree (one frame name in every output, DXF in metres
//! as a DXF library reads it, the map MCAP on the recording's timeline, GeoJSON in WGS
//! 84 with an origin).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::assert_success;

fn linemap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_linemap"))
}

fn office_log() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz")
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

/// Builds `input` with every export into `out`.
fn build_all(input: &Path, out: &Path, extra: &[&str]) {
    let st = linemap()
        .arg("build")
        .arg(input)
        .args(["-q", "--svg", "--dxf", "--geojson", "--mcap", "--ros-map"])
        .args(extra)
        .arg("--out-dir")
        .arg(out)
        .output()
        .unwrap();
    assert_success(&st);
}

/// The frame each output of the set `dir/stem.*` names, by output.
fn frames(dir: &Path, stem: &str) -> Vec<(&'static str, String)> {
    let p = |ext: &str| dir.join(format!("{stem}.{ext}"));
    let text = |ext: &str| std::fs::read_to_string(p(ext)).unwrap();
    let after = |t: &str, key: &str| -> String {
        let i = t.find(key).unwrap_or_else(|| panic!("{key} in {t}")) + key.len();
        t[i..].split(['"', '\n']).next().unwrap().to_string()
    };
    let mut out = vec![
        (
            "lines.json",
            json(&p("lines.json"))["frame"].as_str().unwrap().into(),
        ),
        (
            "geojson",
            json(&p("geojson"))["frame"].as_str().unwrap().into(),
        ),
        ("svg", after(&text("svg"), "data-frame=\"")),
        ("dxf", after(&text("dxf"), "frame: ")),
        ("map.yaml", after(&text("map.yaml"), "# frame: ")),
    ];
    let m = std::fs::read(p("mcap")).unwrap();
    for msg in mcap::MessageStream::new(&m).unwrap() {
        let msg = msg.unwrap();
        if msg.channel.topic == "/linemap/scene" {
            let scene: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
            out.push((
                "mcap scene",
                scene["entities"][0]["frame_id"].as_str().unwrap().into(),
            ));
        }
    }
    out
}

/// A CARMEN log's outputs all say `world`; the same log as a bag (its transforms from
/// `map`) all say `map`.
#[test]
fn every_output_names_the_same_frame() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bag = d.join("office.mcap");
    let st = linemap()
        .arg("convert")
        .arg(office_log())
        .arg("-o")
        .arg(&bag)
        .output()
        .unwrap();
    assert_success(&st);
    build_all(&office_log(), &d.join("log"), &[]);
    build_all(&bag, &d.join("bag"), &[]);
    for (out, want) in [("log", "world"), ("bag", "map")] {
        let got = frames(&d.join(out), "office.incremental");
        assert_eq!(got.len(), 6, "{got:?}");
        for (what, frame) in &got {
            assert_eq!(frame, want, "{out}: {what} names {frame}: {got:?}");
        }
    }
    let report = json(&d.join("bag/office.incremental.report.json"));
    assert_eq!(report["input"]["frame"], "map");
    // Without a geo origin the GeoJSON says its coordinates have no assumed CRS.
    let g = json(&d.join("bag/office.incremental.geojson"));
    assert!(g.get("crs").is_some_and(serde_json::Value::is_null), "{g}");
    assert_eq!(g["units"], "m");
}

/// The map MCAP is stamped inside the recording: at its last scan, not at 0.
#[test]
fn the_map_mcap_lies_on_the_recordings_timeline() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    build_all(&office_log(), d, &[]);
    let report = json(&d.join("office.incremental.report.json"));
    let stamps = report["input"]["stamps_s"].as_array().unwrap();
    let (first, last) = (stamps[0].as_f64().unwrap(), stamps[1].as_f64().unwrap());
    assert!(first >= 0.0 && last > first, "{stamps:?}");
    let m = std::fs::read(d.join("office.incremental.mcap")).unwrap();
    let mut n = 0;
    for msg in mcap::MessageStream::new(&m).unwrap() {
        let msg = msg.unwrap();
        // In nanoseconds: the log's stamps are whole microseconds.
        let (lo, hi) = ((first * 1e9).round() as u64, (last * 1e9).round() as u64);
        let t = msg.log_time;
        assert!(
            t >= lo && t <= hi && hi - t < 10_000,
            "{}: {t} ns outside {lo}..{hi}",
            msg.channel.topic
        );
        n += 1;
    }
    assert_eq!(n, 3);
}

/// `ezdxf`, the Python DXF library, reads the DXF as metres with every segment.
#[test]
fn a_dxf_library_reads_the_dxf_in_metres() {
    use std::io::Write;
    let ok = Command::new("python3")
        .args(["-c", "import ezdxf"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED a_dxf_library_reads_the_dxf_in_metres: needs python3 with ezdxf \
             (`pip install ezdxf`; .ci/run installs it)"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    build_all(&office_log(), d, &[]);
    let dxf = d.join("office.incremental.dxf");
    let script = "import sys, ezdxf\n\
                  doc = ezdxf.readfile(sys.argv[1])\n\
                  auditor = doc.audit()\n\
                  print(doc.units, doc.header.get('$MEASUREMENT'), \
                  len(doc.modelspace().query('LINE')), len(auditor.errors))\n";
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(&dxf)
        .output()
        .unwrap();
    assert_success(&out);
    let got = String::from_utf8(out.stdout).unwrap();
    let n = json(&d.join("office.incremental.lines.json"))["segments"]
        .as_array()
        .unwrap()
        .len();
    // ezdxf's units code 6 is metres; $MEASUREMENT 1 is metric; no audit errors.
    assert_eq!(got.trim(), format!("6 1 {n} 0"), "{got}");
}

/// With `--geo-origin` the GeoJSON is WGS 84 longitude and latitude: the map's origin
/// at the given place, and a segment's length on the Earth its length in the map.
#[test]
fn geojson_with_a_geo_origin_is_in_wgs84() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let st = linemap()
        .arg("build")
        .arg(office_log())
        .args(["-q", "--geo-origin", "48.0128,7.8353,90", "--out-dir"])
        .arg(d)
        .output()
        .unwrap();
    assert_success(&st);
    let g = json(&d.join("office.incremental.geojson"));
    let map = json(&d.join("office.incremental.lines.json"));
    assert_eq!(g["units"], "deg");
    assert!(g.get("crs").is_none(), "RFC 7946: no crs member");
    assert_eq!(g["geo_origin"]["lat_deg"], 48.0128);
    let segs = map["segments"].as_array().unwrap();
    let feats = g["features"].as_array().unwrap();
    assert_eq!(feats.len(), segs.len());
    // Metres per degree at 48.0128 N (WGS 84: the meridian and the parallel's radii).
    let (m_lat, m_lon) = (111_190.57, 74_606.89);
    for (f, s) in feats.iter().zip(segs) {
        let c = &f["geometry"]["coordinates"];
        let (lon, lat) = (c[0][0].as_f64().unwrap(), c[0][1].as_f64().unwrap());
        // Heading 90: map x is east, y north.
        let (x, y) = (
            s["start"][0].as_f64().unwrap(),
            s["start"][1].as_f64().unwrap(),
        );
        assert!(
            ((lon - 7.8353) * m_lon - x).abs() < 0.05 + x.abs() * 1e-3,
            "{lon} {x}"
        );
        assert!(
            ((lat - 48.0128) * m_lat - y).abs() < 0.05 + y.abs() * 1e-3,
            "{lat} {y}"
        );
        // The properties are lines.json's, by name.
        for key in ["support", "length_m", "r", "alpha", "cov"] {
            assert_eq!(f["properties"][key], s[key], "{key}");
        }
    }
}
