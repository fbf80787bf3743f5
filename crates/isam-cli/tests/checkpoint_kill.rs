//! A run killed with SIGKILL while writing checkpoints leaves the last complete checkpoint readable,
//! and `isam resume` from it finishes with the chi2 of an uninterrupted run.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, SystemTime};

fn dataset() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/manhattanOlson3500.txt")
}

fn chi2_of(stats: &Path) -> f64 {
    let text = std::fs::read_to_string(stats).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["chi2"].as_f64().unwrap()
}

#[test]
fn sigkill_leaves_a_readable_checkpoint_and_resume_completes() {
    let bin = env!("CARGO_BIN_EXE_isam");
    let dir = std::env::temp_dir().join(format!("isam-kill-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let full_stats = dir.join("full.json");
    let status = Command::new(bin).args(["run", "-q", "--stats"]).arg(&full_stats).arg(dataset()).status().unwrap();
    assert!(status.success());
    let expected = chi2_of(&full_stats);
    // "random" kill moments from the clock, spread over the run
    let seed = SystemTime::now().duration_since(SystemTime::UNIX_EPOCH).unwrap().subsec_nanos() as u64;
    let mut resumed_any = false;
    for (i, base_ms) in [150u64, 400, 900].into_iter().enumerate() {
        let ckpt = dir.join(format!("run{i}.ckpt"));
        let _ = std::fs::remove_file(&ckpt);
        let mut child = Command::new(bin)
            .args(["run", "-q", "--checkpoint-every", "25", "--checkpoint"])
            .arg(&ckpt)
            .arg(dataset())
            .spawn()
            .unwrap();
        let wait = base_ms + (seed >> (8 * i)) % 200;
        std::thread::sleep(Duration::from_millis(wait));
        let _ = child.kill(); // SIGKILL on Unix
        let _ = child.wait();
        if !ckpt.exists() {
            eprintln!("killed after {wait} ms before the first checkpoint");
            continue;
        }
        let stats = dir.join(format!("resumed{i}.json"));
        let out = Command::new(bin).args(["resume", "-q", "--stats"]).arg(&stats).arg(&ckpt).arg(dataset()).output().unwrap();
        assert!(out.status.success(), "resume failed: {}", String::from_utf8_lossy(&out.stderr));
        let chi2 = chi2_of(&stats);
        let text = std::fs::read(&ckpt).unwrap();
        let step = isam::Isam::from_checkpoint_bytes(&text).unwrap().steps();
        eprintln!("killed after {wait} ms: checkpoint at step {step} readable; resumed chi2 {chi2} (uninterrupted {expected})");
        assert_eq!(chi2.to_bits(), expected.to_bits(), "resumed run differs");
        resumed_any = true;
    }
    assert!(resumed_any, "no run lived long enough to write a checkpoint");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `isam resume --full-back-substitution` switches the solve mode of the checkpointed solver: the
/// same solution (to rounding), and no partial solves after the checkpoint.
#[test]
fn resume_can_switch_to_full_back_substitution() {
    let bin = env!("CARGO_BIN_EXE_isam");
    let dir = std::env::temp_dir().join(format!("isam-resume-full-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (ckpt, whole, resumed) = (dir.join("m.ckpt"), dir.join("whole.json"), dir.join("resumed.json"));
    let status = Command::new(bin)
        .args(["run", "-q", "--checkpoint-every", "1000", "--checkpoint"])
        .arg(&ckpt)
        .arg("--stats")
        .arg(&whole)
        .arg(dataset())
        .status()
        .unwrap();
    assert!(status.success());
    let out = Command::new(bin).args(["resume", "-q", "--full-back-substitution", "--stats"]).arg(&resumed).arg(&ckpt).arg(dataset()).output().unwrap();
    assert!(out.status.success(), "resume failed: {}", String::from_utf8_lossy(&out.stderr));
    let read = |p: &Path| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    let (a, b) = (read(&whole), read(&resumed));
    let (ca, cb) = (a["chi2"].as_f64().unwrap(), b["chi2"].as_f64().unwrap());
    assert!((ca - cb).abs() <= 1e-12 * ca, "chi2 {ca} against {cb}");
    // the checkpoint (at step 3000 of 3500) carries the partial solves before it, and none follow
    let (pa, pb) = (a["partial_solves"].as_u64().unwrap(), b["partial_solves"].as_u64().unwrap());
    assert!(pb > 0 && pb < pa, "partial solves {pb} after resume, {pa} uninterrupted");
    std::fs::remove_dir_all(&dir).ok();
}
