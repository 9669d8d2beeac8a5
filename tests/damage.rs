//! Issue 32: nothing a file holds breaks a run. Bags damaged inside a compressed chunk
//! (the chunk header intact, bits flipped or bytes zeroed in the compressed data, with
//! the chunk's CRC kept or cleared) load with the damaged chunks skipped and counted,
//! or fail with an error naming the file; they never panic or abort (they used to:
//! `memory allocation of 4651209609943093093 bytes failed`, or `capacity overflow`).

use std::ops::Range;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use linemap::io::ros2::{BagOptions, write_bag};
use linemap::io::{Input, IoConfig, LoadStats, load, load_bytes};
use linemap::scan::Scan;

/// The bundled office log's scans.
pub fn office() -> Vec<Scan> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz");
    match load(&path, &IoConfig::default()).unwrap() {
        (Input::Scans(s), _) => s,
        (Input::Points(_), _) => panic!("the office log has scans"),
    }
}

/// The office log as a bag (`linemap convert`'s writer), its messages rewritten into
/// chunks of about `chunk_bytes` so a bag holds many.
pub fn office_bag(compression: mcap::Compression, chunk_bytes: u64) -> Vec<u8> {
    let one = write_bag(
        &office(),
        &BagOptions {
            compression: Some(compression),
        },
    )
    .unwrap();
    let mut w = mcap::WriteOptions::new()
        .compression(Some(compression))
        .chunk_size(Some(chunk_bytes))
        .profile("ros2")
        .create(std::io::Cursor::new(Vec::new()))
        .unwrap();
    for m in mcap::MessageStream::new(&one).unwrap() {
        w.write(&m.unwrap()).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// A chunk of a bag: where its CRC field and its compressed data lie.
#[derive(Debug, Clone)]
pub struct ChunkAt {
    /// The 4 bytes of `uncompressed_crc`.
    pub crc: Range<usize>,
    /// The compressed records.
    pub data: Range<usize>,
}

/// The chunks of a whole bag, in file order.
pub fn chunks(bag: &[u8]) -> Vec<ChunkAt> {
    let u64_at = |p: usize| u64::from_le_bytes(bag[p..p + 8].try_into().unwrap()) as usize;
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= bag.len() && bag[pos] != 0x02 {
        let (op, len) = (bag[pos], u64_at(pos + 1));
        if op == 0x06 {
            // start, end, uncompressed size (8 bytes each), CRC, compression string.
            let crc = pos + 9 + 24;
            let name_len = u32::from_le_bytes(bag[crc + 4..crc + 8].try_into().unwrap());
            let size_at = crc + 8 + name_len as usize;
            let data = size_at + 8;
            out.push(ChunkAt {
                crc: crc..crc + 4,
                data: data..data + u64_at(size_at),
            });
        }
        pos += 9 + len;
    }
    out
}

/// SplitMix64, so every run damages the same bytes.
pub struct Rng(pub u64);

impl Rng {
    pub fn below(&mut self, n: usize) -> usize {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) % n as u64) as usize
    }
}

/// One damage done to a bag.
#[derive(Debug, Clone)]
pub struct Damage {
    /// The chunk damaged (index in file order).
    pub chunk: usize,
    /// Where the first damaged byte is, in the file.
    pub at: usize,
    /// A bit flipped (`Some(bit)`), or else `zeroed` bytes set to zero.
    pub bit: Option<u8>,
    /// Bytes zeroed.
    pub zeroed: usize,
    /// Whether the chunk's CRC was cleared (0: not checked), so only the decompressor
    /// and the records' own lengths can tell the damage.
    pub crc_cleared: bool,
}

impl Damage {
    /// Damage number `k` of the seeded sequence `seed` over `chunks`.
    pub fn nth(seed: u64, k: usize, chunks: &[ChunkAt]) -> Damage {
        let mut rng = Rng(seed ^ (k as u64).wrapping_mul(0x2545_F491_4F6C_DD1D));
        let chunk = rng.below(chunks.len());
        let data = &chunks[chunk].data;
        let at = data.start + rng.below(data.len());
        let flip = rng.below(2) == 0;
        Damage {
            chunk,
            at,
            bit: flip.then(|| rng.below(8) as u8),
            zeroed: if flip { 0 } else { 1 + rng.below(16) },
            crc_cleared: rng.below(2) == 0,
        }
    }

