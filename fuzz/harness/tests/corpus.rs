//! The fuzz targets on stable, for a bounded time: every harness function over every file of
//! its corpus (`fuzz/corpus/<target>/`) and of its regressions (`fuzz/regressions/<target>/`),
//! then over deterministic pseudo-random and mutated inputs; and the inputs of known, still
//! unfixed bugs (`fuzz/known-bugs/<target>/`) must still fail. `FIREFIELD_FUZZ_CASES` sets the
//! number of generated inputs per target (default 10 000); a failing input is written to the
//! temporary directory and named in the failure, to be replayed with
//! `cargo +nightly fuzz run <target> <file>` or added to `fuzz/regressions/<target>/`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use ciborium::Value;
use firefield_fuzz_harness::{TARGETS, Target, Verdict, seeds};

const DEFAULT_CASES: u64 = 10_000;

fn fuzz_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The files of `dir`, sorted by name; none when it does not exist.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<(String, Vec<u8>)> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    files.sort();
    files
}

fn corpus(target: &Target) -> Vec<(String, Vec<u8>)> {
    files(&fuzz_dir().join("corpus").join(target.name))
}

/// Runs `target` on `input`; a panic or a violation is an `Err` describing it.
fn run(target: &Target, input: &[u8]) -> Result<Verdict, String> {
    match catch_unwind(AssertUnwindSafe(|| (target.check)(input))) {
        Ok(Ok(verdict)) => Ok(verdict),
        Ok(Err(violation)) => Err(violation.to_string()),
        Err(panic) => Err(format!(
            "panicked: {}",
            panic
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| panic.downcast_ref::<&str>().copied())
                .unwrap_or("(no message)")
        )),
    }
}

/// Keeps a failing input where a developer can replay it, and says where.
fn keep(target: &Target, label: &str, input: &[u8]) -> String {
    let path = std::env::temp_dir().join(format!("firefield-fuzz-{}-{label}", target.name));
    std::fs::write(&path, input).unwrap();
    path.display().to_string()
}

#[test]
fn every_target_has_a_corpus_with_valid_and_bad_seeds() {
    for target in TARGETS {
        let seeds = seeds::seeds(target.name);
        assert!(
            seeds.iter().any(|s| s.name.starts_with("valid-"))
                && seeds.iter().any(|s| s.name.starts_with("bad-")),
            "{}: the seeds need at least one valid and one bad input",
            target.name
        );
        let corpus = corpus(target);
        for seed in &seeds {
            assert!(
                corpus
                    .iter()
                    .any(|(name, bytes)| *name == seed.name && *bytes == seed.bytes),
                "fuzz/corpus/{}/{} is missing or stale: run `cargo run -p \
                 firefield-fuzz-harness --example write_corpus`",
                target.name,
                seed.name
            );
        }
    }
}

