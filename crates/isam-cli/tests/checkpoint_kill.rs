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
