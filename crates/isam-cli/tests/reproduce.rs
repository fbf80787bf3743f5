//! `isam reproduce --quick` writes REPORT.md naming every item it builds (Figs. 4, 5, 7, 8, 9, 12, Table I, the
//! Section VI numbers, the speed comparison), every figure the report links exists (PNG and SVG),
//! and an unreadable `--dataset` is refused with its name.

use std::path::PathBuf;
use std::process::Command;

fn dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("isam-reproduce-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The targets of the report's Markdown links and images: `](target)`.
fn links(report: &str) -> Vec<String> {
    report.split("](").skip(1).filter_map(|rest| rest.split(')').next()).map(str::to_string).collect()
}

#[test]
fn quick_run_reports_every_item_and_its_figures_exist() {
    let out = dir("quick");
    let run = Command::new(env!("CARGO_BIN_EXE_isam")).args(["reproduce", "--quick", "--out"]).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    for item in [
        "## Fig. 4:",
        "## Fig. 5:",
        "## Table I:",
        "| ml-exact |",
        "`--quick` leaves out ML full",
        "## Fig. 7:",
        "## Fig. 8:",
        "## Fig. 9:",
        "## Fig. 12:",
        "## Section VI numbers",
        "### Victoria Park",
        "| Manhattan 3500 | paper |",
        "| sphere2500 | ours |",
        "| cityTrees10000 | ours |",
        "## Speed against other implementations",
        "Paper datasets not given (pass them with `--dataset FILE`): Intel, Killian Court.",
    ] {
        assert!(report.contains(item), "the report lacks {item:?}:\n{report}");
    }
    // one verdict per figure section
    let verdicts = report.lines().filter(|l| l.starts_with("Matches") || l.starts_with("Differs") || l.starts_with("Partly")).count();
    assert!(verdicts >= 9, "{verdicts} verdict sentences:\n{report}");
    let targets = links(&report);
    assert!(targets.iter().filter(|t| t.ends_with(".png")).count() >= 7, "{targets:?}");
    for target in &targets {
        let path = out.join(target);
        assert!(path.is_file(), "the report links {target}, which does not exist");
        assert!(std::fs::metadata(&path).unwrap().len() > 1000, "{target} is nearly empty");
    }
    assert!(!report.contains("TODO") && !report.contains("placeholder"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn an_unreadable_dataset_is_refused_by_name() {
    let out = dir("bad");
    let missing = out.with_extension("missing.txt");
    let run = Command::new(env!("CARGO_BIN_EXE_isam"))
        .args(["reproduce", "--quick", "--out"])
        .arg(&out)
        .arg("--dataset")
        .arg(&missing)
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("--dataset") && stderr.contains(&*missing.to_string_lossy()), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let _ = std::fs::remove_dir_all(&out);
}
