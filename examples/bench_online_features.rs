//! Benchmark of the online tree features (`src/models/gbdt/online_features.rs`): the
//! feature matrix of many synthetic set-a-like stays at hourly label times, computed in
//! chunks of stays over scoped threads. Measures the features only, not boosting.
//!
//! The stays: D = 41 channels as set-a's (37 series, then 4 statics observed at 0 h),
//! `--hours` hourly bins; series channel c is observed in a bin with probability
//! `density * w_c`, the weights spread evenly over [0.1, 1.9] (mean 1: a few dense
//! channels like HR, many sparse ones like the labs), values standard normal; a bin with
//! no observation is no step (bin 0 always is one: the statics). Labels at hours
//! 1..=`labels`, the rows of `mortality_online`.
//!
//! Usage: cargo run --release --example bench_online_features -- [--stays N] [--labels L]
//!   [--hours H] [--density P] [--chunk C] [--threads T] [--seed S]
//! Prints one JSON line: the sizes, generation and feature seconds, peak RSS.

use std::time::Instant;

use anyhow::{bail, Context, Result};
use odegrud::data::batch::ChannelView;
use odegrud::data::Sequence;
use odegrud::models::gbdt::OnlineFeatures;
use odegrud::util::mem::peak_rss_bytes;
use odegrud::util::rng::Rng;

const SERIES: usize = 37;
const STATICS: usize = 4;

struct Args {
    stays: usize,
    labels: usize,
    hours: usize,
    density: f64,
    chunk: usize,
    threads: usize,
    seed: u64,
}

fn parse_args() -> Result<Args> {
    let mut a = Args { stays: 100_000, labels: 48, hours: 48, density: 0.15, chunk: 5_000, threads: 2, seed: 0 };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().with_context(|| format!("{flag} needs a value"))?;
        let bad = || anyhow::anyhow!("{flag} {value}: not a number");
        match flag.as_str() {
            "--stays" => a.stays = value.parse().map_err(|_| bad())?,
            "--labels" => a.labels = value.parse().map_err(|_| bad())?,
            "--hours" => a.hours = value.parse().map_err(|_| bad())?,
            "--density" => a.density = value.parse().map_err(|_| bad())?,
            "--chunk" => a.chunk = value.parse().map_err(|_| bad())?,
            "--threads" => a.threads = value.parse().map_err(|_| bad())?,
            "--seed" => a.seed = value.parse().map_err(|_| bad())?,
            _ => bail!("unknown flag {flag}: see the usage in examples/bench_online_features.rs"),
        }
    }
    if a.chunk == 0 || a.threads == 0 || a.hours == 0 {
        bail!("--chunk, --threads and --hours must be at least 1");
    }
    if !(0.0..=1.0 / 1.9).contains(&a.density) {
        bail!("--density {} must be in [0, 0.52] (the densest channel observes 1.9x it)", a.density);
    }
    Ok(a)
}

/// One synthetic stay (see the module docs).
fn stay(id: u32, a: &Args, rng: &mut Rng) -> Sequence {
    let d = SERIES + STATICS;
    let mut s = Sequence::empty(id, d);
    for b in 0..a.hours {
        let mut obs = Vec::new();
        for c in 0..SERIES {
            let w = 0.1 + 1.8 * c as f64 / (SERIES - 1) as f64;
            if rng.uniform() < a.density * w {
                obs.push((c, rng.normal() as f32));
            }
        }
        if b == 0 {
            obs.extend((SERIES..d).map(|c| (c, rng.normal() as f32)));
        }
        if !obs.is_empty() {
            s.push_step(b as f32, obs);
        }
    }
    s
}

fn main() -> Result<()> {
    let a = parse_args()?;
    let t0 = Instant::now();
    let mut rng = Rng::new(a.seed);
    let stays: Vec<Sequence> = (0..a.stays).map(|i| stay(i as u32 + 1, &a, &mut rng)).collect();
    let generate_s = t0.elapsed().as_secs_f64();
    let observations: usize = stays.iter().map(Sequence::observation_count).sum::<usize>() - a.stays * STATICS;
    let cells = (a.stays * a.hours * SERIES) as f64;

    let d = SERIES + STATICS;
    let names: Vec<String> = (0..d).map(|c| format!("c{c}")).collect();
    let is_static: Vec<bool> = (0..d).map(|c| c >= SERIES).collect();
    let features = OnlineFeatures::new(names, is_static, 60);
    let view = ChannelView { columns: (0..d).collect(), mean: vec![0.0; d], std: vec![1.0; d] };
    let f = features.width();
    let times: Vec<f32> = (1..=a.labels).map(|h| h as f32).collect();
    let per_stay = times.len() * f;

    // One buffer of a chunk's rows, reused; each thread fills a contiguous part of it.
    let mut buffer = vec![0f32; a.chunk.min(a.stays) * per_stay];
    let (mut features_s, mut checksum_s, mut checksum, mut missing) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for chunk in stays.chunks(a.chunk) {
        let out = &mut buffer[..chunk.len() * per_stay];
        let t = Instant::now();
        let per_thread = chunk.len().div_ceil(a.threads);
        std::thread::scope(|scope| -> Result<()> {
            let handles: Vec<_> = chunk
                .chunks(per_thread)
                .zip(out.chunks_mut(per_thread * per_stay))
                .map(|(part, rows)| {
                    let (features, view, times) = (&features, &view, &times);
                    scope.spawn(move || -> Result<()> {
                        let mut writer = features.writer(view)?;
                        for (seq, row) in part.iter().zip(rows.chunks_mut(per_stay)) {
                            writer.write(seq, times, row)?;
                        }
                        Ok(())
                    })
                })
                .collect();
            for h in handles {
                h.join().map_err(|_| anyhow::anyhow!("a feature thread panicked"))??;
            }
            Ok(())
        })?;
        features_s += t.elapsed().as_secs_f64();
        // Reading the chunk back: proof that it was written (and what it holds).
        let t = Instant::now();
        for &v in out.iter() {
            if v.is_nan() {
                missing += 1;
            } else {
                checksum += v as f64;
            }
        }
        checksum_s += t.elapsed().as_secs_f64();
    }
    let rows = a.stays * times.len();
    println!(
        "{}",
        serde_json::json!({
            "stays": a.stays, "label_times": a.labels, "hours": a.hours, "rows": rows, "columns": f,
            "observed_share": observations as f64 / cells, "steps_per_stay": stays.iter().map(Sequence::len).sum::<usize>() as f64 / a.stays as f64,
            "chunk_stays": a.chunk, "threads": a.threads, "chunk_mib": (buffer.len() * 4) as f64 / (1024.0 * 1024.0),
            "full_matrix_gib": (rows * f * 4) as f64 / (1024.0 * 1024.0 * 1024.0),
            "generate_seconds": generate_s, "feature_seconds": features_s, "read_back_seconds": checksum_s,
            "rows_per_second": rows as f64 / features_s, "missing_share": missing as f64 / (rows * f) as f64, "checksum": checksum,
            "peak_rss_mib": peak_rss_bytes().unwrap_or(0) as f64 / (1024.0 * 1024.0),
        })
    );
    Ok(())
}
