//! Issue 32 item 6: fuzzing that reaches inside a bag's compressed chunks. Two seeded
//! mutators over ROS 2 bags of the office log (zstd, lz4, uncompressed chunks, and no
//! chunks):
//!
//! - **structure-aware** ([`mutate_records`]): a chunk is decompressed, its records
//!   (opcode, length, body) are mutated (a length set to 0, off by one, past the
//!   chunk or to `u64::MAX`; an opcode changed; a message's channel, stamp or CDR
//!   data changed, a 32-bit count in it made huge; records dropped, repeated or
//!   swapped; the records cut short), then compressed again with the chunk's codec
//!   and the chunk's header rewritten to match (its uncompressed size true or not, its
//!   CRC cleared so the damage reaches the record parser). In a bag without chunks
//!   the top-level records are mutated the same way.
//! - **compressed bytes** ([`mutate_compressed`]): bits flipped, bytes zeroed,
//!   inserted or removed inside a chunk's compressed data, the chunk's lengths kept or
//!   made to match, its CRC kept or cleared.
//!
//! Every case is loaded from memory and, one in four, from a file (a bag in a file is
//! read record by record, another path); a loaded bag is built with one of the three
//! methods. Each must give a value or an error naming the file: a panic fails the
//! case (with its seed), an abort ends the test binary, and the slowest case's time is
//! printed (a hang would not end). The normal suite runs 60 cases of each mutator; the
//! long run is `LINEMAP_FUZZ_CASES=N cargo test --release --test integration
//! fuzz_bag::long -- --ignored --nocapture` (N cases of each mutator per codec).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::time::{Duration, Instant};

use linemap::io::{IoConfig, load, load_bytes};

use crate::damage::Rng;

/// A top-level or chunk record: opcode and body (the length is the body's).
#[derive(Debug, Clone)]
struct Record {
    op: u8,
    body: Vec<u8>,
    /// A length written in place of the body's, to damage it.
    len: Option<u64>,
}

/// The records in `bytes` (opcode, u64 length, body), as far as they parse.
fn parse(bytes: &[u8]) -> Vec<Record> {
    split(bytes).0
}

/// [`parse`], and the bytes after the last whole record (a bag's closing magic).
fn split(bytes: &[u8]) -> (Vec<Record>, Vec<u8>) {
    let mut out = Vec::new();
    let mut pos = 0;
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        let Some(end) = (pos + 9).checked_add(len).filter(|&e| e <= bytes.len()) else {
            break;
        };
        out.push(Record {
            op: bytes[pos],
            body: bytes[pos + 9..end].to_vec(),
            len: None,
        });
        pos = end;
    }
    (out, bytes[pos..].to_vec())
}

fn serialise(records: &[Record]) -> Vec<u8> {
    let mut out = Vec::new();
    for r in records {
        out.push(r.op);
        out.extend(r.len.unwrap_or(r.body.len() as u64).to_le_bytes());
        out.extend(&r.body);
    }
    out
}

/// A chunk record's body split into its header fields and its compressed records.
struct Chunk {
    /// Start and end times, uncompressed size, CRC.
    fixed: [u8; 28],
    compression: String,
    data: Vec<u8>,
}

impl Chunk {
    fn parse(body: &[u8]) -> Option<Chunk> {
        let name_len = u32::from_le_bytes(body.get(28..32)?.try_into().ok()?) as usize;
        let name = body.get(32..32 + name_len)?;
        let at = 32 + name_len;
        let len = u64::from_le_bytes(body.get(at..at + 8)?.try_into().ok()?) as usize;
        Some(Chunk {
            fixed: body[..28].try_into().ok()?,
            compression: String::from_utf8(name.to_vec()).ok()?,
            data: body.get(at + 8..at + 8 + len)?.to_vec(),
        })
    }

    fn body(&self) -> Vec<u8> {
        let mut out = self.fixed.to_vec();
        out.extend((self.compression.len() as u32).to_le_bytes());
        out.extend(self.compression.as_bytes());
        out.extend((self.data.len() as u64).to_le_bytes());
        out.extend(&self.data);
        out
    }

