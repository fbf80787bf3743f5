//! The two-thread back-substitution along the elimination tree gives bit-for-bit the solution of the
//! sequential one (the same operations per row, in an order that respects every dependency).

use isam::sparse::schedule::Split;
use std::path::PathBuf;

#[test]
fn split_back_substitution_equals_sequential() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../datasets/manhattanOlson3500.txt");
    let dataset = isam::io::read(&path, None).unwrap();
    for final_batch in [false, true] {
        let params = isam::IsamParams { final_batch, ..Default::default() };
        let run = isam::runner::run_incremental(&dataset, &params, |_, _| {}).unwrap();
        let r = run.solver.sqrt_information();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let split = pool.install(|| Split::find(r)).expect("Manhattan's R splits over two threads");
        assert_eq!(split.top.len() + split.first.len() + split.second.len(), r.len());
        assert!(!split.first.is_empty() && !split.second.is_empty());
        let mut parallel = vec![0.0; r.dim()];
        pool.install(|| r.back_substitute_parallel(&mut parallel)).unwrap();
        let single = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        assert!(single.install(|| Split::find(r)).is_none());
        let mut sequential = vec![0.0; r.dim()];
        r.back_substitute(&mut sequential).unwrap();
        assert_eq!(parallel, sequential);
        // and it solves R θ = d
        let residual: f64 = r.multiply(&parallel).iter().zip(r.rhs_dense().iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(residual < 1e-9, "{residual}");
    }
}
