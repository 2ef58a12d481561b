//! Pass-through (issue 2): every input message reaches the output unchanged (channel, schema,
//! sequence, times, bytes), whatever the input's chunking — and input chunks are copied as
//! they are, still compressed, when their ids allow it.

mod common;
use common::*;

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

/// One message as the tests compare it: topic, schema name, sequence, log and publish time,
/// bytes.
type Msg = (String, String, u32, u64, u64, Vec<u8>);

fn messages(path: &Path) -> Vec<Msg> {
    let buf = std::fs::read(path).unwrap();
    let mut v: Vec<Msg> = mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (
                m.channel.topic.clone(),
                m.channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                m.sequence,
                m.log_time,
                m.publish_time,
                m.data.into_owned(),
            )
        })
        .collect();
    v.sort();
    v
}

/// The topic of every channel in a file's summary, sorted (a topic twice = two channels).
fn channel_topics(path: &Path) -> Vec<String> {
    let b = std::fs::read(path).unwrap();
    let s = mcap::Summary::read(&b).unwrap().unwrap();
    let mut t: Vec<String> = s.channels.values().map(|c| c.topic.clone()).collect();
    t.sort();
    t
}

/// The chunk records of a file, as bytes.
fn chunks(path: &Path) -> Vec<Vec<u8>> {
    let buf = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().unwrap();
    summary
        .chunk_indexes
        .iter()
        .map(|c| {
            let start = c.chunk_start_offset as usize;
            buf[start..start + c.chunk_length as usize].to_vec()
        })
        .collect()
}

/// How the sample is rewritten.
#[derive(Clone, Copy, Debug)]
enum Flavour {
    Lz4,
    Uncompressed,
    Unchunked,
    /// zstd chunks, channel and schema ids in the range dgkf keeps for its own channels.
    HighIds,
}