    fn set_uncompressed(&mut self, size: u64, crc: u32) {
        self.fixed[16..24].copy_from_slice(&size.to_le_bytes());
        self.fixed[24..28].copy_from_slice(&crc.to_le_bytes());
    }

    fn decompress(&self) -> Option<Vec<u8>> {
        match self.compression.as_str() {
            "" => Some(self.data.clone()),
            "zstd" => zstd::decode_all(self.data.as_slice()).ok(),
            "lz4" => {
                let mut out = Vec::new();
                let mut d = lz4::Decoder::new(self.data.as_slice()).ok()?;
                std::io::copy(&mut d, &mut out).ok()?;
                Some(out)
            }
            _ => None,
        }
    }

    fn compress(&self, records: &[u8]) -> Vec<u8> {
        match self.compression.as_str() {
            "zstd" => zstd::encode_all(records, 3).unwrap(),
            "lz4" => {
                let mut e = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
                std::io::Write::write_all(&mut e, records).unwrap();
                let (out, res) = e.finish();
                res.unwrap();
                out
            }
            _ => records.to_vec(),
        }
    }
}

/// Lengths that broke or could break a reader.
fn nasty_len(rng: &mut Rng, real: usize) -> u64 {
    let real = real as u64;
    match rng.below(7) {
        0 => 0,
        1 => real.saturating_sub(1),
        2 => real + 1,
        3 => real + 1 + rng.below(1 << 20) as u64,
        4 => u64::MAX,
        5 => u64::MAX / 2 + rng.below(1000) as u64,
        _ => u32::MAX as u64,
    }
}

/// One to three edits of `records`: lengths, opcodes, message data, order.
fn mutate_list(rng: &mut Rng, records: &mut Vec<Record>) {
    for _ in 0..1 + rng.below(3) {
        if records.is_empty() {
            return;
        }
        let i = rng.below(records.len());
        match rng.below(8) {
            0 => records[i].len = Some(nasty_len(rng, records[i].body.len())),
            1 => {
                records[i].op =
                    [0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x07, 0x08, 0x0F, 0xFF][rng.below(10)]
            }
            2 | 3 => mutate_body(rng, &mut records[i].body),
            4 => drop(records.remove(i)),
            5 => {
                let r = records[i].clone();
                records.insert(rng.below(records.len() + 1), r);
            }
            6 => {
                let j = rng.below(records.len());
                records.swap(i, j);
            }
            _ => {
                let keep = rng.below(records[i].body.len() + 1);
                records[i].body.truncate(keep);
            }
        }
    }
}

