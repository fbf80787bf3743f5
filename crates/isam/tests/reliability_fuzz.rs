//! Fuzzing the dataset readers and the solver behind them, on the stable toolchain (proptest).
//!
//! Targets, one test each: the iSAM text, g2o and TORO formats, each from
//! - arbitrary bytes (lossily decoded, also fed through `io::read` from a file for the UTF-8 check),
//! - token soup: random records built from the format's record names and "nasty" numbers,
//! - structured corruptions of a valid file: truncated lines, swapped tokens, NaN / inf / huge /
//!   subnormal numbers, huge and negative ids, very long lines, dropped records, duplicated edges,
//!   edges to self, records of the other dimension (mixed 2D/3D), random lines.
//!
//! Property: `io::read_str` returns `Ok` or an `Error::Parse` naming a line of the text; when it
//! succeeds, a short incremental run (`runner::run_incremental`, batch steps every 3 steps) returns
//! `Ok` with a finite estimate and finite chi2, or an `Err`; nothing panics.
//!
//! Cases per target come from `ISAM_FUZZ_CASES` (default 300, a few seconds per target in release).
//! A longer run, e.g. 200 000 cases per target:
//!
//! ```text
//! ISAM_FUZZ_CASES=200000 cargo test --release -p isam --test reliability_fuzz -- --nocapture
//! ```
//!
//! Each test prints its number of executions (see docs/fuzzing.md).

use isam::io::{self, BadRecords, Format};
use isam::runner::run_incremental;
use isam::{Error, IsamParams};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::cell::Cell;

fn cases() -> u32 {
    std::env::var("ISAM_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(300)
}

const ISAM_2D: &str = "\
# a small iSAM 2D file with a landmark and a loop closure
ODOMETRY 0 1 1.0 0.0 0.1 10 0 0 10 0 20
ODOMETRY 1 2 1.0 0.05 1.5707963 10 0 0 10 0 20
LANDMARK 2 0 2.0 1.0 5 0 5
ODOMETRY 2 3 1.0 0.0 3.1415926 10 0 0 10 0 20
LANDMARK 3 0 1.0 -0.5 5 0 5
EDGE2 3 4 0.9 0.1 -3.1 10 0 0 10 0 20
EDGE2 0 4 0.2 -1.0 -1.5 10 0 0 10 0 20
ODOMETRY 4 5 1.0 0.0 0.0 10 0 0 10 0 20
LANDMARK 5 1 3.0 0.0 5 0 5
";

const ISAM_3D: &str = "\
EDGE3 0 1 1 0 0 0 0 0.3
EDGE3 1 2 1 0.1 0 0.1 0 0.3 10 0 0 0 0 0 10 0 0 0 0 10 0 0 0 100 0 0 100 0 25
EDGE3 2 3 1 0 0.2 0 0.1 3.14159 10 0 0 0 0 0 10 0 0 0 0 10 0 0 0 100 0 0 100 0 25
EDGE3 3 0 -1 0.5 0 0 0 -1.2 10 0 0 0 0 0 10 0 0 0 0 10 0 0 0 100 0 0 100 0 25
";

const G2O_2D: &str = "\
VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1 0 0.1
VERTEX_SE2 2 2 0.1 1.57
VERTEX_SE2 3 2 1 3.14159
VERTEX_XY 10 3 1
EDGE_SE2 0 1 1 0 0.1 100 0 0 100 0 400
EDGE_SE2 1 2 1 0.05 1.47 100 0 0 100 0 400
EDGE_SE2 2 3 1 0 1.57 100 0 0 100 0 400
EDGE_SE2 3 0 2 1 -3.14 100 0 0 100 0 400
EDGE_SE2_XY 2 10 1 -1 25 0 25
EDGE_SE2_XY 3 10 -1 0 25 0 25
";

const G2O_3D: &str = "\
VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1
VERTEX_SE3:QUAT 1 1 0 0 0 0 0.1 0.995
VERTEX_SE3:QUAT 2 2 0.1 0 0 0 0.7071 0.7071
VERTEX_TRACKXYZ 7 1 1 1
EDGE_SE3:QUAT 0 1 1 0 0 0 0 0.1 0.995 100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400
EDGE_SE3:QUAT 1 2 1 0.1 0 0 0 0.6 0.8 100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400
EDGE_SE3:QUAT 2 0 -2 0 0 0 0 -0.7071 0.7071 100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400
EDGE_SE3_TRACKXYZ 1 7 0 0 1 1 25 0 0 25 0 25
FIX 0
";

const TORO_2D: &str = "\
VERTEX2 0 0 0 0
VERTEX2 1 1 0 0.1
VERTEX2 2 2 0.1 1.57
VERTEX2 3 2 1 3.14159
EDGE2 0 1 1 0 0.1 100 0 100 400 0 0
EDGE2 1 2 1 0.05 1.47 100 0 100 400 0 0
EDGE2 2 3 1 0 1.57 100 0 100 400 0 0
EDGE2 3 0 2 1 -3.14 100 0 100 400 0 0
";

const TORO_3D: &str = "\
VERTEX3 0 0 0 0 0 0 0
VERTEX3 1 1 0 0 0 0 0.2
VERTEX3 2 2 0 0 0 0 3.14159
EDGE3 0 1 1 0 0 0 0 0.2 100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400
EDGE3 1 2 1 0 0 0 0 2.9 100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400
EDGE3 2 0 -2 0 0 0 0 -3.1 100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400
";

/// Numbers and ids a careless or hostile file may contain.
const NASTY: &[&str] = &[
    "nan", "NaN", "inf", "-inf", "+inf", "1e308", "-1e308", "1e400", "1e-320", "4.9e-324", "0", "-0", "-1", "1e20",
    "3.141592653589793", "-3.141592653589793", "6.283185307179586", "18446744073709551615", "18446744073709551616",
    "72057594037927935", "72057594037927936", "9223372036854775807", "99999999999999999999999", "0x10", "1,5", "",
    "abc", "1e", "--1", ".", "1.#INF", "\u{0}", "é", "1e-10", "1e10", "2",
];

fn templates(format: Format) -> [&'static str; 2] {
    match format {
        Format::Isam => [ISAM_2D, ISAM_3D],
        Format::G2o => [G2O_2D, G2O_3D],
        Format::Toro => [TORO_2D, TORO_3D],
    }
}

fn record_names(format: Format) -> Vec<&'static str> {
    match format {
        Format::Isam => vec!["ODOMETRY", "EDGE2", "Constraint2", "LANDMARK", "EDGE3"],
        Format::G2o => vec![
            "VERTEX_SE2", "EDGE_SE2", "VERTEX_XY", "EDGE_SE2_XY", "VERTEX_SE3:QUAT", "EDGE_SE3:QUAT",
            "VERTEX_TRACKXYZ", "EDGE_SE3_TRACKXYZ", "FIX", "PARAMS_SE3OFFSET",
        ],
        Format::Toro => vec!["VERTEX2", "EDGE2", "VERTEX3", "EDGE3"],
    }
}

