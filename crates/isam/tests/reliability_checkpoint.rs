//! Saved state: a run saved at step k and continued from the file is bit-for-bit the uninterrupted
//! run; damaged files and user-defined factors are errors.

use isam::factors::{BetweenPose2, Factor, Prior, RobustKernel};
use isam::geometry::Pose2;
use isam::noise::Gaussian;
use isam::runner::{run_incremental_with, IncrementalOptions};
use isam::values::Variable;
use isam::{Error, Isam, IsamParams, Key};
use std::path::PathBuf;

mod support;
use support::dataset;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("isam-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn bits(v: &Variable) -> Vec<u64> {
    v.coordinates().iter().map(|c| c.to_bits()).collect()
}

fn assert_identical(a: &Isam, b: &Isam, ctx: &str) {
    assert_eq!(a.steps(), b.steps(), "{ctx}");
    assert_eq!(a.batch_steps(), b.batch_steps(), "{ctx}");
    assert_eq!(a.total_givens_rotations(), b.total_givens_rotations(), "{ctx}");
    assert_eq!(a.chi2().unwrap().to_bits(), b.chi2().unwrap().to_bits(), "{ctx}: chi2 {} vs {}", a.chi2().unwrap(), b.chi2().unwrap());
    let (ea, eb) = (a.estimate(), b.estimate());
    assert_eq!(ea.len(), eb.len(), "{ctx}");
    for (k, v) in ea.iter() {
        assert_eq!(bits(v), bits(eb.get(k).unwrap()), "{ctx}: {k}");
    }
    assert_eq!(a.sqrt_information(), b.sqrt_information(), "{ctx}: R differs");
    assert_eq!(a.ordering(), b.ordering(), "{ctx}");
}

/// Manhattan 3500 (2D, iSAM text) and sphere400 (3D) with robust costs: checkpoints every k steps,
/// resume from the last one, compare with the uninterrupted run.
#[test]
fn resumed_run_is_identical_to_uninterrupted() {
    let cases: &[(&str, usize, Option<RobustKernel>)] = &[
        ("manhattanOlson3500.txt", 1234, None), // between batch steps
        ("manhattanOlson3500.txt", 700, None),  // the next update is a batch step
        ("sphere400.txt", 77, Some(RobustKernel::Cauchy(1.0))),
    ];
    for &(name, every, robust) in cases {
        let d = dataset(name);
        let params = IsamParams::default();
        let opts = || IncrementalOptions { robust, ..IncrementalOptions::default() };
        let full = run_incremental_with(&d, &params, opts(), |_, _| {}).unwrap();
        let path = scratch(&format!("{name}.{every}.ckpt"));
        let _ = std::fs::remove_file(&path);
        let o = IncrementalOptions { checkpoint_every: every, checkpoint: Some(path.clone()), ..opts() };
        let with_ckpt = run_incremental_with(&d, &params, o, |_, _| {}).unwrap();
        assert_identical(&full.solver, &with_ckpt.solver, &format!("{name}: checkpointing changed the run"));
        let loaded = Isam::load(&path).unwrap();
        let k = loaded.steps();
        assert_eq!(k, d.steps().len() / every * every, "{name}");
        let dir = path.parent().unwrap();
        let leftovers: Vec<_> = std::fs::read_dir(dir).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().contains(".tmp")).collect();
        assert!(leftovers.is_empty(), "temporary file left behind: {leftovers:?}");
        let resumed = run_incremental_with(&d, &params, IncrementalOptions { resume: Some(loaded), ..opts() }, |_, _| {}).unwrap();
        assert_identical(&full.solver, &resumed.solver, &format!("{name} resumed at step {k}"));
        assert_eq!(full.stats.chi2.to_bits(), resumed.stats.chi2.to_bits());
        assert_eq!(full.stats.robust_chi2.map(f64::to_bits), resumed.stats.robust_chi2.map(f64::to_bits));
        eprintln!(
            "{name}: saved at step {k} of {}, resumed: chi2 {} (uninterrupted {}) — identical bits, R and ordering equal",
            d.steps().len(),
            resumed.stats.chi2,
            full.stats.chi2
        );
        // save/load round trip of the final state
        let p2 = scratch(&format!("{name}.final.ckpt"));
        resumed.solver.save(&p2).unwrap();
        assert_identical(&resumed.solver, &Isam::load(&p2).unwrap(), "final round trip");
    }
}

#[derive(Clone, Debug)]
struct MyFactor {
    keys: [Key; 1],
    noise: Gaussian,
}

