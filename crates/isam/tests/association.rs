//! Data association on simulated loops against the simulator's truth (paper V-A, V-E): ML beats NN,
//! ML exact and ML full make the same decisions (both use the exact marginals), the online run's
//! decisions are reproducible, and an association run refuses what it cannot do.

use isam::association::{accuracy, Accuracy, AssociationParams, Mode};
use isam::runner::{run_incremental_with, IncrementalOptions, IncrementalRun};
use isam::simulation::{simulate, Scenario, SimulationParams, Source};
use isam::{IsamParams, Key};
use std::collections::HashMap;

fn loop_dataset(seed: u64, poses: usize, landmarks: usize) -> (isam::io::Dataset, HashMap<usize, Option<Key>>) {
    let mut params = SimulationParams::new(Scenario::Loop);
    params.seed = seed;
    params.poses = Some(poses);
    params.landmarks = Some(landmarks);
    let sim = simulate(&params).unwrap();
    let truth = sim
        .truth
        .measurements
        .iter()
        .map(|m| (m.line, match m.source { Source::Landmark(j) => Some(Key::landmark(j)), Source::Spurious => None }))
        .collect();
    (isam::io::read_str(&sim.text, "loop.txt", None).unwrap(), truth)
}

fn associate(dataset: &isam::io::Dataset, mode: Mode) -> IncrementalRun {
    let options = IncrementalOptions { associate: Some(AssociationParams { mode, ..Default::default() }), ..Default::default() };
    run_incremental_with(dataset, &IsamParams::default(), options, |_, _| {}).unwrap()
}

fn score(run: &IncrementalRun, truth: &HashMap<usize, Option<Key>>) -> Accuracy {
    let pairs: Vec<(Option<Key>, Option<Key>)> =
        run.association.as_ref().unwrap().measurements().into_iter().map(|(line, _, ours)| (truth[&line], ours)).collect();
    accuracy(&pairs)
}

#[test]
fn ml_beats_nn_and_finds_the_map_on_a_simulated_loop() {
    let (dataset, truth) = loop_dataset(5, 200, 100);
    let nn = associate(&dataset, Mode::NearestNeighbour);
    let ml = associate(&dataset, Mode::MaximumLikelihood);
    let (a_nn, a_ml) = (score(&nn, &truth), score(&ml, &truth));
    let total = truth.len() as f64;
    let (c_nn, c_ml) = (a_nn.correct as f64 / total, a_ml.correct as f64 / total);
    eprintln!("nn {a_nn:?}\nml {a_ml:?}");
    assert!(c_ml > c_nn, "ML {c_ml} must beat NN {c_nn}");
    assert!(c_ml > 0.85, "ML correct {c_ml}");
    // most spurious measurements are refused, and the map has about the true landmarks
    assert!(a_ml.spurious_rejected as f64 > 0.7 * (a_ml.spurious_rejected + a_ml.spurious_accepted) as f64, "{a_ml:?}");
    let created = ml.stats.landmarks as f64;
    assert!(created >= 0.9 * a_ml.true_landmarks as f64 && created <= 1.4 * a_ml.true_landmarks as f64, "{created} vs {a_ml:?}");
    // the statistics say the same as the decisions
    let stats = &ml.stats;
    assert_eq!(stats.associated, Some(ml.association.as_ref().unwrap().stats.associated));
    assert!(stats.association_agreement.unwrap() > 0.8);
}

#[test]
fn ml_exact_and_ml_full_make_the_same_decisions() {
    let (dataset, _) = loop_dataset(7, 80, 40);
    let exact = associate(&dataset, Mode::MaximumLikelihoodExact);
    let full = associate(&dataset, Mode::MaximumLikelihoodFull);
    assert_eq!(exact.association.as_ref().unwrap().decisions, full.association.as_ref().unwrap().decisions);
    assert!((exact.stats.chi2 - full.stats.chi2).abs() <= 1e-9 * exact.stats.chi2);
    // and the run is reproducible bit for bit
    let again = associate(&dataset, Mode::MaximumLikelihoodExact);
    assert_eq!(again.stats.chi2.to_bits(), exact.stats.chi2.to_bits());
}

#[test]
fn association_refuses_checkpoints_and_bad_parameters() {
    let (dataset, _) = loop_dataset(1, 20, 10);
    let options = IncrementalOptions {
        associate: Some(AssociationParams::default()),
        checkpoint_every: 5,
        checkpoint: Some(std::env::temp_dir().join("isam-association-never.ckpt")),
        ..Default::default()
    };
    let e = run_incremental_with(&dataset, &IsamParams::default(), options, |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("checkpoint"), "{e}");
    for bad in [AssociationParams { gate: 1.0, ..Default::default() }, AssociationParams { covariance_scale: 0.0, ..Default::default() }] {
        let options = IncrementalOptions { associate: Some(bad), ..Default::default() };
        assert!(run_incremental_with(&dataset, &IsamParams::default(), options, |_, _| {}).is_err());
    }
}