/// One corruption of a valid file, applied to its lines of tokens.
#[derive(Clone, Debug)]
enum Mutation {
    TruncateLine { line: usize, keep: usize },
    SwapTokens { line: usize, a: usize, b: usize },
    ReplaceToken { line: usize, token: usize, nasty: usize },
    RandomNumber { line: usize, token: usize, value: f64 },
    DropLine { line: usize },
    DuplicateLine { line: usize },
    SelfEdge { line: usize },
    NegateId { line: usize },
    HugeId { line: usize, which: usize, id: u64 },
    VeryLongLine { line: usize, tokens: usize },
    OtherDimension { line: usize, from: usize },
    RandomLine { line: usize, bytes: Vec<u8> },
    JoinLines { line: usize },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let l = 0usize..64;
    prop_oneof![
        (l.clone(), 0usize..32).prop_map(|(line, keep)| Mutation::TruncateLine { line, keep }),
        (l.clone(), 0usize..32, 0usize..32).prop_map(|(line, a, b)| Mutation::SwapTokens { line, a, b }),
        (l.clone(), 0usize..32, 0..NASTY.len()).prop_map(|(line, token, nasty)| Mutation::ReplaceToken { line, token, nasty }),
        (l.clone(), 0usize..32, any::<f64>()).prop_map(|(line, token, value)| Mutation::RandomNumber { line, token, value }),
        l.clone().prop_map(|line| Mutation::DropLine { line }),
        l.clone().prop_map(|line| Mutation::DuplicateLine { line }),
        l.clone().prop_map(|line| Mutation::SelfEdge { line }),
        l.clone().prop_map(|line| Mutation::NegateId { line }),
        (l.clone(), 1usize..3, prop_oneof![Just(u64::MAX), Just(1u64 << 56), Just((1u64 << 56) - 1), Just(1u64 << 40), any::<u64>()])
            .prop_map(|(line, which, id)| Mutation::HugeId { line, which, id }),
        (l.clone(), prop_oneof![Just(100usize), Just(5000usize), Just(200_000usize)])
            .prop_map(|(line, tokens)| Mutation::VeryLongLine { line, tokens }),
        (l.clone(), 0usize..8).prop_map(|(line, from)| Mutation::OtherDimension { line, from }),
        (l.clone(), proptest::collection::vec(any::<u8>(), 0..80)).prop_map(|(line, bytes)| Mutation::RandomLine { line, bytes }),
        l.prop_map(|line| Mutation::JoinLines { line }),
    ]
}