    /// `bag` with this damage done.
    pub fn apply(&self, bag: &[u8], chunks: &[ChunkAt]) -> Vec<u8> {
        let mut out = bag.to_vec();
        let c = &chunks[self.chunk];
        match self.bit {
            Some(b) => out[self.at] ^= 1 << b,
            None => out[self.at..(self.at + self.zeroed).min(c.data.end)].fill(0),
        }
        if self.crc_cleared {
            out[c.crc.clone()].fill(0);
        }
        out
    }
}

/// Loads `bytes` as `damaged.mcap`, a panic caught and returned as an `Err` text.
fn load_caught(bytes: &[u8]) -> Result<linemap::Result<(Vec<Scan>, LoadStats)>, String> {
    catch_unwind(AssertUnwindSafe(|| {
        load_bytes(bytes, Path::new("damaged.mcap"), &IoConfig::default()).map(|(i, s)| match i {
            Input::Scans(scans) => (scans, s),
            Input::Points(_) => panic!("a bag gives scans"),
        })
    }))
    .map_err(|p| {
        p.downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default()
    })
}

fn same_ranges(a: &[Scan], b: &[Scan]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.ranges_m.len() == y.ranges_m.len()
                && x.ranges_m
                    .iter()
                    .zip(&y.ranges_m)
                    .all(|(p, q)| p.to_bits() == q.to_bits())
        })
}

/// What loading the damaged bags gave.
#[derive(Debug, Default)]
struct Outcomes {
    /// Loaded, damaged chunks counted.
    counted: usize,
    /// Of those, chunks found damaged by a record's length (longer than the chunk):
    /// the case that used to abort.
    by_length: usize,
    /// Loaded, nothing counted, the scans the same as the whole bag's.
    unchanged: usize,
    /// Loaded, nothing counted, other scans (only where the CRC was cleared).
    undetected: usize,
    /// Refused with an error naming the file.
    refused: usize,
}

fn damage_many(compression: mcap::Compression, seed: u64, cases: usize) -> Outcomes {
    let bag = office_bag(compression, 16 << 10);
    let at = chunks(&bag);
    assert!(at.len() >= 8, "{} chunks", at.len());
    let (whole, _) = load_caught(&bag).unwrap().unwrap();
    let mut out = Outcomes::default();
    for k in 0..cases {
        let d = Damage::nth(seed, k, &at);
        let bad = d.apply(&bag, &at);
        let got = load_caught(&bad).unwrap_or_else(|p| panic!("{d:?}: panicked: {p}"));
        match got {
            Ok((scans, stats)) if stats.damaged_chunks > 0 => {
                let w = stats.warnings.join("; ");
                assert!(w.contains("damaged") && w.contains("skipped"), "{d:?}: {w}");
                assert!(scans.len() < whole.len(), "{d:?}: nothing skipped");
                out.counted += 1;
                out.by_length += usize::from(w.contains("length exceeds limit"));
            }
            Ok((scans, _)) if same_ranges(&scans, &whole) => out.unchanged += 1,
            Ok(_) => {
                assert!(d.crc_cleared, "{d:?}: other scans, yet the CRC was checked");
                out.undetected += 1;
            }
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains("damaged.mcap"), "{d:?}: {e}");
                out.refused += 1;
            }
        }
    }
    out
}

/// zstd and lz4 bags, damaged at seeded positions: each loads (the damaged chunk
/// skipped and counted, with a warning) or is refused naming the file; none panics.
/// With the CRC kept, every change to a chunk's records is caught by it.
#[test]
fn issue_32_damaged_chunks_are_skipped_and_counted() {
    for (compression, seed) in [(mcap::Compression::Zstd, 1), (mcap::Compression::Lz4, 2)] {
        let n = 300;
        let o = damage_many(compression, seed, n);
        assert_eq!(
            o.counted + o.unchanged + o.undetected + o.refused,
            n,
            "{o:?}"
        );
        // Most damage is found (the CRC, the decompressor or a record's length).
        assert!(o.counted >= n / 2, "{compression:?}: {o:?}");
        assert!(o.by_length > 0, "{compression:?}: {o:?}");
    }
}

/// The first `n` damages of the seeded sequence that loading finds by a record's
/// length (the bags that used to abort), as (bag bytes, damage).
fn length_damages(compression: mcap::Compression, seed: u64, n: usize) -> Vec<Vec<u8>> {
    let bag = office_bag(compression, 16 << 10);
    let at = chunks(&bag);
    (0..2000)
        .map(|k| Damage::nth(seed, k, &at).apply(&bag, &at))
        .filter(|bad| match load_caught(bad) {
            Ok(Ok((_, stats))) => stats.warnings.join(" ").contains("length exceeds limit"),
            _ => false,
        })
        .take(n)
        .collect()
}