#[test]
fn corpus_and_regression_files_meet_their_verdicts() {
    let mut failures = Vec::new();
    for target in TARGETS {
        let regressions = files(&fuzz_dir().join("regressions").join(target.name));
        for (name, bytes) in corpus(target).iter().chain(&regressions) {
            match run(target, bytes) {
                Err(what) => failures.push(format!("{}/{name}: {what}", target.name)),
                Ok(verdict) => {
                    if let Some(expected) = seeds::expected(name) {
                        if verdict != expected {
                            failures.push(format!(
                                "{}/{name}: {verdict:?}, expected {expected:?}",
                                target.name
                            ));
                        }
                    }
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Inputs that break an invariant today (`fuzz/known-bugs/<target>/`), each a bug reported
/// and not yet fixed, named after it. They must still fail: once one passes, its bug is fixed
/// and the file belongs in `fuzz/regressions/<target>/`, where it must keep passing.
#[test]
fn known_bugs_still_reproduce() {
    for target in TARGETS {
        for (name, bytes) in files(&fuzz_dir().join("known-bugs").join(target.name)) {
            assert!(
                run(target, &bytes).is_err(),
                "fuzz/known-bugs/{t}/{name} no longer breaks an invariant: its bug is fixed; \
                 move it to fuzz/regressions/{t}/",
                t = target.name
            );
        }
    }
}

#[test]
fn generated_inputs_break_no_invariant() {
    let cases = std::env::var("FIREFIELD_FUZZ_CASES")
        .ok()
        .map_or(DEFAULT_CASES, |v| {
            v.parse().expect("FIREFIELD_FUZZ_CASES is a count")
        });
    let mut failures = Vec::new();
    for target in TARGETS {
        let corpus = corpus(target);
        let mut accepted = 0_u64;
        for case in 0..cases {
            let seed = fnv1a(target.name.as_bytes()) ^ case.wrapping_mul(0x9e37_79b9_7f4a_7c15);
            let input = generate(&mut Rng(seed), &corpus);
            match run(target, &input) {
                Ok(Verdict::Accepted) => accepted += 1,
                Ok(Verdict::Refused) => {}
                Err(what) => {
                    let path = keep(target, &format!("case-{case}"), &input);
                    failures.push(format!("{} case {case} ({path}): {what}", target.name));
                }
            }
        }
        println!(
            "{}: {cases} generated inputs, {accepted} accepted",
            target.name
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// SplitMix64: a small, fixed pseudo-random sequence.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A number in `0..n` (`n > 0`).
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Byte strings that tend to break decoders: CBOR heads claiming 2⁶⁴ − 1 items, CBOR floats
/// (NaN, ∞, the largest f64), integers at type boundaries, and hostile text numbers.
const INTERESTING: &[&[u8]] = &[
    &[0x1b, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
    &[0x5b, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
    &[0x9b, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x00],
    &[0xbf],
    &[0xff],
    &[0xf9, 0x7e, 0x00],
    &[0xf9, 0x7c, 0x00],
    &[0xfb, 0x7f, 0xef, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
    &[0x3b, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
    &[0x1a, 0x3b, 0x9a, 0xca, 0x00],
    &[0xc2, 0x49, 0x01, 0, 0, 0, 0, 0, 0, 0, 0],
    &[0xd8, 0x18],
    b"1e999",
    b"-1e308",
    b"1e-320",
    b"-1",
    b"0",
    b"nan",
    b".nan",
    b".inf",
    b"inf",
    b"4294967296",
    b"18446744073709551616",
    b"1000000000",
    b"&a [1]",
    b"*a",
    b"[[[[[[[[[[[[[[[[[[[[",
    b"\n",
    b"\r\n",
    b" ",
    b"\0",
    b"\xff\xfe",
];

/// Numbers that text parsers must refuse or carry through without harm.
const NUMBERS: &[&[u8]] = &[
    b".nan",
    b".inf",
    b"-.inf",
    b"nan",
    b"inf",
    b"1e999",
    b"-1e999",
    b"1e308",
    b"-1e308",
    b"1e-320",
    b"-0",
    b"0",
    b"-1",
    b"4294967295",
    b"4294967296",
    b"18446744073709551616",
    b"1000000000",
    b"0x10",
    b"1_000",
    b"",
];

/// One input: random bytes, or a corpus file with a few mutations: of its CBOR structure
/// when it is CBOR (valid CBOR of the wrong content reaches the validation), of its bytes
/// otherwise or as well.
fn generate(rng: &mut Rng, corpus: &[(String, Vec<u8>)]) -> Vec<u8> {
    if corpus.is_empty() || rng.below(8) == 0 {
        let len = rng.below(256);
        return (0..len).map(|_| rng.next() as u8).collect();
    }
    let mut input = rng.pick(corpus).1.clone();
    if rng.below(2) == 0 {
        if let Ok(mut value) = ciborium::from_reader::<Value, _>(input.as_slice()) {
            for _ in 0..=rng.below(2) {
                mutate_value(rng, &mut value);
            }
            input.clear();
            ciborium::into_writer(&value, &mut input).unwrap();
            if rng.below(4) != 0 {
                return input;
            }
        }
    }
    let edits = if rng.below(2) == 0 {
        1
    } else {
        2 + rng.below(3)
    };
    for _ in 0..edits {
        mutate(rng, &mut input, corpus);
    }
    input
}

fn count_nodes(v: &Value) -> usize {
    1 + match v {
        Value::Array(items) => items.iter().map(count_nodes).sum(),
        Value::Map(entries) => entries.iter().map(|(_, v)| count_nodes(v)).sum(),
        Value::Tag(_, inner) => count_nodes(inner),
        _ => 0,
    }
}

/// The `k`-th node of `v` in pre-order (map values only, not keys).
fn nth_node<'v>(v: &'v mut Value, k: &mut usize) -> Option<&'v mut Value> {
    if *k == 0 {
        return Some(v);
    }
    *k -= 1;
    match v {
        Value::Array(items) => items.iter_mut().find_map(|item| nth_node(item, k)),
        Value::Map(entries) => entries.iter_mut().find_map(|(_, item)| nth_node(item, k)),
        Value::Tag(_, inner) => nth_node(inner, k),
        _ => None,
    }
}

/// Replaces or edits one node of a CBOR value: hostile numbers, wrong types, strings and
/// byte strings of the wrong length, map entries removed, duplicated or added.
fn mutate_value(rng: &mut Rng, root: &mut Value) {
    let mut k = rng.below(count_nodes(root));
    let Some(node) = nth_node(root, &mut k) else {
        return;
    };
    let hostile_float = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -0.0,
        f64::MAX,
        f64::MIN_POSITIVE,
        -1.0,
        1.0e39,
        0.0,
    ];
    let hostile_int: [i128; 8] = [
        0,
        -1,
        1,
        65,
        1 << 32,
        i128::from(u64::MAX),
        i128::from(i64::MIN),
        1_000_000_000,
    ];
    match (rng.below(4), &mut *node) {
        (0, Value::Float(f)) => *f = *rng.pick(&hostile_float),
        (0, Value::Integer(i)) => {
            let v = i128::from(*i);
            let v = *rng.pick(&[v + 1, v - 1, v * 2, v / 2, -v]);
            if let Ok(new) = ciborium::value::Integer::try_from(v) {
                *i = new;
            }
        }
        (0, Value::Bytes(b)) => {
            if rng.below(2) == 0 {
                b.truncate(rng.below(b.len() + 1));
            } else {
                let n = 1 + rng.below(8);
                b.extend((0..n).map(|_| rng.next() as u8));
            }
        }
        (0, Value::Text(t)) => {
            *t = rng
                .pick(&["", "x", "spot/1", "map", "é", "add", "clear", "f32_le"])
                .to_string()
                .repeat(1 + rng.below(3) * rng.below(100));
        }
        (0 | 1, Value::Map(entries)) if !entries.is_empty() => {
            let i = rng.below(entries.len());
            match rng.below(3) {
                0 => {
                    entries.remove(i);
                }
                1 => {
                    let copy = entries[i].clone();
                    entries.push(copy);
                }
                _ => entries.push((Value::Text("extra".to_owned()), Value::Null)),
            }
        }
        (0 | 1, Value::Array(items)) if !items.is_empty() => {
            let i = rng.below(items.len());
            if rng.below(2) == 0 {
                items.remove(i);
            } else {
                let copy = items[i].clone();
                items.insert(i, copy);
            }
        }
        _ => {
            *node = match rng.below(8) {
                0 => Value::Float(*rng.pick(&hostile_float)),
                1 => Value::Integer(
                    ciborium::value::Integer::try_from(*rng.pick(&hostile_int)).unwrap(),
                ),
                2 => Value::Text(String::new()),
                3 => Value::Bytes(vec![0; rng.below(20)]),
                4 => Value::Null,
                5 => Value::Bool(true),
                6 => Value::Array(Vec::new()),
                _ => Value::Map(Vec::new()),
            };
        }
    }
}

fn mutate(rng: &mut Rng, input: &mut Vec<u8>, corpus: &[(String, Vec<u8>)]) {
    let len = input.len();
    let at = if len == 0 { 0 } else { rng.below(len + 1) };
    match rng.below(10) {
        9 if len > 0 => {
            // In text (PLY, YAML, a .npy header): a number replaced by a hostile one.
            let is_number = |b: &u8| b.is_ascii_digit() || b"+-.eE".contains(b);
            let start = (rng.below(len)..len).find(|&i| input[i].is_ascii_digit());
            if let Some(start) = start {
                let start = (0..start)
                    .rev()
                    .take_while(|&i| is_number(&input[i]))
                    .last()
                    .unwrap_or(start);
                let end = (start..len).find(|&i| !is_number(&input[i])).unwrap_or(len);
                let token = *rng.pick(NUMBERS);
                input.splice(start..end, token.iter().copied());
            }
        }
        0 if len > 0 => {
            let i = rng.below(len);
            input[i] ^= 1 << rng.below(8);
        }
        1 if len > 0 => {
            let i = rng.below(len);
            input[i] = *rng.pick(&[0x00, 0x01, 0x7f, 0x80, 0xff, 0x20, 0x0a, 0x30, 0x39]);
        }
        2 => {
            let chunk = *rng.pick(INTERESTING);
            input.splice(at..at, chunk.iter().copied());
        }
        3 if len > 0 => {
            // Overwrite with an interesting chunk (a float or a count in place of another).
            let chunk = *rng.pick(INTERESTING);
            let end = (at + chunk.len()).min(len);
            input.splice(at..end, chunk.iter().copied());
        }
        4 => {
            let end = (at + 1 + rng.below(16)).min(len);
            input.drain(at.min(end)..end);
        }
        5 => input.truncate(at),
        6 if len > 0 => {
            // Duplicate a slice (repeated fields, longer lists).
            let start = rng.below(len);
            let end = (start + 1 + rng.below(32)).min(len);
            let copy = input[start..end].to_vec();
            input.splice(at..at, copy);
        }
        7 => {
            // Splice in part of another corpus file.
            let other = &rng.pick(corpus).1;
            if !other.is_empty() {
                let start = rng.below(other.len());
                let end = (start + 1 + rng.below(64)).min(other.len());
                input.splice(at..at, other[start..end].iter().copied());
            }
        }
        _ => {
            let n = 1 + rng.below(8);
            let bytes: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
            input.splice(at..at, bytes);
        }
    }
}