impl Factor for MyFactor {
    fn keys(&self) -> &[Key] {
        &self.keys
    }
    fn noise(&self) -> &Gaussian {
        &self.noise
    }
    fn error(&self, v: &[&Variable], j: Option<&mut [Vec<f64>]>) -> isam::Result<Vec<f64>> {
        let p = v[0].as_pose2().unwrap();
        if let Some(j) = j {
            j[0].copy_from_slice(&[1.0, 0.0, 0.0]);
        }
        Ok(vec![p.x()])
    }
    fn name(&self) -> &str {
        "MyGps"
    }
}

#[test]
fn user_defined_factor_cannot_be_saved_and_damaged_files_are_errors() {
    let mut isam = Isam::new(IsamParams::default()).unwrap();
    isam.add_variable(Key::pose(0), Pose2::new(0.0, 0.0, 0.0)).unwrap();
    isam.add_factor(Box::new(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), Gaussian::unit(3)).unwrap())).unwrap();
    isam.add_variable(Key::pose(1), Pose2::new(1.0, 0.0, 0.0)).unwrap();
    isam.add_factor(Box::new(BetweenPose2::new(Key::pose(0), Key::pose(1), Pose2::new(1.0, 0.0, 0.5), Gaussian::unit(3)).unwrap()))
        .unwrap();
    isam.update().unwrap();
    let good = isam.to_checkpoint_bytes().unwrap();
    let text = String::from_utf8(good.clone()).unwrap();
    assert!(text.starts_with(&format!("{}\nversion {}\n", isam::solver::CHECKPOINT_MAGIC, isam::solver::CHECKPOINT_VERSION)));
    isam.add_factor(Box::new(MyFactor { keys: [Key::pose(1)], noise: Gaussian::unit(1) })).unwrap();
    let e = isam.save(scratch("user.ckpt")).unwrap_err().to_string();
    assert!(e.contains("MyGps") && e.contains("not registered") && e.contains("register_factor"), "{e}");
    eprintln!("user-defined factor: {e}");
    // truncated at every 97th byte, bad magic, future version, edited sizes: errors, no panic
    for cut in (0..good.len()).step_by(97) {
        assert!(Isam::from_checkpoint_bytes(&good[..cut]).is_err(), "truncated at {cut} accepted");
    }
    let e = Isam::from_checkpoint_bytes(b"hello\n").unwrap_err();
    eprintln!("bad magic: {e}");
    let future = text.replacen(&format!("version {}", isam::solver::CHECKPOINT_VERSION), "version 99", 1);
    assert_ne!(future, text);
    let e = Isam::from_checkpoint_bytes(future.as_bytes()).unwrap_err();
    assert!(e.to_string().contains("version 99"), "{e}");
    eprintln!("future version: {e}");
    let edited = text.replacen("\"pending\":{\"variables\":2", "\"pending\":{\"variables\":3", 1);
    assert_ne!(edited, text);
    let e = Isam::from_checkpoint_bytes(edited.as_bytes()).unwrap_err();
    eprintln!("inconsistent sizes: {e}");
    let path = scratch("missing.ckpt");
    let _ = std::fs::remove_file(&path);
    assert!(matches!(Isam::load(&path), Err(Error::Io { .. })));
    // the good bytes still load and continue
    let mut back = Isam::from_checkpoint_bytes(&good).unwrap();
    back.update().unwrap();
}

/// Every single-byte change of a checkpoint is refused (the checksum, issue 12 item 5): seeded
/// random flips over the whole file, headers included.
#[test]
fn every_single_byte_flip_is_refused() {
    let d = isam::io::read(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../datasets/manhattanOlson3500.txt")), None).unwrap();
    let mut isam = Isam::new(IsamParams { reorder_every: 20, ..Default::default() }).unwrap();
    let mut online = isam::runner::OnlineRun::new(isam, None, None).unwrap();
    for range in d.steps().into_iter().take(60) {
        online.step(&d.entries[range], &d.vertices, &d.path).unwrap();
    }
    let (solver, _) = online.finish().unwrap();
    isam = solver;
    let good = isam.to_checkpoint_bytes().unwrap();
    assert!(Isam::from_checkpoint_bytes(&good).is_ok());
    let mut rng = isam::testing::Rng::new(12);
    for _ in 0..600 {
        let mut bad = good.clone();
        let at = rng.below(bad.len());
        let flip = 1 + rng.below(255) as u8;
        bad[at] ^= flip;
        assert!(Isam::from_checkpoint_bytes(&bad).is_err(), "a flip of byte {at} (xor {flip:#x}) was accepted");
    }
    // an edit that keeps the JSON valid is refused too
    let text = String::from_utf8(good.clone()).unwrap();
    let edited = text.replacen("\"steps\":60", "\"steps\":61", 1);
    assert_ne!(edited, text);
    let e = Isam::from_checkpoint_bytes(edited.as_bytes()).unwrap_err();
    assert!(e.to_string().contains("checksum"), "{e}");
}
