//! Outputs never destroy inputs (issue 12, data loss 1-3): an output that is an input (as a file,
//! whatever the spelling or link) is refused before any work; every output location is checked
//! before the run, so a bad one leaves no other output behind; a symbolic link is written through to
//! its target and a path that is not a regular file is refused.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("isam-outputs-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn dataset(d: &Path) -> PathBuf {
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/../../datasets/sphere400.txt");
    let p = d.join("data.txt");
    std::fs::copy(src, &p).unwrap();
    p
}

fn isam(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_isam")).args(args).output().unwrap()
}

#[test]
fn an_output_that_is_an_input_is_refused_and_the_input_kept() {
    let d = dir("same");
    let data = dataset(&d);
    let before = std::fs::read(&data).unwrap();
    let other_spelling = d.join(".").join("data.txt");
    #[cfg(unix)]
    std::os::unix::fs::symlink(&data, d.join("link.txt")).unwrap();
    for flag in ["--output", "--stats", "--trajectory", "--per-step", "--plot", "--checkpoint"] {
        for path in [data.clone(), other_spelling.clone(), d.join("link.txt")] {
            if !cfg!(unix) && path.ends_with("link.txt") {
                continue;
            }
            let mut args: Vec<&std::ffi::OsStr> = vec!["run".as_ref(), "-q".as_ref(), flag.as_ref(), path.as_os_str()];
            if flag == "--checkpoint" {
                args.push(std::ffi::OsStr::new("--checkpoint-every"));
                args.push(std::ffi::OsStr::new("10"));
            }
            args.push(data.as_os_str());
            let out = isam(&args);
            assert!(!out.status.success(), "{flag} {}", path.display());
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.contains("refusing to overwrite an input"), "{flag}: {err}");
            assert_eq!(std::fs::read(&data).unwrap(), before, "{flag} changed the dataset");
        }
    }
    // a ground truth, and two outputs on one file
    let out = isam(&["run".as_ref(), "-q".as_ref(), "--ground-truth".as_ref(), data.as_os_str(), "--stats".as_ref(), data.as_os_str(), data.as_os_str()]);
    assert!(!out.status.success());
    let s = d.join("s.json");
    let out = isam(&["run".as_ref(), "-q".as_ref(), "--stats".as_ref(), s.as_os_str(), "--per-step".as_ref(), s.as_os_str(), data.as_os_str()]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("same file"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_bad_output_location_fails_before_the_run_and_leaves_nothing() {
    let d = dir("before");
    let data = dataset(&d);
    let stats = d.join("s.json");
    let missing = d.join("missing").join("o.g2o");
    let out = isam(&["run".as_ref(), "-q".as_ref(), "--output".as_ref(), missing.as_os_str(), "--stats".as_ref(), stats.as_os_str(), data.as_os_str()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("does not exist"));
    assert!(!stats.exists(), "the other output was written although the run was refused");
    // a directory as an output
    let out = isam(&["run".as_ref(), "-q".as_ref(), "--stats".as_ref(), d.as_os_str(), data.as_os_str()]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a regular file"));
    #[cfg(unix)]
    {
        let out = isam(&["run".as_ref(), "-q".as_ref(), "--checkpoint-every".as_ref(), "5".as_ref(), "--checkpoint".as_ref(), "/dev/null".as_ref(), data.as_os_str()]);
        assert!(!out.status.success());
        assert!(String::from_utf8_lossy(&out.stderr).contains("not a regular file"));
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[cfg(unix)]
#[test]
fn outputs_and_checkpoints_are_written_through_symlinks_and_leave_no_temporary_files() {
    let d = dir("links");
    let data = dataset(&d);
    let (stats_target, ckpt_target) = (d.join("real-stats.json"), d.join("real.ckpt"));
    let (stats_link, ckpt_link) = (d.join("stats.json"), d.join("state.ckpt"));
    std::os::unix::fs::symlink("real-stats.json", &stats_link).unwrap();
    std::os::unix::fs::symlink("real.ckpt", &ckpt_link).unwrap();
    let out = isam(&[
        "run".as_ref(),
        "-q".as_ref(),
        "--stats".as_ref(),
        stats_link.as_os_str(),
        "--checkpoint-every".as_ref(),
        "50".as_ref(),
        "--checkpoint".as_ref(),
        ckpt_link.as_os_str(),
        data.as_os_str(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for (link, target) in [(&stats_link, &stats_target), (&ckpt_link, &ckpt_target)] {
        assert!(std::fs::symlink_metadata(link).unwrap().file_type().is_symlink(), "{} is no longer a link", link.display());
        assert!(std::fs::metadata(target).unwrap().len() > 0, "{} was not written", target.display());
    }
    assert!(std::fs::read_to_string(&stats_target).unwrap().contains("\"chi2\""));
    let names: Vec<String> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert!(names.iter().all(|n| !n.contains(".tmp") && !n.contains(".probe")), "{names:?}");
    std::fs::remove_dir_all(&d).unwrap();
}

/// `resume` refuses a dataset that is not the one the checkpoint consumed (naming the first record
/// that differs), a changed --robust, and the flags it would otherwise ignore (issue 12 item 4).
#[test]
fn resume_refuses_another_dataset_a_changed_robust_kernel_and_ignored_flags() {
    let d = dir("resume");
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/../../datasets/manhattanOlson3500.txt");
    let data = d.join("m.txt");
    std::fs::copy(src, &data).unwrap();
    let ckpt = d.join("state.ckpt");
    let prefix = d.join("prefix.txt");
    let text = std::fs::read_to_string(&data).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(&prefix, lines[..400].join("\n") + "\n").unwrap();
    let out = isam(&["run".as_ref(), "-q".as_ref(), "--robust".as_ref(), "huber".as_ref(), "--checkpoint-every".as_ref(), "50".as_ref(), "--checkpoint".as_ref(), ckpt.as_os_str(), prefix.as_os_str()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // the same file (with the same flags) resumes
    let out = isam(&["resume".as_ref(), "-q".as_ref(), "--robust".as_ref(), "huber".as_ref(), ckpt.as_os_str(), data.as_os_str()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // one measurement changed in the consumed prefix: refused, naming its line
    let mut changed: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    let victim = 100;
    let mut fields: Vec<String> = changed[victim].split_whitespace().map(String::from).collect();
    fields[3] = format!("{}", fields[3].parse::<f64>().unwrap() + 0.001);
    changed[victim] = fields.join(" ");
    let other = d.join("changed.txt");
    std::fs::write(&other, changed.join("\n") + "\n").unwrap();
    let out = isam(&["resume".as_ref(), "-q".as_ref(), "--robust".as_ref(), "huber".as_ref(), ckpt.as_os_str(), other.as_os_str()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("line {}", victim + 1)) && err.contains("does not come from"), "{err}");
    // another kernel, or none
    for robust in [vec!["--robust", "cauchy"], vec![]] {
        let mut args: Vec<&std::ffi::OsStr> = vec!["resume".as_ref(), "-q".as_ref()];
        args.extend(robust.iter().map(|a| std::ffi::OsStr::new(a)));
        args.extend([ckpt.as_os_str(), data.as_os_str()]);
        let out = isam(&args);
        assert!(!out.status.success());
        assert!(String::from_utf8_lossy(&out.stderr).contains("robust"), "{}", String::from_utf8_lossy(&out.stderr));
    }
    // flags a resumed run cannot honour
    for flag in [vec!["--reorder-every", "10"], vec!["--solve-every", "2"], vec!["--no-final-batch"]] {
        let mut args: Vec<&std::ffi::OsStr> = vec!["resume".as_ref(), "-q".as_ref(), "--robust".as_ref(), "huber".as_ref()];
        args.extend(flag.iter().map(|a| std::ffi::OsStr::new(a)));
        args.extend([ckpt.as_os_str(), data.as_os_str()]);
        let out = isam(&args);
        assert!(!out.status.success(), "{flag:?} accepted");
        assert!(String::from_utf8_lossy(&out.stderr).contains("checkpoint's own parameters"));
    }
    std::fs::remove_dir_all(&d).unwrap();
}

/// A flag without effect in the chosen mode is an error, not ignored (issue 12, smaller items).
#[test]
fn flags_without_effect_are_refused() {
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../../datasets/sphere400.txt");
    for args in [
        vec!["--init", "chordal"],
        vec!["--max-iterations", "5"],
        vec!["--factorization", "qr"],
        vec!["--robust-width", "2"],
        vec!["--checkpoint", "x.ckpt"],
        vec!["--checkpoint-every", "5"],
        vec!["--gate", "0.9"],
        vec!["--associations", "a.csv"],
    ] {
        let mut all: Vec<&std::ffi::OsStr> = vec!["run".as_ref(), "-q".as_ref()];
        all.extend(args.iter().map(std::ffi::OsStr::new));
        all.push(data.as_ref());
        let out = isam(&all);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(String::from_utf8_lossy(&out.stderr).contains("required arguments were not provided"), "{args:?}");
    }
    // a method incremental solves do not have
    let out = isam(&["run".as_ref(), "-q".as_ref(), "--method".as_ref(), "lm".as_ref(), data.as_ref()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("lm is for batch solves") && err.contains("dogleg"), "{err}");
}
