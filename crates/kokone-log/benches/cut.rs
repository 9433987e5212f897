//! `kokone cut` on a big recording: `cargo bench -p kokone-log --bench cut`.
//!
//! The benchmark first writes a 1 GiB recording into a temporary folder (1 KiB random, so
//! incompressible, payloads on `/log` — the cut does not look inside them —, 1 MiB per second of
//! log time over 1 024 s, zstd chunks of 256 KiB as every Kokone file), then cuts 1 s out of its middle through the chunk index, from file to
//! file, as the command does (aim: under 1 s); and, for the ratio, reads the same slice the
//! way a reader without the index must: the whole file, message by message.

use std::collections::BTreeMap;
use std::fs::File;
use std::hint::black_box;
use std::io::{BufReader, BufWriter};

use criterion::{Criterion, criterion_group, criterion_main};
use kokone_log::cut::cut;
use kokone_log::filter::TopicFilter;
use kokone_log::{Recorder, Topic};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SECONDS: u64 = 1024;
const PER_SECOND: u64 = 1024;
const PAYLOAD: usize = 1024;

fn big_recording(path: &std::path::Path) {
    let file = BufWriter::new(File::create(path).unwrap_or_else(|e| panic!("{e}")));
    let mut recorder = Recorder::new(file, &BTreeMap::new()).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut payload = vec![0u8; PAYLOAD];
    for k in 0..SECONDS * PER_SECOND {
        let t = k * 1_000_000_000 / PER_SECOND;
        rng.fill(&mut payload[..]);
        recorder.write_raw(Topic::Log, t, &payload).unwrap_or_else(|e| panic!("{e}"));
    }
    recorder.finish().unwrap_or_else(|e| panic!("{e}"));
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let input = dir.path().join("big.mcap");
    big_recording(&input);
    let size = std::fs::metadata(&input).map(|m| m.len()).unwrap_or(0);
    assert!(size >= 1 << 30, "the recording is {size} bytes, not 1 GiB");
    let output = dir.path().join("slice.mcap");
    let (start_s, end_s) = (SECONDS as f64 / 2.0, SECONDS as f64 / 2.0 + 1.0);
    let mut group = c.benchmark_group("cut");
    group.sample_size(10);
    group.bench_function("cut 1 s from a 1 GiB recording (chunk index, file to file)", |b| {
        b.iter(|| {
            let input = BufReader::new(File::open(&input).unwrap_or_else(|e| panic!("{e}")));
            let out = BufWriter::new(File::create(&output).unwrap_or_else(|e| panic!("{e}")));
            let (_, report) =
                cut(input, out, start_s, end_s, &TopicFilter::default()).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(report.messages, PER_SECOND);
            black_box(report)
        })
    });
    group.bench_function("the same slice without the index: read the whole file", |b| {
        b.iter(|| {
            let bytes = std::fs::read(&input).unwrap_or_else(|e| panic!("{e}"));
            let rec = kokone_log::read(&bytes).unwrap_or_else(|e| panic!("{e}"));
            let lo = (start_s * 1e9) as u64;
            let hi = (end_s * 1e9) as u64;
            black_box(rec.messages.iter().filter(|m| m.log_time_ns >= lo && m.log_time_ns < hi).count())
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