fn apply(lines: &mut Vec<Vec<String>>, m: &Mutation, other_dim: &str) {
    if lines.is_empty() {
        lines.push(Vec::new());
    }
    let n = lines.len();
    match m {
        Mutation::TruncateLine { line, keep } => lines[line % n].truncate(*keep),
        Mutation::SwapTokens { line, a, b } => {
            let t = &mut lines[line % n];
            if !t.is_empty() {
                let len = t.len();
                t.swap(a % len, b % len);
            }
        }
        Mutation::ReplaceToken { line, token, nasty } => {
            let t = &mut lines[line % n];
            if !t.is_empty() {
                let len = t.len();
                t[token % len] = NASTY[*nasty].to_string();
            }
        }
        Mutation::RandomNumber { line, token, value } => {
            let t = &mut lines[line % n];
            if t.len() > 1 {
                let len = t.len() - 1;
                t[1 + token % len] = format!("{value:e}");
            }
        }
        Mutation::DropLine { line } => {
            lines.remove(line % n);
        }
        Mutation::DuplicateLine { line } => {
            let copy = lines[line % n].clone();
            lines.insert(line % n, copy);
        }
        Mutation::SelfEdge { line } => {
            let t = &mut lines[line % n];
            if t.len() > 2 {
                t[2] = t[1].clone();
            }
        }
        Mutation::NegateId { line } => {
            let t = &mut lines[line % n];
            if t.len() > 1 {
                t[1] = format!("-{}", t[1]);
            }
        }
        Mutation::HugeId { line, which, id } => {
            let t = &mut lines[line % n];
            if t.len() > *which {
                t[*which] = id.to_string();
            }
        }
        Mutation::VeryLongLine { line, tokens } => {
            let mut t = lines[line % n].clone();
            t.truncate(1);
            t.extend(std::iter::repeat("1.5".to_string()).take(*tokens));
            lines.insert(line % n, t);
        }
        Mutation::OtherDimension { line, from } => {
            let other: Vec<&str> = other_dim.lines().collect();
            if !other.is_empty() {
                let t = other[from % other.len()].split_ascii_whitespace().map(String::from).collect();
                lines.insert(line % n, t);
            }
        }
        Mutation::RandomLine { line, bytes } => {
            let text = String::from_utf8_lossy(bytes).into_owned();
            lines.insert(line % n, vec![text]);
        }
        Mutation::JoinLines { line } => {
            let i = line % n;
            if i + 1 < n {
                let next = lines.remove(i + 1);
                lines[i].extend(next);
            }
        }
    }
}

thread_local! {
    /// Executions and successful solves of the test running on this thread.
    static EXECUTIONS: Cell<usize> = const { Cell::new(0) };
    static SOLVED: Cell<usize> = const { Cell::new(0) };
    /// Reads under `skip` / `repair`, and those that skipped or repaired something.
    static LENIENT: Cell<usize> = const { Cell::new(0) };
    static LENIENT_READ: Cell<usize> = const { Cell::new(0) };
}

fn bump(counter: &'static std::thread::LocalKey<Cell<usize>>) {
    counter.with(|c| c.set(c.get() + 1));
}

