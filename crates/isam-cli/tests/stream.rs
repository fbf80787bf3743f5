//! `isam stream` through a real pipe: a step's line arrives while the input is still open, and the
//! decisions equal those of `isam run --associate` on the same file.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

#[test]
fn stream_answers_online_and_agrees_with_run() {
    let bin = env!("CARGO_BIN_EXE_isam");
    let dir = std::env::temp_dir().join(format!("isam-stream-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let data = dir.join("loop.txt");
    let status = Command::new(bin).args(["simulate", "loop", "-q", "--poses", "120", "--landmarks", "60", "--seed", "4", "--out"]).arg(&data).status().unwrap();
    assert!(status.success());
    let text = std::fs::read_to_string(&data).unwrap();
    let csv = dir.join("assoc.csv");
    let run = Command::new(bin).args(["run", "-q", "--associate", "ml", "--associations"]).arg(&csv).arg(&data).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));

    let mut child = Command::new(bin)
        .args(["stream", "--associate", "ml", "--covariance", "last"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let lines: Vec<&str> = text.lines().collect();
    // feed until the third pose's first record: steps 0 and 1 are then complete and answered
    let third = lines.iter().position(|l| l.starts_with("ODOMETRY 1 2")).unwrap();
    for l in &lines[..=third] {
        writeln!(stdin, "{l}").unwrap();
    }
    stdin.flush().unwrap();
    let mut first = String::new();
    stdout.read_line(&mut first).unwrap();
    let first: serde_json::Value = serde_json::from_str(&first).unwrap();
    assert_eq!(first["step"], 0);
    assert_eq!(first["pose"], "x0");
    assert_eq!(first["covariance"].as_array().unwrap().len(), 3);
    for l in &lines[third + 1..] {
        writeln!(stdin, "{l}").unwrap();
    }
    drop(stdin);
    let mut streamed = Vec::new();
    let mut last = serde_json::Value::Null;
    for line in stdout.lines() {
        let v: serde_json::Value = serde_json::from_str(&line.unwrap()).unwrap();
        if let Some(a) = v.get("associations") {
            for d in a.as_array().unwrap() {
                streamed.push(format!("{},{},{},{}", d["line"], d["measured"].as_str().unwrap(), d["decision"].as_str().unwrap(), d["landmark"].as_str().unwrap_or("")));
            }
        }
        last = v;
    }
    assert!(child.wait().unwrap().success());
    assert_eq!(last["final"], true);
    let expected: Vec<String> = std::fs::read_to_string(&csv).unwrap().lines().skip(1).map(String::from).collect();
    // the first frame's decisions were read before the rest
    let first_decisions = first["associations"].as_array().unwrap().len();
    assert_eq!(streamed.len() + first_decisions, expected.len());
    assert_eq!(streamed[..], expected[first_decisions..]);
    std::fs::remove_dir_all(&dir).unwrap();
}
