//! Times the kernels of one incremental run on a dataset: back-substitution of the final R,
//! repeated, against a dense dot product over as many scalars in the same process (the ratio is
//! what to compare across machines), and the Givens updates (from the run's statistics).
//!
//! `cargo run --release --example solve_timing -- datasets/manhattanOlson3500.txt`
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "datasets/manhattanOlson3500.txt".into());
    let dataset = isam::io::read(std::path::Path::new(&path), None)?;
    let params = isam::IsamParams { final_batch: false, ..Default::default() };
    let run = isam::runner::run_incremental(&dataset, &params, |_, _| {})?;
    let r = run.solver.sqrt_information();
    let mut theta = vec![0.0; r.dim()];
    // The fastest of 10 batches of 50 solves (the machine's noise only ever adds time).
    let reps = 50;
    let mut per = f64::INFINITY;
    for _ in 0..10 {
        let t = std::time::Instant::now();
        for _ in 0..reps {
            r.back_substitute(&mut theta).map_err(|p| format!("{p:?}"))?;
        }
        per = per.min(t.elapsed().as_secs_f64() / reps as f64);
    }
    println!("R: n = {}, nnz = {}; back-substitution {:.1} us ({:.2} ns per nonzero)", r.dim(), r.nnz(), per * 1e6, per * 1e9 / r.nnz() as f64);
    // Calibration: one dense dot product over as many scalars as R has nonzeros.
    let a: Vec<f64> = (0..r.nnz()).map(|i| (i % 7) as f64).collect();
    let b: Vec<f64> = (0..r.nnz()).map(|i| (i % 5) as f64).collect();
    let mut s = 0.0;
    let mut dense = f64::INFINITY;
    for _ in 0..10 {
        let t = std::time::Instant::now();
        for _ in 0..reps {
            // four partial sums, as the solve's kernels keep (a single running sum would time the
            // latency of one addition per scalar, not the memory)
            let mut acc = [0.0f64; 4];
            let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
            let tail: f64 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
            for (x, y) in ca.zip(cb) {
                for ((acc, x), y) in acc.iter_mut().zip(x).zip(y) {
                    *acc += x * y;
                }
            }
            s += acc.iter().sum::<f64>() + tail;
        }
        dense = dense.min(t.elapsed().as_secs_f64() / reps as f64);
    }
    println!("dense dot over nnz(R) scalars: {:.1} us ({:.2} ns per scalar), ratio sparse/dense {:.1} [{s}]", dense * 1e6, dense * 1e9 / r.nnz() as f64, per / dense);
    println!("incremental run: {:.3} s, givens {:.3} s, solve {:.3} s", run.stats.total_seconds, run.stats.phase_seconds.givens, run.stats.phase_seconds.solve);
    Ok(())
}
