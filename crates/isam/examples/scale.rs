//! Time per step and peak memory over one long incremental run, printed as it goes (the scale
//! figure of a 100 000-pose problem, which takes long enough that a figure at the end alone would
//! say nothing until then).
//!
//! ```text
//! cargo run --release -p isam --example scale -- FILE [--every N] [--threshold T] [--reorder-fill F] [--reorder-cost F] [--reorder-every N]
//! ```
//!
//! Every N steps (default 1000) one CSV line on stdout, flushed: steps done, seconds so far, mean
//! and largest milliseconds per step over the last N steps, nnz(R), and the process's peak
//! resident memory in MB (VmHWM of /proc/self/status, Linux). `--threshold`, `--reorder-fill` and
//! `--reorder-cost` set `IsamParams::propagation_threshold`, `reorder_fill_factor` and
//! `reorder_cost_factor`, `--reorder-every` the batch interval (default 100, the paper's). A simulated world to run it on:
//! `isam simulate manhattan --poses 100000 --seed 1 --out m100k.txt`.
use std::io::Write;

/// The peak resident set size in MB, if /proc says it.
fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mut path = None;
    let mut every = 1000usize;
    let mut params = isam::IsamParams::default();
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--every" => every = value("--every")?.parse()?,
            "--threshold" => params.propagation_threshold = value("--threshold")?.parse()?,
            "--reorder-fill" => params.reorder_fill_factor = value("--reorder-fill")?.parse()?,
            "--reorder-cost" => params.reorder_cost_factor = value("--reorder-cost")?.parse()?,
            "--reorder-every" => params.reorder_every = value("--reorder-every")?.parse()?,
            _ if path.is_none() && !a.starts_with("--") => path = Some(a),
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let path = path.ok_or("usage: scale FILE [--every N] [--threshold T] [--reorder-fill F] [--reorder-cost F] [--reorder-every N]")?;
    params.validate()?;
    let dataset = isam::io::read(std::path::Path::new(&path), None)?;
    let start = std::time::Instant::now();
    let mut out = std::io::stdout().lock();
    writeln!(out, "steps,seconds,mean_step_ms,max_step_ms,nnz_r,peak_rss_mb")?;
    let (mut window_sum, mut window_max, mut done) = (0.0f64, 0.0f64, 0usize);
    let run = isam::runner::run_incremental(&dataset, &params, |stats, total| {
        done += 1;
        window_sum += stats.seconds_total;
        window_max = window_max.max(stats.seconds_total);
        if done % every == 0 || done == total {
            let n = if done % every == 0 { every } else { done % every };
            let rss = peak_rss_mb().map_or_else(|| "nan".to_string(), |m| format!("{m:.0}"));
            let _ = writeln!(out, "{done},{:.2},{:.3},{:.3},{},{rss}", start.elapsed().as_secs_f64(), 1e3 * window_sum / n as f64, 1e3 * window_max, stats.nnz_r);
            let _ = out.flush();
            window_sum = 0.0;
            window_max = 0.0;
        }
    })?;
    eprintln!(
        "{path}: {} steps in {:.1} s, normalized chi2 {:.6}, nnz(R) {}, peak RSS {:.0} MB",
        run.stats.steps,
        run.stats.total_seconds,
        run.stats.normalized_chi2,
        run.stats.nnz_r,
        peak_rss_mb().unwrap_or(f64::NAN)
    );
    Ok(())
}