/// The property: parse, and when that succeeds, a short incremental run; never a panic, never a
/// silently non-finite result. The text is read under every [`BadRecords`] policy: `skip` and
/// `repair` return a dataset or a parse error too, report only lines of the text, and what they
/// return solves like any dataset.
fn check(text: &str, format: Option<Format>) -> Result<(), TestCaseError> {
    bump(&EXECUTIONS);
    let lines = text.lines().count();
    let strict = io::read_str(text, "fuzz.txt", format);
    let strict_ok = strict.is_ok();
    check_read(strict, lines)?;
    for policy in [BadRecords::Skip, BadRecords::Repair] {
        bump(&LENIENT);
        let read = io::read_str_with(text, "fuzz.txt", format, policy);
        if let Ok(d) = &read {
            if strict_ok {
                prop_assert!(d.bad_records.is_empty(), "{policy}: a file read strictly has bad records {:?}", d.bad_records);
                continue; // the same dataset as the strict one, solved already
            }
            for r in &d.bad_records.records {
                prop_assert!(r.line >= 1 && r.line <= lines, "{policy}: bad record at line {} of {lines}", r.line);
            }
            if !d.bad_records.is_empty() {
                bump(&LENIENT_READ);
            }
        }
        check_read(read, lines)?;
    }
    Ok(())
}

/// A read's result: a parse error within the text, or a dataset that a short incremental run
/// solves to finite values (or refuses).
fn check_read(read: isam::Result<io::Dataset>, lines: usize) -> Result<(), TestCaseError> {
    let dataset = match read {
        Ok(d) => d,
        Err(Error::Parse { line, message, .. }) => {
            prop_assert!(!message.is_empty());
            prop_assert!(line <= lines + 1, "error line {line} beyond the {lines} lines: {message}");
            return Ok(());
        }
        Err(other) => return Err(TestCaseError::fail(format!("reader returned a non-parse error: {other}"))),
    };
    if dataset.entries.len() > 2000 {
        return Ok(());
    }
    let params = IsamParams { reorder_every: 3, ..IsamParams::default() };
    if let Ok(run) = run_incremental(&dataset, &params, |_, _| {}) {
        bump(&SOLVED);
        for (k, v) in run.solver.estimate().iter() {
            prop_assert!(v.is_finite(), "Ok with a non-finite estimate of {k}: {v:?}");
        }
        prop_assert!(run.stats.chi2.is_finite(), "Ok with chi2 {}", run.stats.chi2);
    }
    Ok(())
}

fn runner() -> TestRunner {
    TestRunner::new(Config { cases: cases(), failure_persistence: None, ..Config::default() })
}

