//! Hostile model files: each must be refused with a located error, quickly, without a
//! panic; one test per bug found (issue "Hardening against bad input").

use stance_model::*;
use std::time::{Duration, Instant};

fn reference() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/mclean2003.yaml")).unwrap()
}

/// The reference model with `from` (which must occur exactly once) replaced by `to`.
fn with(from: &str, to: &str) -> String {
    let text = reference();
    assert_eq!(text.matches(from).count(), 1, "'{from}' must occur once");
    text.replace(from, to)
}

/// 1-based line of the `nth` (0-based) line of `text` that contains `needle`.
fn line_of(text: &str, needle: &str, nth: usize) -> usize {
    text.lines()
        .enumerate()
        .filter(|(_, l)| l.contains(needle))
        .nth(nth)
        .unwrap_or_else(|| panic!("'{needle}' #{nth} not in the text"))
        .0
        + 1
}

/// Loads `text` as `bad.yaml`; expects an error of `kind`, at `line`, whose printed
/// form names `item` and contains `says`; returns the printed form.
fn refused(text: &str, kind: ErrorKind, line: usize, item: &str, says: &str) -> String {
    let e = Model::from_yaml(text, "bad.yaml").expect_err("the model should be refused");
    let shown = e.to_string();
    assert_eq!(e.kind, kind, "{shown}");
    assert_eq!(e.line, Some(line), "line of: {shown}");
    assert!(shown.starts_with(&format!("bad.yaml:{line}: ")), "{shown}");
    assert!(shown.contains(item), "names {item}: {shown}");
    assert!(shown.contains(says), "says '{says}': {shown}");
    assert!(!e.hint.is_empty(), "a hint says what to do: {shown}");
    shown
}

// 1. Panic: a model without segments.

#[test]
fn zero_segment_model_is_refused() {
    let text = "name: empty\ngravity: [0, 0, -9.81]\nsegments: []\njoints: []\n";
    refused(
        text,
        ErrorKind::NoSegments,
        3,
        "segments",
        "the model has no segments",
    );
}

// 2. Hang: deep nesting and huge files, bounded before parsing.

#[test]
fn deeply_nested_brackets_are_refused_quickly() {
    let depth = 200_000;
    let text = format!(
        "name: deep\ngravity: [0, 0, -9.81]\nsegments: {}{}\njoints: []\n",
        "[".repeat(depth),
        "]".repeat(depth)
    );
    assert!(text.len() > 400_000);
    let start = Instant::now();
    let shown = refused(&text, ErrorKind::TooDeep, 3, "brackets", "deeper than 64");
    assert!(
        start.elapsed() < Duration::from_secs(2),
        "{:?}",
        start.elapsed()
    );
    assert!(shown.contains("column 75"), "{shown}");
}

#[test]
fn deeply_nested_block_items_are_refused_quickly() {
    // 200,000 levels of `- ` items on one line, and of indentation on many.
    let dashes = format!("name: deep\nsegments:\n{}x\n", "- ".repeat(200_000));
    let indented: String = (0..2_000)
        .map(|k| format!("{}k{k}:\n", " ".repeat(k)))
        .collect();
    let indented = format!("name: deep\nsegments:\n{indented}");
    for text in [dashes, indented] {
        let start = Instant::now();
        let e = Model::from_yaml(&text, "bad.yaml").unwrap_err();
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "{:?}",
            start.elapsed()
        );
        assert_eq!(e.kind, ErrorKind::TooDeep, "{e}");
        assert!(e.line.is_some(), "{e}");
        assert!(e.to_string().starts_with("bad.yaml:"), "{e}");
    }
}

