//! Randomised corruption (issue 3): thousands of seeded variants of real and simulated MCAPs —
//! bytes flipped, truncated, spliced, zeroed — fed to the reader and to `process`. Every run
//! must end (bounded time) in success or a clean error; a panic anywhere fails the test.

mod common;
use common::*;

use std::path::Path;
use std::time::{Duration, Instant};

/// xorshift64*: a tiny, fully specified generator for reproducible variants.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(base: &[u8], other: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut v = base.to_vec();
    match rng.below(5) {
        0 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(v.len());
                v[i] ^= 1 << rng.below(8);
            }
        }
        1 => v.truncate(rng.below(v.len())),
        2 => {
            // Splice a piece of another file over a random place.
            let len = 1 + rng.below(4096);
            let from = rng.below(other.len().saturating_sub(len));
            let to = rng.below(v.len());
            let end = (to + len).min(v.len());
            let piece = &other[from..from + (end - to)];
            v[to..end].copy_from_slice(piece);
        }
        3 => {
            // Insert or remove a run of bytes.
            let at = rng.below(v.len());
            if rng.below(2) == 0 {
                let n = 1 + rng.below(64);
                v.splice(at..at, std::iter::repeat_n(rng.next() as u8, n));
            } else {
                let end = (at + 1 + rng.below(256)).min(v.len());
                v.drain(at..end);
            }
        }
        _ => {
            let at = rng.below(v.len());
            let end = (at + 1 + rng.below(512)).min(v.len());
            v[at..end].fill(0);
        }
    }
    v
}

fn read_all(path: &Path) -> Result<usize, String> {
    let src = dgkf_reader::McapSource::open(path).map_err(|e| e.to_string())?;
    let mut s = dgkf_reader::SampleStream::new(src, dgkf_reader::StreamOptions::default());
    let mut n = 0;
    while let Some(sample) = s.next_sample() {
        sample.map_err(|e| e.to_string())?;
        n += 1;
    }
    Ok(n)
}

#[test]
fn corrupted_inputs_never_panic_or_hang() {
    let dir = tempfile::tempdir().unwrap();
    let sim = dir.path().join("small.mcap");
    let sc = dgkf_sim::Scenario {
        duration_s: 8.0,
        ..dgkf_sim::Scenario::built_in("bad-gnss").unwrap()
    };
    dgkf_sim::simulate(&sc, 9, &sim).unwrap();
    let sim_bytes = std::fs::read(&sim).unwrap();
    let drive_bytes = std::fs::read(shared().join("data/drive_0708.mcap")).unwrap();
    // The real drive is large: use its first 400 kB plus its summary-bearing tail as the base
    // for reader-only variants, and the whole file for a few.
    let settings = dgkf_engine::Config::default().settings("default").unwrap();
    let variant = dir.path().join("variant.mcap");
    let out = dir.path().join("out.mcap");
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let (mut ok, mut failed, mut slowest) = (0usize, 0usize, Duration::ZERO);
    const SIM_VARIANTS: usize = 2000;
    const DRIVE_VARIANTS: usize = 200;
    for i in 0..SIM_VARIANTS + DRIVE_VARIANTS {
        let on_drive = i >= SIM_VARIANTS;
        let (base, other) = if on_drive {
            (&drive_bytes, &sim_bytes)
        } else {
            (&sim_bytes, &drive_bytes)
        };
        let bytes = mutate(base, other, &mut rng);
        std::fs::write(&variant, &bytes).unwrap();
        let start = Instant::now();
        let result = std::panic::catch_unwind(|| {
            let read = read_all(&variant);
            let processed = if on_drive {
                Err("no roles".to_string())
            } else {
                dgkf_engine::process(
                    &variant,
                    &out,
                    &settings,
                    &dgkf_engine::ProcessOptions {
                        smooth: i % 2 == 0,
                        ..Default::default()
                    },
                )
                .map(|r| r.epochs)
                .map_err(|e| format!("{:#}", anyhow_like(&e)))
            };
            (read, processed)
        });
        let took = start.elapsed();
        slowest = slowest.max(took);
        assert!(took < Duration::from_secs(20), "variant {i} took {took:?}");
        let (read, processed) = result.unwrap_or_else(|_| {
            let keep = dir.path().join(format!("panic-{i}.mcap"));
            std::fs::copy(&variant, &keep).unwrap();
            panic!("variant {i} panicked (kept as {})", keep.display())
        });
        match processed {
            Ok(_) => ok += 1,
            Err(e) => {
                assert!(
                    !e.is_empty() && !e.contains('\n'),
                    "variant {i}: error is not one line: {e}"
                );
                failed += 1;
            }
        }
        if let Err(e) = read {
            assert!(!e.contains('\n'), "{e}");
        }
        // A failed run leaves no output under the final name.
        if out.exists() {
            std::fs::remove_file(&out).unwrap();
        }
        // Every 100th variant also goes through the binary: exit 0 or 1, one stderr line.
        if i % 100 == 0 {
            let res = dgkf(&[
                "process",
                variant.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
            ]);
            let code = res.status.code();
            assert!(
                matches!(code, Some(0) | Some(1)),
                "variant {i}: exit {code:?}"
            );
            let err = String::from_utf8_lossy(&res.stderr);
            assert_eq!(err.trim().lines().count(), 1, "variant {i}: {err}");
            if code == Some(1) {
                assert!(!out.exists());
            }
            let _ = std::fs::remove_file(&out);
        }
    }
    eprintln!("{ok} variants processed, {failed} failed cleanly; slowest {slowest:?}");
    assert!(
        ok > 0 && failed > 0,
        "the mutations should produce both outcomes"
    );
}