fn fuzz_format(format: Format) {
    let [a, b] = templates(format);
    // Both templates parse and solve as they are.
    for t in [a, b] {
        let d = io::read_str(t, "template", Some(format)).unwrap_or_else(|e| panic!("{format} template: {e}"));
        run_incremental(&d, &IsamParams::default(), |_, _| {}).unwrap_or_else(|e| panic!("{format} template: {e}"));
    }
    // 1. Structured corruptions of a valid file.
    let strategy = (any::<bool>(), proptest::collection::vec(mutation(), 1..4), any::<bool>());
    runner()
        .run(&strategy, |(three_d, mutations, forced)| {
            let (base, other) = if three_d { (b, a) } else { (a, b) };
            let mut lines: Vec<Vec<String>> =
                base.lines().map(|l| l.split_ascii_whitespace().map(String::from).collect()).collect();
            for m in &mutations {
                apply(&mut lines, m, other);
            }
            let text: String = lines.iter().map(|t| t.join(" ") + "\n").collect();
            check(&text, if forced { Some(format) } else { None })
        })
        .unwrap_or_else(|e| panic!("{format} corruptions: {e}"));
    // 2. Token soup: records of the format's names with random and nasty numbers.
    let names = record_names(format);
    let token = prop_oneof![
        (0..NASTY.len()).prop_map(|i| NASTY[i].to_string()),
        (0u64..8).prop_map(|i| i.to_string()),
        (-10.0f64..10.0).prop_map(|v| v.to_string()),
    ];
    let record = (0..names.len(), proptest::collection::vec(token, 0..32));
    runner()
        .run(&proptest::collection::vec(record, 1..24), |records| {
            let text: String = records.iter().map(|(n, t)| format!("{} {}\n", names[*n], t.join(" "))).collect();
            check(&text, Some(format))?;
            check(&text, None)
        })
        .unwrap_or_else(|e| panic!("{format} token soup: {e}"));
    // 3. Arbitrary bytes, from memory and from a file (the UTF-8 check of io::read).
    let dir = std::env::temp_dir().join(format!("isam-fuzz-{}-{}", std::process::id(), format));
    let _ = std::fs::create_dir_all(&dir);
    let file = dir.join("input.txt");
    runner()
        .run(&proptest::collection::vec(any::<u8>(), 0..600), |bytes| {
            check(&String::from_utf8_lossy(&bytes), Some(format))?;
            if std::fs::write(&file, &bytes).is_ok() {
                bump(&EXECUTIONS);
                match io::read(&file, Some(format)) {
                    Ok(_) | Err(Error::Parse { .. }) => {}
                    Err(e) => return Err(TestCaseError::fail(format!("io::read: {e}"))),
                }
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{format} bytes: {e}"));
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!(
        "fuzz {format}: {} executions without a failure ({} cases per strategy; {} solved Ok; also read {} times under skip/repair, {} of them skipping or repairing records)",
        EXECUTIONS.with(Cell::get),
        cases(),
        SOLVED.with(Cell::get),
        LENIENT.with(Cell::get),
        LENIENT_READ.with(Cell::get)
    );
}

#[test]
fn fuzz_isam_text() {
    fuzz_format(Format::Isam);
}

#[test]
fn fuzz_g2o() {
    fuzz_format(Format::G2o);
}

#[test]
fn fuzz_toro() {
    fuzz_format(Format::Toro);
}

/// A few representative bad inputs and their messages (shown with --nocapture).
#[test]
fn example_error_messages() {
    let cases: &[(&str, &str, &str)] = &[
        ("NaN measurement", "ODOMETRY 0 1 nan 0 0 10 0 0 10 0 20\n", "not finite"),
        ("huge id", "ODOMETRY 0 72057594037927936 1 0 0 10 0 0 10 0 20\n", "too large"),
        ("negative id", "EDGE_SE2 0 -1 1 0 0 100 0 0 100 0 400\nVERTEX_SE2 0 0 0 0\n", "not a valid id"),
        ("edge to self", "VERTEX2 0 0 0 0\nEDGE2 0 0 1 0 0 100 0 100 400 0 0\n", "to itself"),
        ("mixed 2D/3D", "ODOMETRY 0 1 1 0 0 10 0 0 10 0 20\nEDGE3 1 2 1 0 0 0 0 0\n", "cannot be mixed"),
        ("truncated line", "ODOMETRY 0 1 1 0 0 10 0\n", "expects 11 numbers"),
        ("very long line", &format!("ODOMETRY 0 1 {}\n", "1 ".repeat(100_000)), "got more than 11"),
        ("infinite information", "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 inf 0 0 100 0 400\n", "not finite"),
        ("not positive definite", "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 2 0 1 0 400\n", "not positive definite"),
        ("zero sqrt-information", "ODOMETRY 0 1 1 0 0 0 0 0 10 0 20\n", "must be positive"),
        ("disconnected edge", "ODOMETRY 0 1 1 0 0 10 0 0 10 0 20\nODOMETRY 5 6 1 0 0 10 0 0 10 0 20\n", "never seen before"),
    ];
    for (what, text, expect) in cases {
        let e = io::read_str(text, "bad.txt", None).err().unwrap_or_else(|| panic!("{what}: accepted"));
        let message = e.to_string();
        assert!(matches!(e, Error::Parse { .. }), "{what}: {message}");
        assert!(message.contains(expect), "{what}: {message}");
        let shown: String = message.chars().take(200).collect();
        eprintln!("{what}: {shown}");
    }
}

/// One seeded mutation of a checkpoint's bytes, and its name for the counts.
fn mutate_checkpoint(good: &[u8], rng: &mut isam::testing::Rng, strategy: usize) -> Vec<u8> {
    let mut bad = good.to_vec();
    let n = bad.len();
    match strategy {
        // 1 to 4 bytes xor a non-zero value
        0 => {
            for _ in 0..1 + rng.below(4) {
                let at = rng.below(n);
                bad[at] ^= 1 + rng.below(255) as u8;
            }
        }
        // truncated anywhere
        1 => bad.truncate(rng.below(n)),
        // 1 to 16 bytes inserted: random, or characters that keep the text plausible
        2 => {
            let at = rng.below(n + 1);
            let plausible = b"0123456789 ,.-e\n\"{}[]:";
            let bytes: Vec<u8> = (0..1 + rng.below(16))
                .map(|_| if rng.chance(0.5) { plausible[rng.below(plausible.len())] } else { rng.below(256) as u8 })
                .collect();
            bad.splice(at..at, bytes);
        }
        // 1 to 16 bytes deleted
        3 => {
            let at = rng.below(n);
            let end = (at + 1 + rng.below(16)).min(n);
            bad.drain(at..end);
        }
        // a chunk of the file copied elsewhere
        4 => {
            let from = rng.below(n);
            let chunk: Vec<u8> = bad[from..(from + 1 + rng.below(64)).min(n)].to_vec();
            let at = rng.below(n + 1);
            bad.splice(at..at, chunk);
        }
        // one digit changed to another (an edited measurement, count or checksum)
        _ => {
            let digits: Vec<usize> = (0..n).filter(|&i| bad[i].is_ascii_digit()).collect();
            let at = digits[rng.below(digits.len())];
            bad[at] = b'0' + ((bad[at] - b'0' + 1 + rng.below(9) as u8) % 10);
        }
    }
    bad
}

const CHECKPOINT_STRATEGIES: [&str; 6] = ["byte flips", "truncations", "insertions", "deletions", "splices", "digit edits"];

/// Checkpoints as a fuzzed input (issue 12): seeded mutations of real checkpoint files (Manhattan
/// after 60 steps, 2D; sphere400 after 30 steps with a Cauchy kernel, 3D), loaded from memory and,
/// for every tenth, from a file. Every mutated checkpoint is refused with an error, or (when the
/// mutation left the content the same) loads to the identical solver; nothing panics.
#[test]
fn fuzz_checkpoints() {
    use isam::runner::OnlineRun;
    use isam::Isam;
    let data = |name: &str| {
        io::read(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets").join(name), None).unwrap()
    };
    let mut checkpoints = Vec::new();
    for (name, steps, robust) in [("manhattanOlson3500.txt", 60, None), ("sphere400.txt", 30, Some(isam::factors::RobustKernel::Cauchy(1.0)))] {
        let d = data(name);
        let solver = Isam::new(IsamParams { reorder_every: 20, ..IsamParams::default() }).unwrap();
        let mut online = OnlineRun::new(solver, None, robust).unwrap();
        for range in d.steps().into_iter().take(steps) {
            online.step(&d.entries[range], &d.vertices, &d.path).unwrap();
        }
        let (solver, _) = online.finish().unwrap();
        checkpoints.push((name, solver.to_checkpoint_bytes().unwrap()));
    }
    let dir = std::env::temp_dir().join(format!("isam-fuzz-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("mutated.ckpt");
    let mut rng = isam::testing::Rng::new(0x1c4e_c0de);
    let (mut executions, mut refused, mut identical) = (0usize, 0usize, 0usize);
    let mut per_strategy = [0usize; 6];
    for (name, good) in &checkpoints {
        for (strategy, label) in CHECKPOINT_STRATEGIES.iter().enumerate() {
            for case in 0..cases() as usize {
                let bad = mutate_checkpoint(good, &mut rng, strategy);
                let from_file = case % 10 == 0;
                let loaded = std::panic::catch_unwind(|| {
                    if from_file {
                        std::fs::write(&file, &bad).unwrap();
                        Isam::load(&file)
                    } else {
                        Isam::from_checkpoint_bytes(&bad)
                    }
                })
                .unwrap_or_else(|_| panic!("{name}, {label} case {case}: loading panicked"));
                executions += 1;
                per_strategy[strategy] += 1;
                match loaded {
                    Err(e) => {
                        assert!(!e.to_string().is_empty());
                        refused += 1;
                    }
                    Ok(solver) => {
                        let again = solver.to_checkpoint_bytes().unwrap();
                        assert!(again == *good, "{name}, {label} case {case}: a mutated checkpoint loaded to a different solver");
                        identical += 1;
                    }
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let counts: Vec<String> = CHECKPOINT_STRATEGIES.iter().zip(per_strategy).map(|(l, n)| format!("{n} {l}")).collect();
    eprintln!(
        "fuzz checkpoint: {executions} executions without a failure ({}; {refused} refused, {identical} loaded identically)",
        counts.join(", ")
    );
    assert_eq!(refused + identical, executions);
}