/// A record's body edited: a huge or random 32-bit count (a CDR sequence length, a
/// string length, a channel id) at a random aligned place, bytes flipped or zeroed.
fn mutate_body(rng: &mut Rng, body: &mut [u8]) {
    if body.len() < 4 {
        return;
    }
    let at = rng.below(body.len() - 3) & !3;
    match rng.below(4) {
        0 => {
            let v = [u32::MAX, 0x8000_0000, 0x4000_0000, 1 << 20, 0][rng.below(5)];
            body[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        1 => body[at..at + 4].copy_from_slice(&(rng.below(1 << 16) as u32).to_le_bytes()),
        2 => body[at] ^= 1 << rng.below(8),
        _ => {
            let end = (at + 1 + rng.below(16)).min(body.len());
            body[at..end].fill(0);
        }
    }
}

/// The chunk records of `top`, by index.
fn chunk_indices(top: &[Record]) -> Vec<usize> {
    (0..top.len()).filter(|&i| top[i].op == 0x06).collect()
}

/// `bag` with a chunk's records mutated and compressed again (or, without chunks, its
/// top-level records mutated); see the module docs.
fn mutate_records(bag: &[u8], rng: &mut Rng) -> Vec<u8> {
    let (mut top, tail) = split(&bag[8..]);
    let chunks = chunk_indices(&top);
    if chunks.is_empty() {
        // Keep the header record first, so the damage is past it.
        let mut rest = top.split_off(1.min(top.len()));
        mutate_list(rng, &mut rest);
        top.extend(rest);
    } else {
        let i = chunks[rng.below(chunks.len())];
        let mut chunk = Chunk::parse(&top[i].body).unwrap();
        let mut records = parse(&chunk.decompress().unwrap());
        mutate_list(rng, &mut records);
        let mut raw = serialise(&records);
        if rng.below(4) == 0 {
            raw.truncate(rng.below(raw.len() + 1));
        }
        chunk.data = chunk.compress(&raw);
        let size = match rng.below(4) {
            0 => nasty_len(rng, raw.len()),
            _ => raw.len() as u64,
        };
        chunk.set_uncompressed(size, 0);
        top[i].body = chunk.body();
    }
    let mut out = bag[..8].to_vec();
    out.extend(serialise(&top));
    out.extend(tail);
    out
}

/// `bag` with a chunk's compressed bytes mutated; see the module docs.
fn mutate_compressed(bag: &[u8], rng: &mut Rng) -> Vec<u8> {
    let (mut top, tail) = split(&bag[8..]);
    let chunks = chunk_indices(&top);
    let i = chunks[rng.below(chunks.len())];
    let mut chunk = Chunk::parse(&top[i].body).unwrap();
    let data = &mut chunk.data;
    for _ in 0..1 + rng.below(3) {
        let at = rng.below(data.len().max(1));
        match rng.below(4) {
            0 if !data.is_empty() => data[at] ^= 1 << rng.below(8),
            1 => {
                let end = (at + 1 + rng.below(16)).min(data.len());
                data[at..end].fill(0);
            }
            2 => {
                let n = 1 + rng.below(16);
                let bytes: Vec<u8> = (0..n).map(|_| rng.below(256) as u8).collect();
                data.splice(at..at, bytes);
            }
            _ => {
                let end = (at + 1 + rng.below(16)).min(data.len());
                data.drain(at..end);
            }
        }
    }
    if rng.below(2) == 0 {
        let size = u64::from_le_bytes(chunk.fixed[16..24].try_into().unwrap());
        chunk.set_uncompressed(size, 0);
    }
    let body = chunk.body();
    if rng.below(3) == 0 {
        // The chunk's record length left as it was: the next record is misplaced.
        top[i].len = Some(top[i].body.len() as u64);
    }
    top[i].body = body;
    let mut out = bag[..8].to_vec();
    out.extend(serialise(&top));
    out.extend(tail);
    out
}

/// The seed bags: the first 60 scans of the office log in small chunks of each codec,
/// and without chunks.
fn seed_bags() -> Vec<(&'static str, Vec<u8>)> {
    let scans: Vec<_> = crate::damage::office().into_iter().take(60).collect();
    let one =
        linemap::io::ros2::write_bag(&scans, &linemap::io::ros2::BagOptions { compression: None })
            .unwrap();
    let rewrite = |compression: Option<mcap::Compression>, chunked: bool| {
        let mut w = mcap::WriteOptions::new()
            .compression(compression)
            .use_chunks(chunked)
            .chunk_size(Some(8 << 10))
            .profile("ros2")
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        for m in mcap::MessageStream::new(&one).unwrap() {
            w.write(&m.unwrap()).unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    };
    vec![
        ("zstd", rewrite(Some(mcap::Compression::Zstd), true)),
        ("lz4", rewrite(Some(mcap::Compression::Lz4), true)),
        ("uncompressed chunks", rewrite(None, true)),
        ("no chunks", rewrite(None, false)),
    ]
}

/// What a fuzz run met.
#[derive(Debug, Default)]
struct Tally {
    cases: usize,
    loaded: usize,
    refused: usize,
    built: usize,
    slowest: Duration,
}

/// Loads `bytes` (from memory, or from a file in `dir` when `from_file`) and builds a
/// loaded bag with `method`; a panic is returned as its message.
fn check(
    bytes: &[u8],
    from_file: bool,
    dir: &Path,
    method: linemap::Method,
    t: &mut Tally,
) -> Result<(), String> {
    let path = dir.join("fuzz.mcap");
    if from_file {
        std::fs::write(&path, bytes).unwrap();
    }
    let start = Instant::now();
    let run = catch_unwind(AssertUnwindSafe(|| {
        let loaded = if from_file {
            load(&path, &IoConfig::default())
        } else {
            load_bytes(bytes, &path, &IoConfig::default())
        };
        match loaded {
            Ok((input, stats)) => {
                let mut cfg = linemap::Config::default();
                cfg.extract.method = method;
                cfg.threads = 1;
                let built = linemap::pipeline::run_input(input, stats, &cfg).is_ok();
                Ok(built)
            }
            Err(e) => Err(e.to_string()),
        }
    }));
    t.slowest = t.slowest.max(start.elapsed());
    t.cases += 1;
    match run {
        Ok(Ok(built)) => {
            t.loaded += 1;
            t.built += usize::from(built);
            Ok(())
        }
        Ok(Err(e)) if e.contains("fuzz.mcap") => {
            t.refused += 1;
            Ok(())
        }
        Ok(Err(e)) => Err(format!("an error without the file name: {e}")),
        Err(p) => Err(format!(
            "panicked: {}",
            p.downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default()
        )),
    }
}

/// `cases` cases of each mutator on each seed bag, from `seed`.
fn fuzz_bags(cases: usize, seed: u64) -> Tally {
    let dir = tempfile::tempdir().unwrap();
    let methods = [
        linemap::Method::Incremental,
        linemap::Method::Offline,
        linemap::Method::Em,
    ];
    let mut t = Tally::default();
    for (b, (name, bag)) in seed_bags().iter().enumerate() {
        let chunked = !chunk_indices(&parse(&bag[8..])).is_empty();
        for k in 0..cases {
            for structured in [true, false] {
                if !structured && !chunked {
                    continue;
                }
                let case = seed ^ ((b as u64) << 40) ^ ((k as u64) << 1) ^ u64::from(structured);
                let mut rng = Rng(case.wrapping_mul(0x9E37_79B9_7F4A_7C15));
                let bad = if structured {
                    mutate_records(bag, &mut rng)
                } else {
                    mutate_compressed(bag, &mut rng)
                };
                let method = methods[rng.below(3)];
                let from_file = rng.below(4) == 0;
                if let Err(e) = check(&bad, from_file, dir.path(), method, &mut t) {
                    panic!("{name}, case {k} (seed {case:#x}, structured {structured}): {e}");
                }
            }
        }
    }
    t
}

/// The seed bags load whole, and the mutators change them.
#[test]
fn the_bag_mutators_reach_inside_chunks() {
    for (name, bag) in seed_bags() {
        let (top, tail) = split(&bag[8..]);
        assert_eq!(tail, linemap::io::ros2::MAGIC, "{name}");
        let mut again = serialise(&top);
        again.extend(&tail);
        assert_eq!(again, bag[8..], "{name}: records round-trip");
        let mut rng = Rng(7);
        let chunks = chunk_indices(&top);
        if let Some(&i) = chunks.first() {
            assert!(chunks.len() >= 4, "{name}: {} chunks", chunks.len());
            let chunk = Chunk::parse(&top[i].body).unwrap();
            let raw = chunk.decompress().unwrap();
            assert!(
                parse(&raw).iter().any(|r| r.op == 0x05),
                "{name}: messages in a chunk"
            );
            assert_eq!(parse(&chunk.decompress().unwrap()).len(), parse(&raw).len());
            assert_ne!(mutate_compressed(&bag, &mut rng), bag);
        }
        assert_ne!(mutate_records(&bag, &mut rng), bag, "{name}");
    }
}

/// The short seeded run of the normal suite.
#[test]
fn damaged_bags_never_panic() {
    let t = fuzz_bags(60, 0x32);
    eprintln!("bag fuzz: {t:?}");
    assert_eq!(t.cases, 60 * 7);
    assert!(t.refused > 0 && t.loaded > 0, "{t:?}");
}

/// The long run (see the module docs).
#[test]
#[ignore = "long fuzz run; see the module docs"]
fn long_bag_fuzz_run() {
    let n = std::env::var("LINEMAP_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let t = fuzz_bags(n, 0x3200);
    eprintln!("bag fuzz, {n} cases of each mutator per bag: {t:?}");
}
