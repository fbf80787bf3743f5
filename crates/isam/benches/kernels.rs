//! Criterion micro-benchmarks of iSAM's kernels on the final system of two bundled datasets
//! (Manhattan 3500, pose graph; Victoria Park, poses + landmarks).
//!
//! For each dataset the whole incremental run is done once, twice: with `final_batch: false` (R as
//! the Givens updates left it since the last periodic reordering: fill-in included) and with
//! `final_batch: true` (R just refactored in a fresh block COLAMD order). Measured:
//!
//! - `back_substitute/{incremental,batch}`: Rθ = d on the final R (the per-step full solution);
//! - `givens_add_rows/last_factor`: the Givens update of one measurement row block (the system's last
//!   factor again, an odometry / landmark row at the bottom of R) on a clone of R; the clone is
//!   set-up, not measured;
//! - `incremental_500_steps`: the whole incremental run of the first 500 steps (Givens updates,
//!   back-substitution every step, 5 batch steps at 100, 200, ... 500), the end-to-end figure;
//! - `colamd`: block COLAMD over the factor graph's patterns (most recent pose constrained last, as
//!   in a batch step);
//! - `cholesky_factor` / `qr_factor`: batch factorization of the linearized system in the final
//!   batch ordering by block Cholesky of AᵀA vs QR by Givens rotations into an empty R;
//! - `covariances_all_marginals`: the marginals of all variables (one bottom-up sweep of the exact
//!   recursion, fresh cache each iteration).
//!
//! `cargo bench -p isam` (about 2 minutes; sample size 10, 2 s measurement per benchmark).
//! `cargo bench -p isam -- --quick` for a quicker pass; a filter selects benchmarks, e.g.
//! `cargo bench -p isam -- manhattan/cholesky`.

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use isam::sparse::{SqrtInformation, Workspace};
use isam::{IsamParams, Key};
use std::path::{Path, PathBuf};
use std::time::Duration;

fn dataset_path(name: &str) -> PathBuf {
    // Benches run with the package directory as working directory; the datasets are at the root.
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets").join(name)
}

struct Prepared {
    name: &'static str,
    dataset: isam::io::Dataset,
    incremental: isam::Isam,
    batch: isam::Isam,
}

fn prepare(name: &'static str, file: &str) -> Prepared {
    let dataset = isam::io::read(&dataset_path(file), None).expect("read dataset");
    let run = |final_batch: bool| {
        let params = IsamParams { final_batch, ..Default::default() };
        isam::runner::run_incremental(&dataset, &params, |_, _| {}).expect("incremental run").solver
    };
    let incremental = run(false);
    let batch = run(true);
    Prepared { name, dataset, incremental, batch }
}

fn first_steps(dataset: &isam::io::Dataset, n: usize) -> isam::io::Dataset {
    let steps = dataset.steps();
    let end = steps[n.min(steps.len()) - 1].end;
    let mut d = dataset.clone();
    d.entries.truncate(end);
    d
}

fn bench_dataset(c: &mut Criterion, p: &Prepared) {
    let mut g = c.benchmark_group(p.name);
    g.sample_size(10).measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500));

    // Back-substitution on the final R, both states.
    for (label, solver) in [("incremental", &p.incremental), ("batch", &p.batch)] {
        let r = solver.sqrt_information();
        let mut theta = vec![0.0; r.dim()];
        g.bench_function(format!("back_substitute/{label}"), |b| {
            b.iter(|| {
                r.back_substitute(black_box(&mut theta)).expect("nonsingular R");
            })
        });
    }

    // Givens update of one row block: the last factor of the system once more, on a clone of R.
    {
        let solver = &p.incremental;
        let system = solver.linear_system().expect("linear system");
        let (positions, lin) = system.last().expect("factors");
        let r = solver.sqrt_information();
        let mut ws = Workspace::default();
        g.bench_function("givens_add_rows/last_factor", |b| {
            b.iter_batched_ref(
                || r.clone(),
                |rc| black_box(rc.add_linearized_rows(positions, lin, &mut ws)),
                BatchSize::LargeInput,
            )
        });
    }

    // The whole incremental run of the first 500 steps.
    {
        let head = first_steps(&p.dataset, 500);
        let params = IsamParams { final_batch: false, ..Default::default() };
        g.bench_function("incremental_500_steps", |b| {
            b.iter(|| {
                let run = isam::runner::run_incremental(&head, &params, |_, _| {}).expect("run");
                black_box(run.stats.nnz_r)
            })
        });
    }

    // Block COLAMD over the graph (last pose constrained last).
    {
        let graph = p.batch.graph();
        let last: Vec<usize> = p.batch.last_pose_key().and_then(|k: Key| graph.index_of(k)).into_iter().collect();
        g.bench_function("colamd", |b| {
            b.iter(|| black_box(isam::ordering::colamd(graph.num_variables(), graph.patterns(), &last).expect("colamd")))
        });
    }

    // Batch factorization of the linearized system in the final batch ordering: Cholesky vs QR.
    {
        let solver = &p.batch;
        let system = solver.linear_system().expect("linear system");
        let dims = solver.graph().dims_by_position(&solver.ordering().order);
        g.bench_function("cholesky_factor", |b| {
            b.iter(|| black_box(SqrtInformation::cholesky(&dims, &system).expect("factor")))
        });
        g.bench_function("qr_factor", |b| b.iter(|| black_box(SqrtInformation::qr(&dims, &system))));
    }

    // All marginal covariances (fresh cache each time).
    {
        let solver = &p.batch;
        g.bench_function("covariances_all_marginals", |b| {
            b.iter(|| {
                let mut cov = isam::covariance::Covariances::of(solver).expect("covariances");
                black_box(cov.all_marginals().len())
            })
        });
    }
    g.finish();
}

fn kernels(c: &mut Criterion) {
    for (name, file) in [("manhattan", "manhattanOlson3500.txt"), ("victoria", "victoriaPark.txt")] {
        let p = prepare(name, file);
        let r = p.incremental.sqrt_information();
        let rb = p.batch.sqrt_information();
        eprintln!(
            "{name}: n = {}, nnz(R) incremental = {}, after final batch = {}, factors = {}",
            r.dim(),
            r.nnz(),
            rb.nnz(),
            p.batch.graph().num_factors()
        );
        bench_dataset(c, &p);
    }
}

criterion_group!(benches, kernels);
criterion_main!(benches);