/// The shipped sample rewritten in `flavour` (same messages, sequences and times).
fn rewrite(dir: &Path, flavour: Flavour) -> PathBuf {
    let out = dir.join(format!("{flavour:?}.mcap"));
    let buf = std::fs::read(root().join("data/sample.mcap")).unwrap();
    let f = std::io::BufWriter::new(std::fs::File::create(&out).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(match flavour {
            Flavour::Lz4 => Some(mcap::Compression::Lz4),
            Flavour::Uncompressed | Flavour::Unchunked => None,
            Flavour::HighIds => Some(mcap::Compression::Zstd),
        })
        .use_chunks(!matches!(flavour, Flavour::Unchunked))
        .chunk_size(Some(64 * 1024))
        .create(f)
        .unwrap();
    let mut ids: BTreeMap<String, u16> = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        let n = ids.len() as u16;
        let id = *ids.entry(m.channel.topic.clone()).or_insert_with(|| {
            let s = m.channel.schema.as_ref().unwrap();
            let meta = BTreeMap::new();
            if matches!(flavour, Flavour::HighIds) {
                let sid = w
                    .add_schema_with_id(0xFFF0 - n, &s.name, &s.encoding, &s.data)
                    .unwrap();
                w.add_channel_with_id(
                    0xFFFF - n,
                    sid,
                    &m.channel.topic,
                    &m.channel.message_encoding,
                    &meta,
                )
                .unwrap()
            } else {
                let sid = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
                w.add_channel(sid, &m.channel.topic, &m.channel.message_encoding, &meta)
                    .unwrap()
            }
        });
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    w.finish().unwrap();
    out
}

/// The output's messages on the input's topics.
fn passed(out: &Path, input: &[Msg]) -> Vec<Msg> {
    let topics: HashSet<&str> = input.iter().map(|m| m.0.as_str()).collect();
    messages(out)
        .into_iter()
        .filter(|m| topics.contains(m.0.as_str()))
        .collect()
}

fn forward_headings(out: &Path) -> Vec<(u64, serde_json::Value)> {
    read_mcap(out).0["/dgkf/forward/heading"].messages.clone()
}

#[test]
fn input_chunks_are_copied_verbatim() {
    let dir = tempfile::tempdir().unwrap();
    let input = root().join("data/sample.mcap");
    let out = dir.path().join("out.mcap");
    process(&input, &out, &["--smooth"]);
    let copied: HashSet<Vec<u8>> = chunks(&out).into_iter().collect();
    let originals = chunks(&input);
    assert!(!originals.is_empty());
    for c in &originals {
        assert!(
            copied.contains(c),
            "an input chunk is not in the output as it was"
        );
    }
    let inp = messages(&input);
    assert_eq!(passed(&out, &inp), inp);
    // The same channel ids as in the input.
    let ib = std::fs::read(&input).unwrap();
    let ob = std::fs::read(&out).unwrap();
    let is = mcap::Summary::read(&ib).unwrap().unwrap();
    let os = mcap::Summary::read(&ob).unwrap().unwrap();
    for (id, c) in &is.channels {
        assert_eq!(os.channels[id].topic, c.topic);
    }
    // Statistics count every message, passed through or our own.
    let stats = os.stats.as_ref().unwrap();
    assert_eq!(stats.message_count as usize, messages(&out).len());
    // Without pass-through: no input channel, no input chunk.
    let bare = dir.path().join("bare.mcap");
    process(&input, &bare, &["--smooth", "--no-passthrough"]);
    assert!(passed(&bare, &inp).is_empty());
    let bare_chunks: HashSet<Vec<u8>> = chunks(&bare).into_iter().collect();
    assert!(originals.iter().all(|c| !bare_chunks.contains(c)));
    assert_eq!(forward_headings(&bare), forward_headings(&out));
}

#[test]
fn every_input_layout_passes_through_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let reference = dir.path().join("reference.out.mcap");
    process(&root().join("data/sample.mcap"), &reference, &["--smooth"]);
    let expected = forward_headings(&reference);
    for flavour in [
        Flavour::Lz4,
        Flavour::Uncompressed,
        Flavour::Unchunked,
        Flavour::HighIds,
    ] {
        let input = rewrite(dir.path(), flavour);
        let out = dir.path().join(format!("{flavour:?}.out.mcap"));
        process(&input, &out, &["--smooth"]);
        let inp = messages(&input);
        assert_eq!(passed(&out, &inp), inp, "{flavour:?}");
        assert_eq!(forward_headings(&out), expected, "{flavour:?}");
        let originals = chunks(&input);
        let copied: HashSet<Vec<u8>> = chunks(&out).into_iter().collect();
        let verbatim = originals.iter().filter(|c| copied.contains(*c)).count();
        match flavour {
            // Ids in dgkf's range: renumbered, so copied message by message.
            Flavour::HighIds => {
                assert_eq!(verbatim, 0);
                // One channel per topic, as in the reference output: no id was shared.
                assert_eq!(channel_topics(&out), channel_topics(&reference));
            }
            Flavour::Unchunked => assert!(originals.is_empty()),
            _ => assert_eq!(verbatim, originals.len(), "{flavour:?}"),
        }
    }
}

/// Re-processing an output (issue 14): its earlier `/dgkf/*` channels are replaced, not passed
/// through beside the new ones — each output topic is one channel with one run's messages, the
/// input's own channels pass through unchanged, and the headings are those of the first run.
#[test]
fn reprocessing_an_output_replaces_its_dgkf_channels() {
    let dir = tempfile::tempdir().unwrap();
    let sample = root().join("data/sample.mcap");
    let once = dir.path().join("once.mcap");
    let twice = dir.path().join("twice.mcap");
    let thrice = dir.path().join("thrice.mcap");
    process(&sample, &once, &["--smooth"]);
    process(&once, &twice, &["--smooth"]);
    process(&twice, &thrice, &[]);
    let channels = channel_topics;
    assert_eq!(channels(&twice), channels(&once));
    // Without --smooth the earlier smoothed channels go too: every /dgkf/* channel is this run's.
    let expected: Vec<String> = channels(&once)
        .into_iter()
        .filter(|t| !t.starts_with("/dgkf/smoothed/"))
        .collect();
    assert_eq!(channels(&thrice), expected);
    let not_ours = |p: &Path| -> Vec<Msg> {
        messages(p)
            .into_iter()
            .filter(|m| !m.0.starts_with("/dgkf/"))
            .collect()
    };
    assert_eq!(not_ours(&twice), messages(&sample));
    assert_eq!(not_ours(&thrice), messages(&sample));
    for p in [&twice, &thrice] {
        let (ch, _) = read_mcap(p);
        assert_eq!(ch["/dgkf/forward/heading"].messages.len(), 1200, "{p:?}");
    }
    assert_eq!(forward_headings(&twice), forward_headings(&once));
    assert_eq!(forward_headings(&thrice), forward_headings(&once));
}