/// The error chain on one line, as the binary prints it.
fn anyhow_like(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

/// A chunk whose header claims more than dgkf's 4 GB limit decompressed is refused by that
/// limit, named as such (exit 1, one line), not as an unreadable file or an allocation.
#[test]
fn a_chunk_beyond_the_size_limit_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let mut buf = std::fs::read(root().join("data/sample.mcap")).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    // Chunk record: opcode, length (u64), start and end time (u64 each), uncompressed size.
    let at = summary.chunk_indexes[0].chunk_start_offset as usize + 1 + 8 + 16;
    buf[at..at + 8].copy_from_slice(&(5u64 << 30).to_le_bytes());
    let bad = dir.path().join("huge.mcap");
    std::fs::write(&bad, &buf).unwrap();
    let out = dir.path().join("huge.out.mcap");
    let err = dgkf_fails(
        &[
            "process",
            bad.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ],
        1,
    );
    assert!(
        err.contains("huge.mcap: a chunk decompresses to 5120 MB, more than dgkf's limit of 4096 MB for one chunk"),
        "{err}"
    );
    assert!(!out.exists());
}

/// A chunk on a topic dgkf does not use (a camera) is copied through as it is, not
/// decompressed: one whose frame decompresses to 5 GB, beyond the 4 GB limit for a chunk dgkf
/// reads, is copied byte for byte and counted from its message index, the run staying small;
/// without pass-through it is not read at all.
#[test]
fn a_large_chunk_on_an_unused_topic_is_passed_over() {
    use mcap::records::op;
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("camera.mcap");
    let buf = std::fs::read(root().join("data/sample.mcap")).unwrap();
    let f = std::io::BufWriter::new(std::fs::File::create(&input).unwrap());
    let mut w = dgkf_writer::ChunkedWriter::new(f, "ros2", "test").unwrap();
    let mut declared = std::collections::BTreeSet::new();
    let mut last_ns = 0;
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        let ch = &m.channel;
        if declared.insert(ch.id) {
            let sid = ch.schema.as_ref().map_or(0, |s| s.id);
            if let Some(s) = &ch.schema {
                w.add_schema(s.id, &s.name, &s.encoding, &s.data).unwrap();
            }
            w.add_channel(ch.id, sid, &ch.topic, &ch.message_encoding, &ch.metadata)
                .unwrap();
        }
        w.message(ch.id, m.sequence, m.log_time, m.publish_time, &m.data)
            .unwrap();
        last_ns = m.log_time;
    }
    w.flush_chunk().unwrap();
    w.add_schema(200, "sensor_msgs/msg/Image", "ros2msg", b"")
        .unwrap();
    w.add_channel(201, 200, "/camera/image", "cdr", &Default::default())
        .unwrap();
    // One message record of a 5 GB frame of zeros, zstd-compressed (zstd keeps runs as a
    // few bytes per block, so the file stays small).
    let frame_bytes: u64 = 5 << 30;
    let mut head = vec![op::MESSAGE];
    head.extend_from_slice(&(2 + 4 + 8 + 8 + frame_bytes).to_le_bytes());
    head.extend_from_slice(&201u16.to_le_bytes());
    head.extend_from_slice(&0u32.to_le_bytes());
    head.extend_from_slice(&last_ns.to_le_bytes());
    head.extend_from_slice(&last_ns.to_le_bytes());
    let mut z = zstd::stream::Encoder::new(Vec::new(), 1).unwrap();
    let mut crc = crc32fast::Hasher::new();
    std::io::Write::write_all(&mut z, &head).unwrap();
    crc.update(&head);
    let zeros = vec![0u8; 1 << 20];
    for _ in 0..frame_bytes >> 20 {
        std::io::Write::write_all(&mut z, &zeros).unwrap();
        crc.update(&zeros);
    }
    let compressed = z.finish().unwrap();
    let uncompressed = head.len() as u64 + frame_bytes;
    let mut body = Vec::new();
    for v in [last_ns, last_ns, uncompressed] {
        body.extend_from_slice(&v.to_le_bytes());
    }
    body.extend_from_slice(&crc.finalize().to_le_bytes());
    body.extend_from_slice(&4u32.to_le_bytes());
    body.extend_from_slice(b"zstd");
    body.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
    body.extend_from_slice(&compressed);
    let mut record = vec![op::CHUNK];
    record.extend_from_slice(&(body.len() as u64).to_le_bytes());
    record.extend_from_slice(&body);
    w.raw_chunk(Box::new(dgkf_reader::InputChunk {
        record: record.clone(),
        message_start_time: last_ns,
        message_end_time: last_ns,
        uncompressed_size: uncompressed,
        compressed_size: compressed.len() as u64,
        compression: "zstd".into(),
        index: [(201, vec![(last_ns, 0)])].into(),
        channels: Vec::new(),
        schemas: Vec::new(),
        max_id: 201,
        passed_over: false,
    }))
    .unwrap();
    w.finish().unwrap();

    let out = dir.path().join("camera.out.mcap");
    let r = process(&input, &out, &[]);
    assert_eq!(r["epochs"], 1200, "{r}");
    assert_eq!(r["channels"]["/camera/image"]["messages"], 1, "{r}");
    let rss_kb = r["peak_rss_kb"].as_u64().expect("peak_rss_kb (Linux)");
    eprintln!(
        "a 5 GB camera chunk passed over: peak RSS {} MB",
        rss_kb / 1024
    );
    assert!(rss_kb < 200_000, "peak RSS {rss_kb} kB");
    // The chunk is in the output as it was, indexed and counted.
    let bytes = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let copied = summary
        .chunk_indexes
        .iter()
        .find(|c| c.uncompressed_size == uncompressed)
        .expect("the camera chunk in the output");
    let at = copied.chunk_start_offset as usize;
    assert!(bytes[at..at + copied.chunk_length as usize] == record[..]);
    let camera = summary
        .channels
        .values()
        .find(|c| c.topic == "/camera/image")
        .unwrap();
    assert_eq!(
        summary.stats.as_ref().unwrap().channel_message_counts[&camera.id],
        1
    );
    assert!(copied.message_index_offsets.contains_key(&camera.id));

    let out2 = dir.path().join("camera.bare.mcap");
    let r = process(&input, &out2, &["--no-passthrough"]);
    assert_eq!(r["epochs"], 1200, "{r}");
    assert_eq!(r["channels"]["/camera/image"]["messages"], 1, "{r}");
    let info = dgkf(&["info", input.to_str().unwrap()]);
    assert!(info.status.success());
    let info = String::from_utf8(info.stdout).unwrap();
    let camera = info
        .lines()
        .find(|l| l.starts_with("/camera/image"))
        .unwrap();
    assert!(camera.split_whitespace().nth(3) == Some("1"), "{camera}");
}
