//! `isam run --bad-records error|skip|repair` (issue 12, item 8), isolated vertices kept in
//! `--output`, and statistics that say what they count (`variables`, `unknowns`, `initial_chi2`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("isam-bad-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn isam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_isam")).args(args).output().unwrap()
}

fn stats(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

const INFO: &str = "100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400";

/// Line 7: the public office dataset's fault (10 on the diagonal, 84 022 beside it); vertex 9 has
/// no edge.
fn office() -> String {
    format!(
        "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n\
         VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n\
         VERTEX_SE3:QUAT 2 2 0 0 0 0 0 1\n\
         VERTEX_SE3:QUAT 9 5 6 7 0 0 0 1\n\
         EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 {INFO}\n\
         EDGE_SE3:QUAT 1 2 1 0 0 0 0 0 1 {INFO}\n\
         EDGE_SE3:QUAT 0 2 2 0 0 0 0 0 1 10 84022 0 0 0 0 10 0 0 0 0 100 0 0 0 400 0 0 400 0 400\n"
    )
}

#[test]
fn a_non_positive_definite_record_is_refused_by_default_skipped_or_repaired_on_request() {
    let d = dir("office");
    let file = d.join("office.g2o");
    std::fs::write(&file, office()).unwrap();
    let f = file.to_str().unwrap();
    let s = d.join("s.json");
    let out = isam(&["run", "-q", f, "--stats", s.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("office.g2o: line 7:") && err.contains("not positive definite"), "{err}");
    assert!(err.contains("(--bad-records skip drops such records"), "{err}");
    assert!(!s.exists());
    for (policy, skipped, repaired) in [("skip", 1, 0), ("repair", 0, 1)] {
        let out = isam(&["run", "-q", f, "--bad-records", policy, "--stats", s.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{policy}: {err}");
        let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning:")).collect();
        assert_eq!(warnings.len(), 1, "{policy}: {err}");
        assert!(warnings[0].contains("office.g2o") && warnings[0].contains("not positive definite") && warnings[0].ends_with("line 7"), "{err}");
        let st = stats(&s);
        assert_eq!((st["skipped_records"].as_u64(), st["repaired_records"].as_u64()), (Some(skipped), Some(repaired)), "{policy}");
        assert_eq!(st["factors"].as_u64(), Some(4 - skipped), "{policy}: gauge prior and the edges kept");
    }
    // 0 by default, always present
    std::fs::write(&file, office().replace("10 84022 0 0 0 0 10", "100 0 0 0 0 0 100")).unwrap();
    assert!(isam(&["run", "-q", f, "--stats", s.to_str().unwrap()]).status.success());
    let st = stats(&s);
    assert_eq!((st["skipped_records"].as_u64(), st["repaired_records"].as_u64()), (Some(0), Some(0)));
    // the help says what it does
    let help = String::from_utf8_lossy(&isam(&["run", "--help"]).stdout).into_owned();
    assert!(help.contains("--bad-records") && help.contains("nearest positive-definite") && help.contains("skipped_records"), "{help}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn duplicate_vertices_and_self_edges_are_skipped_with_one_warning_per_kind() {
    let d = dir("dup");
    let file = d.join("dup.g2o");
    let mut text = String::from("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 1 9 9 9\nVERTEX_SE2 2 2 0 0\n");
    text.push_str("EDGE_SE2 0 1 1 0 0 100 0 0 100 0 400\nEDGE_SE2 1 2 1 0 0 100 0 0 100 0 400\n");
    for _ in 0..7 {
        text.push_str("EDGE_SE2 2 2 0 0 0 100 0 0 100 0 400\n");
    }
    std::fs::write(&file, &text).unwrap();
    let f = file.to_str().unwrap();
    let out = isam(&["run", "-q", f]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("dup.g2o: line 3: VERTEX_SE2: vertex 1 is given twice (--bad-records skip"));
    let s = d.join("s.json");
    let o = d.join("o.g2o");
    for policy in ["skip", "repair"] {
        let out = isam(&["run", "-q", f, "--bad-records", policy, "--stats", s.to_str().unwrap(), "--output", o.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        let warnings: Vec<&str> = err.lines().filter(|l| l.starts_with("warning:")).collect();
        assert_eq!(warnings.len(), 2, "{err}");
        assert!(warnings[0].contains("skipped 1 record with a vertex id given before") && warnings[0].ends_with("line 3"), "{err}");
        assert!(warnings[1].contains("skipped 7 records with an edge from a vertex to itself") && warnings[1].ends_with("lines 7, 8, 9, 10, 11, ..."), "{err}");
        assert_eq!(stats(&s)["skipped_records"].as_u64(), Some(8));
        // the first value of vertex 1 is the one used
        let g2o = std::fs::read_to_string(&o).unwrap();
        assert!(g2o.lines().any(|l| l.starts_with("VERTEX_SE2 1 1")), "{g2o}");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn isolated_vertices_are_kept_in_the_output() {
    let d = dir("isolated");
    let file = d.join("office.g2o");
    std::fs::write(&file, office()).unwrap();
    let f = file.to_str().unwrap();
    for (name, batch) in [("o.g2o", false), ("b.g2o", true), ("o.json", false)] {
        let o = d.join(name);
        let mut args = vec!["run", "-q", f, "--bad-records", "skip", "--output", o.to_str().unwrap()];
        if batch {
            args.push("--batch");
        }
        let out = isam(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = std::fs::read_to_string(&o).unwrap();
        if name.ends_with(".g2o") {
            assert!(text.lines().any(|l| l == "VERTEX_SE3:QUAT 9 5.0 6.0 7.0 0.0 0.0 0.0 1.0"), "{name}: {text}");
            // and it reads back
            let back = isam(&["run", "-q", o.to_str().unwrap()]);
            assert!(back.status.success(), "{}", String::from_utf8_lossy(&back.stderr));
        } else {
            let graph = isam::io::read_graph(&o).unwrap();
            assert!(graph.values.contains(isam::Key::pose(9)), "{text}");
        }
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn statistics_count_variables_and_unknowns_and_initial_chi2_is_the_starting_point() {
    let d = dir("stats");
    let m = concat!(env!("CARGO_MANIFEST_DIR"), "/../../datasets/manhattanOlson3500.txt");
    let (i, b) = (d.join("i.json"), d.join("b.json"));
    assert!(isam(&["run", "-q", m, "--stats", i.to_str().unwrap()]).status.success());
    assert!(isam(&["run", "-q", m, "--batch", "--stats", b.to_str().unwrap()]).status.success());
    let (i, b) = (stats(&i), stats(&b));
    for s in [&i, &b] {
        assert_eq!((s["variables"].as_u64(), s["unknowns"].as_u64()), (Some(3500), Some(10500)), "{s}");
    }
    // the chi2 of the dead-reckoning start, the same in both modes, far above the result
    let (ii, bi) = (i["initial_chi2"].as_f64().unwrap(), b["initial_chi2"].as_f64().unwrap());
    assert!((ii - bi).abs() <= 1e-9 * bi, "{ii} vs {bi}");
    assert!(ii > 10.0 * i["chi2"].as_f64().unwrap(), "{ii}");
    // with data association the factors are not the file's: no initial_chi2
    let loop_file = d.join("loop.txt");
    assert!(isam(&["simulate", "loop", "--poses", "60", "--seed", "3", "--out", loop_file.to_str().unwrap(), "--quiet"]).status.success());
    let a = d.join("a.json");
    let out = isam(&["run", "-q", loop_file.to_str().unwrap(), "--associate", "ml", "--stats", a.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stats(&a).get("initial_chi2").is_none());
    std::fs::remove_dir_all(&d).unwrap();
}

/// `--plot`: one metre is the same length on both axes (a 20 m x 5 m rectangle is drawn 4:1, not
/// stretched to the panel), the labels are text ("trajectory" whole in the SVG), and a format other
/// than PNG / SVG is refused before the run with a sentence.
#[test]
fn plots_have_equal_axis_scales_and_whole_labels() {
    let d = dir("plot");
    let file = d.join("rect.g2o");
    let info = "100 0 0 100 0 400";
    std::fs::write(
        &file,
        format!(
            "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 20 0 0\nVERTEX_SE2 2 20 5 0\nVERTEX_SE2 3 0 5 0\n\
             EDGE_SE2 0 1 20 0 0 {info}\nEDGE_SE2 1 2 0 5 0 {info}\nEDGE_SE2 2 3 -20 0 0 {info}\nEDGE_SE2 3 0 0 -5 0 {info}\n"
        ),
    )
    .unwrap();
    for batch in [true, false] {
        let svg = d.join("p.svg");
        let mut args = vec!["run", "-q", file.to_str().unwrap(), "--plot", svg.to_str().unwrap()];
        if batch {
            args.push("--batch");
        }
        let out = isam(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = std::fs::read_to_string(&svg).unwrap();
        let labels: Vec<&str> = text
            .split("<text")
            .skip(1)
            .filter_map(|t| t.split_once('>').and_then(|(_, rest)| rest.split_once("</text>")).map(|(label, _)| label.trim()))
            .collect();
        assert!(labels.contains(&"trajectory (4 poses)"), "the legend is not whole: {labels:?}");
        // the trajectory: the blue polyline with the most points
        let points: Vec<(f64, f64)> = text
            .split("<polyline")
            .skip(1)
            .filter(|p| p.contains("stroke=\"#0000FF\""))
            .map(|p| {
                let start = p.find("points=\"").unwrap() + 8;
                let end = start + p[start..].find('"').unwrap();
                p[start..end]
                    .split_whitespace()
                    .map(|xy| {
                        let (x, y) = xy.split_once(',').unwrap();
                        (x.parse().unwrap(), y.parse().unwrap())
                    })
                    .collect::<Vec<_>>()
            })
            .max_by_key(|p| p.len())
            .unwrap();
        let (xs, ys): (Vec<f64>, Vec<f64>) = points.iter().copied().unzip();
        let span = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min);
        let ratio = span(&xs) / span(&ys);
        assert!((ratio - 4.0).abs() < 0.05, "the 20 m x 5 m rectangle is drawn {} x {} pixels (ratio {ratio})", span(&xs), span(&ys));
    }
    let out = isam(&["run", "-q", file.to_str().unwrap(), "--plot", d.join("p.pdf").to_str().unwrap(), "--stats", d.join("s.json").to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("p.pdf: a plot is written as PNG or SVG; give a path ending in .png or .svg"), "{err}");
    assert!(!d.join("s.json").exists(), "refused after the run");
    // a PNG is written too
    let png = d.join("p.png");
    assert!(isam(&["run", "-q", file.to_str().unwrap(), "--plot", png.to_str().unwrap()]).status.success());
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    std::fs::remove_dir_all(&d).unwrap();
}

/// `isam stream --bad-records skip` drops a self edge and counts it in the final line; by default
/// the stream stops with the record's line.
#[test]
fn stream_skips_bad_records_on_request() {
    use std::io::Write;
    let input = "ODOMETRY 0 1 1 0 0 10 0 0 10 0 20\nEDGE2 1 1 0 0 0 10 0 0 10 0 20\nODOMETRY 1 2 1 0 0 10 0 0 10 0 20\n";
    let run = |extra: &[&str]| {
        let mut child = Command::new(env!("CARGO_BIN_EXE_isam"))
            .arg("stream")
            .args(extra)
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        child.stdin.take().unwrap().write_all(input.as_bytes()).unwrap();
        child.wait_with_output().unwrap()
    };
    let out = run(&[]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 2: EDGE2: edge from pose 1 to itself"), "{}", String::from_utf8_lossy(&out.stderr));
    let out = run(&["--bad-records", "skip"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let last: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!((last["final"].as_bool(), last["skipped_records"].as_u64(), last["repaired_records"].as_u64()), (Some(true), Some(1), Some(0)));
    assert!(String::from_utf8_lossy(&out.stderr).contains("warning: <stdin>: skipped 1 record with an edge from a vertex to itself: line 2"));
}

/// `isam resume` reads the file under the same --bad-records as the run that wrote the checkpoint;
/// read strictly, the file is refused at the faulty line.
#[test]
fn resume_reads_with_the_same_policy() {
    let d = dir("resume");
    let file = d.join("office.g2o");
    std::fs::write(&file, office()).unwrap();
    let (f, c) = (file.to_str().unwrap(), d.join("s.ckpt"));
    let out = isam(&["run", "-q", f, "--bad-records", "repair", "--checkpoint-every", "2", "--checkpoint", c.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = d.join("s.json");
    let out = isam(&["resume", c.to_str().unwrap(), f, "-q", "--bad-records", "repair", "--stats", s.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(stats(&s)["repaired_records"].as_u64(), Some(1));
    let out = isam(&["resume", c.to_str().unwrap(), f, "-q"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("office.g2o: line 7:"));
    std::fs::remove_dir_all(&d).unwrap();
}
