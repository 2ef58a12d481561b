//! Long inputs (issue 3): peak memory must not grow with log length. Simulates a 10 min and a
//! 3 h log and processes both with `--smooth`; the peak RSS the binary reports (`peak_rss_kb`,
//! Linux VmHWM) may differ by less than 2× while the input grows 18×. And large pass-through
//! data does not pile up between the threads (the second test).
//!
//! Ignored by default (it writes ~100 MB of temporary files and wants an optimised build);
//! `.ci/run` runs it: `cargo test --release --test memory -- --ignored`.

mod common;
use common::*;

fn run(dir: &std::path::Path, minutes: f64) -> (u64, u64) {
    let input = dir.join(format!("long-{minutes}.mcap"));
    let sc = dgkf_sim::Scenario {
        duration_s: minutes * 60.0,
        dg_period_s: 0.1,
        heading_period_s: 600.0,
        gnss_outlier_every: 0,
        gnss_outages: vec![],
        ..dgkf_sim::Scenario::built_in("reference").unwrap()
    };
    dgkf_sim::simulate(&sc, 5, &input).unwrap();
    let out = dir.join(format!("long-{minutes}.out.mcap"));
    let r = process(&input, &out, &["--smooth"]);
    let epochs = r["epochs"].as_u64().unwrap();
    let rss = r["peak_rss_kb"].as_u64().expect("peak_rss_kb (Linux)");
    std::fs::remove_file(&input).unwrap();
    std::fs::remove_file(&out).unwrap();
    (epochs, rss)
}

#[test]
#[ignore = "long: run by .ci/run with --release"]
fn peak_memory_does_not_grow_with_log_length() {
    let dir = tempfile::tempdir().unwrap();
    let (short_epochs, short_rss) = run(dir.path(), 10.0);
    let (long_epochs, long_rss) = run(dir.path(), 180.0);
    eprintln!(
        "10 min: {short_epochs} epochs, peak {short_rss} kB; 3 h: {long_epochs} epochs, peak {long_rss} kB"
    );
    assert!(long_epochs as f64 > 10.0 * short_epochs as f64);
    assert!(
        (long_rss as f64) < 2.0 * short_rss as f64,
        "peak RSS grew from {short_rss} kB to {long_rss} kB"
    );
}

/// Large pass-through data (issue 2's bounded memory): the shipped sample after 120
/// incompressible 1 MB messages on a camera-like channel, in 1 MB chunks (a ~125 MB log). The
/// chunks travel between the threads in batches bounded in bytes as well as items (batches of
/// 256 items alone would carry all 120 chunks at once), so the peak stays under half the
/// log's size.
#[test]
#[ignore = "long: run by .ci/run with --release"]
fn large_pass_through_data_stays_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("big.mcap");
    let buf = std::fs::read(root().join("data/sample.mcap")).unwrap();
    let f = std::io::BufWriter::new(std::fs::File::create(&input).unwrap());
    let mut w = mcap::WriteOptions::new()
        .chunk_size(Some(1 << 20))
        .create(f)
        .unwrap();
    let cam_schema = w.add_schema("raw", "", b"").unwrap();
    let cam = w
        .add_channel(cam_schema, "/camera", "raw", &Default::default())
        .unwrap();
    let mut ids = std::collections::BTreeMap::new();
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut image = vec![0u8; 1 << 20];
    for (n, m) in mcap::MessageStream::new(&buf).unwrap().enumerate() {
        let m = m.unwrap();
        let id = copied_channel(&mut w, &mut ids, &m.channel);
        for _ in 0..if n == 0 { 120 } else { 0 } {
            for b in image.chunks_exact_mut(8) {
                // xorshift64: incompressible bytes.
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                b.copy_from_slice(&state.to_le_bytes());
            }
            put(&mut w, cam, 0, m.log_time, &image);
        }
        put(&mut w, id, m.sequence, m.log_time, &m.data);
    }
    w.finish().unwrap();
    drop(w);
    let size_kb = std::fs::metadata(&input).unwrap().len() / 1024;
    let out = dir.path().join("big.out.mcap");
    let r = process(&input, &out, &["--smooth"]);
    let rss = r["peak_rss_kb"].as_u64().expect("peak_rss_kb (Linux)");
    eprintln!("log {size_kb} kB with 1 MB pass-through messages: peak {rss} kB");
    assert_eq!(r["channels"]["/camera"]["messages"], 120);
    assert!(
        rss < size_kb / 2,
        "peak RSS {rss} kB for a {size_kb} kB log"
    );
}

/// A valid chunk larger than the reader's old 256 MB record limit (one 260 MB message on a
/// topic dgkf does not use, in an uncompressed chunk) is read and passed through (before: "not
/// a readable MCAP file"); the limit now is the file's length for a record, and 4 GB
/// decompressed for a chunk, named as such when a chunk claims more.
#[test]
#[ignore = "long: run by .ci/run with --release"]
fn a_chunk_over_256_mb_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("huge-chunk.mcap");
    let buf = std::fs::read(root().join("data/sample.mcap")).unwrap();
    let f = std::io::BufWriter::new(std::fs::File::create(&input).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(1 << 20))
        .create(f)
        .unwrap();
    let schema = w.add_schema("raw", "", b"").unwrap();
    let lidar = w
        .add_channel(schema, "/lidar/sweep", "raw", &Default::default())
        .unwrap();
    let mut ids = std::collections::BTreeMap::new();
    for (n, m) in mcap::MessageStream::new(&buf).unwrap().enumerate() {
        let m = m.unwrap();
        let id = copied_channel(&mut w, &mut ids, &m.channel);
        if n == 10 {
            put(&mut w, lidar, 0, m.log_time, &vec![7u8; 260 << 20]);
        }
        put(&mut w, id, m.sequence, m.log_time, &m.data);
    }
    w.finish().unwrap();
    drop(w);
    let out = dir.path().join("huge-chunk.out.mcap");
    let r = process(&input, &out, &[]);
    assert_eq!(r["channels"]["/lidar/sweep"]["messages"], 1, "{r}");
    assert_eq!(r["epochs"], 1200);
    let (ch, _) = read_mcap(&out);
    assert!(ch.contains_key("/lidar/sweep"));
}
