//! The solver modes of issue 13 from the command line: the incremental dog leg, batch
//! initializations and the stop reason in the statistics and the summary.

use std::path::PathBuf;
use std::process::{Command, Output};

fn isam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_isam")).args(args).output().expect("run isam")
}

fn data(name: &str) -> String {
    format!("{}/../../datasets/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn stats_of(args: &[&str]) -> serde_json::Value {
    static RUNS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let run = RUNS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("isam-cli-modes-{}-{run}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let stats: PathBuf = dir.join("stats.json");
    let mut all = vec!["run", "-q", "--stats", stats.to_str().unwrap()];
    all.extend_from_slice(args);
    let out = isam(&all);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    let value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    value
}

#[test]
fn incremental_dog_leg_runs_and_says_so() {
    let manhattan = data("manhattanOlson3500.txt");
    let gn = stats_of(&[&manhattan]);
    let dl = stats_of(&["--method", "dogleg", &manhattan]);
    assert_eq!(gn["incremental_method"], "gn");
    assert_eq!(dl["incremental_method"], "dogleg");
    assert_eq!(dl["method"], "isam");
    let (a, b) = (gn["normalized_chi2"].as_f64().unwrap(), dl["normalized_chi2"].as_f64().unwrap());
    // a well-conditioned problem: both end at the same minimum (the dog leg's final steps converge)
    assert!((a - b).abs() < 1e-3 * a, "gn {a} dogleg {b}");
    assert!(dl["rejected_steps"].as_u64().is_some() && gn["rejected_relinearizations"].as_u64() == Some(0));
}

#[test]
fn batch_initializations_and_stop_reasons() {
    let manhattan = data("manhattanOlson3500.txt");
    let chordal = stats_of(&["--batch", "--method", "lm", "--init", "chordal", &manhattan]);
    let odometry = stats_of(&["--batch", "--method", "lm", "--init", "odometry", &manhattan]);
    assert_eq!(chordal["initialization"], "chordal");
    assert_eq!(chordal["stop_reason"], "relative_decrease");
    assert_eq!(chordal["converged"], true);
    assert!(chordal["initial_chi2"].as_f64().unwrap() < odometry["initial_chi2"].as_f64().unwrap() / 10.0);
    let (a, b) = (chordal["chi2"].as_f64().unwrap(), odometry["chi2"].as_f64().unwrap());
    assert!((a - b).abs() < 1e-5 * b, "chordal {a} odometry {b}");
    // the stop reason in the summary
    let out = isam(&["run", "--batch", "--method", "gn", "--max-iterations", "1", &manhattan]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("NOT converged: iteration limit reached (raise --max-iterations)"), "{}", String::from_utf8_lossy(&out.stdout));
    // Victoria Park from dead reckoning: Gauss-Newton overshoots, chi2 goes up and down, and the
    // summary says what to try instead of more iterations, and that the fit is poor
    let out = isam(&["run", "--batch", "--max-iterations", "30", &data("victoriaPark.txt")]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("chi2 still going up and down") && stdout.contains("--init incremental"), "{stdout}");
    assert!(stdout.contains("is far above 1"), "{stdout}");
    // a good fit gets no such note
    let out = isam(&["run", "--batch", &manhattan]);
    assert!(!String::from_utf8_lossy(&out.stdout).contains("far above 1"));
    // an iSAM-text file has no vertices to start from
    let out = isam(&["run", "-q", "--batch", "--init", "file", &manhattan]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no vertex records"), "{}", String::from_utf8_lossy(&out.stderr));
    // 3D, with the incremental seed
    let sphere = data("sphere400.txt");
    let seeded = stats_of(&["--batch", "--method", "lm", "--init", "incremental", &sphere]);
    let incremental = stats_of(&[&sphere]);
    assert!(seeded["chi2"].as_f64().unwrap() <= incremental["chi2"].as_f64().unwrap() * (1.0 + 1e-9));
}

#[test]
fn threads_change_speed_not_results_and_bad_counts_are_named() {
    // sphere2500's batch factorizations are large enough to split over two threads
    let sphere = data("sphere2500.txt");
    let one = stats_of(&["--threads", "1", "--batch", "--max-iterations", "2", &sphere]);
    let two = stats_of(&["--batch", "--max-iterations", "2", "--threads", "2", &sphere]);
    assert_eq!(one["chi2"].as_f64().unwrap().to_bits(), two["chi2"].as_f64().unwrap().to_bits());
    // each factorization is above the threshold: the first and one per iteration split
    assert_eq!(one["two_thread_factorizations"].as_u64(), Some(0));
    assert!(two["two_thread_factorizations"].as_u64().unwrap() >= two["iterations"].as_u64().unwrap(), "{two}");
    // an incremental run's batch steps split too once R is large; so do Manhattan's batch
    // factorizations (above the threshold), but never Victoria Park's (smaller, rows of 2x2/3x2)
    let incremental = stats_of(&["--threads", "2", &sphere]);
    assert!(incremental["two_thread_factorizations"].as_u64().unwrap() > 0, "{incremental}");
    let manhattan = stats_of(&["--threads", "2", "--batch", &data("manhattanOlson3500.txt")]);
    assert_eq!(manhattan["two_thread_factorizations"].as_u64(), manhattan["iterations"].as_u64(), "{manhattan}");
    let victoria = stats_of(&["--threads", "2", "--batch", "--max-iterations", "2", &data("victoriaPark.txt")]);
    assert_eq!(victoria["two_thread_factorizations"].as_u64(), Some(0));
    // the batch phases are timed (the factorizations most), within the optimizer's time
    let phases = &two["phase_seconds"];
    let phase = |name: &str| phases[name].as_f64().unwrap();
    assert!(phase("factor") > phase("solve") && phase("solve") > 0.0 && phase("linearize") > 0.0 && phase("ordering") > 0.0, "{phases}");
    assert_eq!(phase("givens"), 0.0);
    let sum: f64 = ["linearize", "ordering", "factor", "solve"].iter().map(|n| phase(n)).sum();
    assert!(sum <= two["optimizer_seconds"].as_f64().unwrap(), "{two}");
    let out = isam(&["--threads", "3", "run", "-q", &sphere]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--threads"));
    let out = Command::new(env!("CARGO_BIN_EXE_isam")).env("ISAM_THREADS", "two").args(["run", "-q", &sphere]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("ISAM_THREADS must be a positive integer") && stderr.contains("'two'"), "{stderr}");
    // --threads wins over a bad environment
    let out = Command::new(env!("CARGO_BIN_EXE_isam")).env("ISAM_THREADS", "two").args(["--threads", "1", "run", "-q", "--batch", "--max-iterations", "1", &data("sphere400.txt")]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}
