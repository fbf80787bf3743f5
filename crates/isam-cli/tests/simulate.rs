//! `isam simulate` writes a dataset and its truth, the same bytes for the same seed; `isam run`
//! solves the dataset; arguments a scenario cannot use are refused.

use std::path::PathBuf;
use std::process::Command;

fn dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("isam-simulate-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn simulate_loop_writes_dataset_and_truth_that_run_solves() {
    let bin = env!("CARGO_BIN_EXE_isam");
    let dir = dir("loop");
    let out = dir.join("loop.txt");
    let status = Command::new(bin).args(["simulate", "loop", "--seed", "1", "--out"]).arg(&out).status().unwrap();
    assert!(status.success());
    let truth = dir.join("loop.txt.truth");
    let text = std::fs::read_to_string(&out).unwrap();
    let truth_text = std::fs::read_to_string(&truth).unwrap();
    assert_eq!(text.lines().filter(|l| l.starts_with("ODOMETRY")).count(), 499);
    assert_eq!(truth_text.lines().filter(|l| l.starts_with("POSE ")).count(), 500);
    assert_eq!(truth_text.lines().filter(|l| l.starts_with("POINT ")).count(), 240);
    assert_eq!(
        truth_text.lines().filter(|l| l.starts_with("MEASUREMENT ")).count(),
        text.lines().filter(|l| l.starts_with("LANDMARK")).count()
    );

    // same arguments, same bytes
    let again = dir.join("again.txt");
    let status = Command::new(bin).args(["simulate", "loop", "-q", "--seed", "1", "--out"]).arg(&again).status().unwrap();
    assert!(status.success());
    assert_eq!(std::fs::read(&again).unwrap(), text.as_bytes());
    assert_eq!(std::fs::read(dir.join("again.txt.truth")).unwrap(), truth_text.as_bytes());

    let stats = dir.join("s.json");
    let run = Command::new(bin).args(["run", "-q", "--stats"]).arg(&stats).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert_eq!(v["poses"].as_u64(), Some(500));
    let chi2 = v["normalized_chi2"].as_f64().unwrap();
    assert!((0.7..1.5).contains(&chi2), "normalized chi2 {chi2}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn simulate_refuses_arguments_a_scenario_cannot_use() {
    let bin = env!("CARGO_BIN_EXE_isam");
    let dir = dir("refuse");
    let out = dir.join("x.txt");
    for args in [
        &["simulate", "manhattan", "--landmarks", "10"][..],
        &["simulate", "manhattan", "--spurious", "0.1"][..],
        &["simulate", "loop", "--measurement", "range-bearing"][..],
        &["simulate", "loop", "--spurious", "1.5"][..],
        &["simulate", "eight", "--poses", "1"][..],
    ] {
        let o = Command::new(bin).args(args).arg("--out").arg(&out).output().unwrap();
        assert!(!o.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.starts_with("error: "), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} wrote a file");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_low_agreement_with_the_files_ids_is_explained_in_the_summary() {
    let bin = env!("CARGO_BIN_EXE_isam");
    let dir = dir("agreement");
    let out = dir.join("loop.txt");
    let status = Command::new(bin).args(["simulate", "loop", "-q", "--poses", "120", "--landmarks", "60", "--seed", "2", "--out"]).arg(&out).status().unwrap();
    assert!(status.success());
    let summary = |path: &PathBuf| {
        let run = Command::new(bin).args(["run", "--associate", "ml"]).arg(path).output().unwrap();
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        String::from_utf8(run.stdout).unwrap()
    };
    // the simulator's ids are its truth: association agrees with them, no note
    let agreeing = summary(&out);
    assert!(agreeing.contains("agreement with the file's ids") && !agreeing.contains("note:"), "{agreeing}");
    // the same measurements, each under an id of its own: the decisions cannot agree with them
    let text = std::fs::read_to_string(&out).unwrap();
    let mut relabelled = String::new();
    for (n, line) in text.lines().enumerate() {
        let mut fields: Vec<String> = line.split_whitespace().map(str::to_string).collect();
        if fields.first().map(String::as_str) == Some("LANDMARK") {
            fields[2] = (100_000 + n).to_string();
        }
        relabelled.push_str(&fields.join(" "));
        relabelled.push('\n');
    }
    let scrambled = dir.join("scrambled.txt");
    std::fs::write(&scrambled, relabelled).unwrap();
    let disagreeing = summary(&scrambled);
    assert!(disagreeing.contains("note: only") && disagreeing.contains("Real data with the ids hidden"), "{disagreeing}");
}
