mod solver_oracle;
use isam::{Isam, IsamParams};
use solver_oracle::*;
#[test]
fn dbg() {
    for reorder in [3usize, 0] {
    let opts = GenOptions { poses: 15, three_d: false, noise: 0.005, init_perturbation: 0.01, ..GenOptions::default() };
    let problem = random_problem(8669745039100441865, &opts);
    let mut isam = Isam::new(IsamParams { reorder_every: reorder, ..IsamParams::default() }).unwrap();
    for (i, step) in problem.steps.iter().enumerate() {
        let st = feed(&mut isam, step).unwrap();
        let (a, b) = dense_system(&isam);
        let d = estimate_delta(&isam);
        let pred = (&a * &d - &b).norm_squared();
        println!("reorder {reorder} step {i} batch {} vars {} chi2 {:.4} predicted {:.4} |delta| {:.3e} meas {:?}", st.batch, step.variables.len(), isam.chi2().unwrap(), pred, d.amax(),
          step.measurements.iter().map(|m| format!("{:?}", m).split('(').next().unwrap().to_string()).collect::<Vec<_>>());
    }
    }
}