#[test]
fn oversized_model_file_is_refused_before_reading() {
    let path = std::env::temp_dir().join(format!("stance-hostile-big-{}.yaml", std::process::id()));
    let f = std::fs::File::create(&path).unwrap();
    f.set_len(guard::MAX_FILE_BYTES as u64 + 1).unwrap();
    let start = Instant::now();
    let e = Model::load(&path).unwrap_err();
    std::fs::remove_file(&path).unwrap();
    assert!(
        start.elapsed() < Duration::from_secs(2),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(e.kind, ErrorKind::TooLarge, "{e}");
    assert!(
        e.to_string().starts_with(&path.display().to_string()),
        "{e}"
    );
    assert!(e.message.contains("16 MiB"), "{e}");
}

// 3. Accepted though invalid: numbers outside their physical range.

#[test]
fn huge_segment_mass_is_out_of_range() {
    let text = with("mass: 3.03 ", "mass: 1e308 ");
    refused(
        &text,
        ErrorKind::OutOfRange,
        line_of(&text, "name: tibia", 0),
        "segment 'tibia'",
        "mass 1e308 kg is outside the physical range 0..=10000 kg",
    );
}

#[test]
fn massless_foot_without_inertia_is_refused() {
    let text = with(
        "    mass: 0.96            # Table 1\n    com: [0.0, 0.0666, -0.035]",
        "    mass: 0.0\n    com: [0.0, 0.0666, -0.035]",
    )
    .replace("    inertia: {xx: 0.0047, yy: 0.0012, zz: 0.0051}\n", "");
    refused(
        &text,
        ErrorKind::InvalidValue,
        line_of(&text, "name: foot", 0),
        "segment 'foot'",
        "would move no mass",
    );
}

#[test]
fn huge_moment_arm_is_out_of_range() {
    let text = with(
        "moment_arms: {hip_flexion: 0.03}",
        "moment_arms: {hip_flexion: 1e308}",
    );
    let name = "iliopsoas";
    assert!(text.contains(&format!("name: {name},")));
    refused(
        &text,
        ErrorKind::OutOfRange,
        line_of(&text, &format!("name: {name},"), 0),
        &format!("muscle '{name}'"),
        "moment arm on 'hip_flexion' 1e308 m is outside the physical range -1..=1 m",
    );
}

#[test]
fn negative_contact_stiffness_is_refused() {
    let text = with("stiffness: 2500.0", "stiffness: -2500.0");
    refused(
        &text,
        ErrorKind::InvalidValue,
        line_of(&text, "- segment: foot", 0),
        "contact group on 'foot'",
        "stiffness -2500 N/m is negative",
    );
}

#[test]
fn negative_contact_damping_is_refused() {
    let text = with(
        "damping: 500.0             #",
        "damping: -500.0             #",
    );
    refused(
        &text,
        ErrorKind::InvalidValue,
        line_of(&text, "- segment: foot", 0),
        "contact group on 'foot'",
        "damping -500 N s/m^2 is negative",
    );
}

#[test]
fn negative_friction_coefficient_is_refused() {
    let text = with("friction_damping: 700.0", "friction_damping: -700.0");
    refused(
        &text,
        ErrorKind::InvalidValue,
        line_of(&text, "- segment: foot", 0),
        "contact group on 'foot'",
        "friction_damping -700 N s/m is negative",
    );
}

#[test]
fn negative_segment_length_is_refused() {
    let text = with("length: 0.3526", "length: -0.3526");
    refused(
        &text,
        ErrorKind::InvalidValue,
        line_of(&text, "name: tibia", 0),
        "segment 'tibia'",
        "length -0.3526 m is negative",
    );
}

#[test]
fn duplicate_frame_name_is_refused() {
    let text = format!(
        "{}  - name: knee_load\n    segment: femur\n",
        reference().trim_end_matches('\n').to_string() + "\n"
    );
    refused(
        &text,
        ErrorKind::DuplicateName,
        line_of(&text, "name: knee_load", 1),
        "frame 'knee_load'",
        "two frames have this name",
    );
}

#[test]
fn negative_subject_mass_is_refused() {
    let text = with("mass_kg: 70.0", "mass_kg: -70.0");
    refused(
        &text,
        ErrorKind::InvalidValue,
        line_of(&text, "subject:", 0),
        "subject",
        "subject mass -70 kg is negative",
    );
}

#[test]
fn zero_subject_height_is_refused() {
    let text = with("height_m: 1.73", "height_m: 0");
    refused(
        &text,
        ErrorKind::InvalidValue,
        line_of(&text, "subject:", 0),
        "subject",
        "subject height 0 m is zero",
    );
}

// 4. Vague messages.

#[test]
fn unclosed_quote_is_reported_where_it_opens() {
    // The quote swallows text up to the next quote, on the next line with one, and
    // the parser fails there; the error must point at the line that opened it.
    let text = with(
        "positive: \"tilt to the right (left side rises)\"}",
        "positive: \"tilt to the right (left side rises)}",
    );
    let opened = line_of(&text, "positive: \"tilt to the right", 0);
    let shown = refused(
        &text,
        ErrorKind::Syntax,
        opened,
        "quoted string",
        "is not closed on its line",
    );
    assert!(shown.contains("column"), "{shown}");

    // A quote left open on the model's name line, 40 lines before any other quote.
    let text = with("name: mclean2003\n", "name: \"mclean2003\n");
    let e = Model::from_yaml(&text, "bad.yaml").unwrap_err();
    assert_eq!(e.kind, ErrorKind::Syntax, "{e}");
    assert_eq!(e.line, Some(line_of(&text, "name: \"mclean2003", 0)), "{e}");
}

#[test]
fn number_beyond_a_double_is_out_of_range() {
    let text = with("mass: 3.03 ", "mass: 1e309 ");
    let shown = refused(
        &text,
        ErrorKind::OutOfRange,
        line_of(&text, "mass: 1e309", 0),
        "segments[2].mass",
        "the number 1e309 is out of the range of a double",
    );
    assert!(!shown.contains("invalid type"), "{shown}");
}

// 5. Fuzz: mutated reference models load or are refused, never panic, never hang.

/// xorshift64*, fixed seed: the same cases every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Byte ranges of the numbers in `text` (digits with sign, point and exponent).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = vec![];
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() {
            let start = if i > 0 && b[i - 1] == b'-' { i - 1 } else { i };
            while i < b.len() && (b[i].is_ascii_digit() || b"._eE+-".contains(&b[i])) {
                i += 1;
            }
            out.push((start, i));
        } else {
            i += 1;
        }
    }
    out
}