/// `linemap build` on bags damaged so a record claims more than its chunk holds: each
/// builds (exit 0, not 101 or 134), with a warning naming the damaged chunk.
#[test]
fn issue_32_build_survives_damaged_chunks() {
    let dir = tempfile::tempdir().unwrap();
    for (compression, seed) in [(mcap::Compression::Zstd, 1), (mcap::Compression::Lz4, 2)] {
        let bags = length_damages(compression, seed, 2);
        assert_eq!(bags.len(), 2, "{compression:?}: too few such damages found");
        for (k, bad) in bags.iter().enumerate() {
            let path = dir.path().join(format!("{compression:?}-{k}.mcap"));
            std::fs::write(&path, bad).unwrap();
            let res = std::process::Command::new(env!("CARGO_BIN_EXE_linemap"))
                .arg("build")
                .arg(&path)
                .arg("--out-dir")
                .arg(dir.path().join("out"))
                .arg("--quiet")
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&res.stderr);
            assert_eq!(res.status.code(), Some(0), "{}: {err}", path.display());
            assert!(
                err.contains("is damaged and was skipped") && err.contains("length exceeds"),
                "{err}"
            );
        }
    }
}

fn build_batch(inputs: &[&Path], out: &Path) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_linemap"))
        .arg("build")
        .args(inputs)
        .arg("--out-dir")
        .arg(out)
        .arg("--quiet")
        .output()
        .unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// A batch with a damaged bag in the middle builds all three: the bag with its damaged
/// chunk counted in its report; with a bag that cannot be read in the middle, the other
/// two are built, `batch.json` lists all three with the middle one failed and naming
/// it, and the exit code is 1.
#[test]
fn issue_32_a_batch_goes_past_a_damaged_or_broken_bag() {
    let dir = tempfile::tempdir().unwrap();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let (first, last) = (data.join("circle.log.gz"), data.join("hall.log.gz"));
    let damaged = dir.path().join("damaged.mcap");
    let bad = length_damages(mcap::Compression::Zstd, 1, 1).remove(0);
    std::fs::write(&damaged, bad).unwrap();

    let out = dir.path().join("out");
    let res = build_batch(&[&first, &damaged, &last], &out);
    let err = String::from_utf8_lossy(&res.stderr);
    assert_eq!(res.status.code(), Some(0), "{err}");
    assert!(
        err.contains("damaged.mcap") && err.contains("is damaged and was skipped"),
        "{err}"
    );
    let batch = json(&out.join("batch.json"));
    assert_eq!(
        (batch["inputs"].as_u64(), batch["done"].as_u64()),
        (Some(3), Some(3))
    );
    assert_eq!(batch["failed"], 0, "{batch}");
    let report = json(&out.join("damaged.incremental.report.json"));
    assert!(
        report["input"]["damaged_chunks"].as_u64() >= Some(1),
        "{}",
        report["input"]
    );

    let broken = dir.path().join("broken.mcap");
    let mut bytes = linemap::io::ros2::MAGIC.to_vec();
    bytes.extend(std::iter::repeat_n(0xAB, 4000));
    std::fs::write(&broken, bytes).unwrap();
    let out = dir.path().join("out2");
    let res = build_batch(&[&first, &broken, &last], &out);
    let err = String::from_utf8_lossy(&res.stderr);
    assert_eq!(res.status.code(), Some(1), "{err}");
    assert!(err.contains("1 of 3 inputs failed"), "{err}");
    for built in [
        "circle.incremental.lines.json",
        "hall.incremental.lines.json",
    ] {
        assert!(out.join(built).is_file(), "{built}");
    }
    let batch = json(&out.join("batch.json"));
    assert_eq!(
        (batch["inputs"].as_u64(), batch["failed"].as_u64()),
        (Some(3), Some(1))
    );
    let entries = batch["entries"].as_array().unwrap();
    let oks: Vec<bool> = entries.iter().map(|e| e["ok"] == true).collect();
    assert_eq!(oks, [true, false, true]);
    assert!(
        entries[1]["error"]
            .as_str()
            .unwrap()
            .contains("broken.mcap"),
        "{}",
        entries[1]
    );
}