/// One random mutation of `text`: characters, lines, numbers or nesting.
fn mutate(rng: &mut Rng, text: &str) -> String {
    const EXTREMES: &[&str] = &[
        "1e308",
        "-1e308",
        "1e309",
        "-1e309",
        "-1",
        "0",
        "-0.0",
        "nan",
        ".nan",
        ".inf",
        "-.inf",
        "\"\"",
        "''",
        "1e-320",
        "~",
        "[]",
        "{}",
        "18446744073709551616",
        "0x10",
    ];
    const CHARS: &[u8] = b" :-[]{},#\"'\t\n0a|>&*!?%@`\\";
    let mut lines: Vec<&str> = text.split_inclusive('\n').collect();
    let n = text.len();
    // Mutations work on char boundaries: the reference model is ASCII but mutations
    // may insert multi-byte text; fall back to the start when a cut is not on one.
    let at = |k: usize| {
        let mut k = k.min(n);
        while !text.is_char_boundary(k) {
            k -= 1;
        }
        k
    };
    match rng.below(9) {
        0 => {
            let a = at(rng.below(n));
            let b = at(a + 1 + rng.below(12));
            format!("{}{}", &text[..a], &text[b..])
        }
        1 => {
            let a = at(rng.below(n));
            let c = CHARS[rng.below(CHARS.len())] as char;
            let b = at(a + 1);
            format!("{}{c}{}", &text[..a], &text[b..])
        }
        2 => {
            let k = rng.below(lines.len());
            lines.remove(k);
            lines.concat()
        }
        3 => {
            let k = rng.below(lines.len());
            let line = lines[k];
            lines.insert(k, line);
            lines.concat()
        }
        4 => {
            let (a, b) = (rng.below(lines.len()), rng.below(lines.len()));
            lines.swap(a, b);
            lines.concat()
        }
        5 | 6 => {
            let nums = numbers(text);
            let (a, b) = nums[rng.below(nums.len())];
            let x = EXTREMES[rng.below(EXTREMES.len())];
            format!("{}{x}{}", &text[..a], &text[b..])
        }
        7 => {
            let a = at(rng.below(n));
            let depth = [10, 70, 1_000, 50_000][rng.below(4)];
            let open = ["[", "{", "- ", "[{"][rng.below(4)].repeat(depth);
            format!("{}{open}{}", &text[..a], &text[a..])
        }
        _ => {
            // Indent a random line deeper, or strip its indentation.
            let k = rng.below(lines.len());
            let line = lines[k];
            let new = if rng.below(2) == 0 {
                format!("{}{line}", " ".repeat(1 + rng.below(200)))
            } else {
                line.trim_start().to_string()
            };
            lines[k] = &new;
            lines.concat()
        }
    }
}

/// 800 cases (about 4 s in debug); `STANCE_FUZZ_CASES=N STANCE_FUZZ_SEED=S` runs others.
#[test]
fn mutated_reference_model_never_panics_or_hangs() {
    let text = reference();
    let env = |key: &str, default: u64| {
        std::env::var(key)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let mut rng = Rng(env("STANCE_FUZZ_SEED", 0x5eed_2003_0000_0001) | 1);
    let (mut ok, mut refused) = (0, 0);
    let whole = Instant::now();
    for case in 0..env("STANCE_FUZZ_CASES", 800) {
        let mut bad = text.clone();
        for _ in 0..1 + rng.below(3) {
            bad = mutate(&mut rng, &bad);
        }
        let start = Instant::now();
        let result = std::panic::catch_unwind(|| Model::from_yaml(&bad, "fuzz.yaml"));
        let took = start.elapsed();
        let shown = |bad: &str| bad.chars().take(2_000).collect::<String>();
        match result {
            Ok(Ok(_)) => ok += 1,
            Ok(Err(e)) => {
                refused += 1;
                assert!(e.to_string().starts_with("fuzz.yaml"), "case {case}: {e}");
            }
            Err(_) => panic!("case {case} panicked on:\n{}", shown(&bad)),
        }
        assert!(
            took < Duration::from_secs(2),
            "case {case} took {took:?} on:\n{}",
            shown(&bad)
        );
    }
    assert!(ok > 0 && refused > 0, "{ok} loaded, {refused} refused");
    eprintln!("{ok} loaded, {refused} refused in {:?}", whole.elapsed());
}
