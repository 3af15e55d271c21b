//! Checks on a model file's text before and after the YAML parser sees it.
//!
//! Before: the file's size and its nesting depth are bounded ([`MAX_FILE_BYTES`],
//! [`MAX_NESTING`]), since the parser's time grows with the square of the nesting depth
//! (200,000 levels of brackets run for minutes). After a syntax error: a quoted string
//! left open is reported where it opened, not where the parser gave up, and a number
//! beyond the range of a double is called that instead of "invalid type: string".

use crate::{ErrorKind, ModelError};

/// The largest model file read, bytes (16 MiB; the bundled model is 15 KB).
pub const MAX_FILE_BYTES: usize = 16 << 20;

/// The deepest nesting of flow collections (`[`, `{`) and of block levels (indentation
/// and `- ` items) accepted (the bundled model nests 4 deep).
pub const MAX_NESTING: usize = 64;

/// A quoted scalar as the scan saw it: where it opened and closed (1-based lines and
/// columns), `close` None when the text ends inside it.
#[derive(Debug, Clone, Copy)]
struct Quote {
    line: usize,
    column: usize,
    close: Option<usize>,
}

struct Scan {
    /// Quoted scalars that span more than one line, or never close.
    open_quotes: Vec<Quote>,
}

fn too(
    kind: ErrorKind,
    file: &str,
    line: Option<usize>,
    message: String,
    hint: &str,
) -> ModelError {
    ModelError {
        kind,
        file: file.into(),
        line,
        item: String::new(),
        message,
        hint: hint.into(),
    }
}

/// Refuses text over [`MAX_FILE_BYTES`] or nested deeper than [`MAX_NESTING`], in
/// time linear in its length.
pub fn check_text(text: &str, file: &str) -> Result<(), ModelError> {
    check_size(text.len(), file)?;
    scan(text, file).map(|_| ())
}

pub(crate) fn check_size(bytes: usize, file: &str) -> Result<(), ModelError> {
    if bytes > MAX_FILE_BYTES {
        return Err(too(
            ErrorKind::TooLarge,
            file,
            None,
            format!(
                "the file has {bytes} bytes, more than the {} MiB a model file may have",
                MAX_FILE_BYTES >> 20
            ),
            "a model file is a few kilobytes of YAML; check that this is the right file",
        ));
    }
    Ok(())
}

/// One pass over the text: flow depth and block depth outside quotes and comments,
/// and the quoted scalars that do not close on their own line.
fn scan(text: &str, file: &str) -> Result<Scan, ModelError> {
    let deep = |line: usize, column: usize, what: &str| {
        too(
            ErrorKind::TooDeep,
            file,
            Some(line),
            format!("{what} nested deeper than {MAX_NESTING} levels (at column {column})"),
            "a model file nests a few levels: close the brackets or indent less",
        )
    };
    let mut open_quotes = vec![];
    // (quote char, the quote as opened)
    let mut quote: Option<(u8, Quote)> = None;
    let mut flow = 0usize;
    let mut block: Vec<usize> = vec![];
    for (i, raw) in text.split('\n').enumerate() {
        let line = i + 1;
        let b = raw.as_bytes();
        let mut k = 0;
        if quote.is_none() && flow == 0 {
            // Block levels: the indentation, then one level per `- ` item indicator.
            let mut cols = vec![];
            let mut c = b.iter().take_while(|&&c| c == b' ').count();
            while c < b.len() && b[c] == b'-' && (c + 1 == b.len() || b[c + 1] == b' ') {
                cols.push(c);
                c += 1;
                c += b[c..].iter().take_while(|&&c| c == b' ').count();
            }
            let blank = c >= b.len() || b[c] == b'#' || b[c] == b'\r';
            if !blank || !cols.is_empty() {
                if !blank {
                    cols.push(c);
                }
                while block.last().is_some_and(|&top| top >= cols[0]) {
                    block.pop();
                }
                block.extend(&cols);
                if block.len() > MAX_NESTING {
                    return Err(deep(line, c + 1, "block collections"));
                }
            }
        }
        // The last character that was not a space on this line, outside quotes.
        let mut prev: Option<u8> = None;
        while k < b.len() {
            let c = b[k];
            if let Some((q, ref mut open)) = quote {
                if q == b'"' && c == b'\\' {
                    k += 2;
                    continue;
                }
                if c == q {
                    if q == b'\'' && b.get(k + 1) == Some(&b'\'') {
                        k += 2;
                        continue;
                    }
                    if open.line != line {
                        open.close = Some(line);
                        open_quotes.push(*open);
                    }
                    quote = None;
                    prev = Some(c);
                }
                k += 1;
                continue;
            }
            match c {
                b'#' if k == 0 || b[k - 1] == b' ' || b[k - 1] == b'\t' => break,
                b'"' | b'\''
                    if matches!(
                        prev,
                        None | Some(b':' | b'-' | b'[' | b'{' | b',' | b'?' | b'!' | b'&')
                    ) =>
                {
                    quote = Some((
                        c,
                        Quote {
                            line,
                            column: k + 1,
                            close: None,
                        },
                    ));
                }
                b'[' | b'{' => {
                    flow += 1;
                    if flow > MAX_NESTING {
                        return Err(deep(line, k + 1, "brackets are"));
                    }
                }
                b']' | b'}' => flow = flow.saturating_sub(1),
                _ => {}
            }
            if c != b' ' && c != b'\t' && c != b'\r' {
                prev = Some(c);
            }
            k += 1;
        }
    }
    if let Some((_, open)) = quote {
        open_quotes.push(open);
    }
    Ok(Scan { open_quotes })
}

/// A clearer form of a parser error `e` (already located at `e.line`) for `text`.
pub(crate) fn refine_syntax_error(text: &str, mut e: ModelError) -> ModelError {
    // "invalid type: string \"1e309\", expected f64": a number beyond a double's range.
    if let Some(start) = e.message.find("invalid type: string \"") {
        let rest = &e.message[start + "invalid type: string \"".len()..];
        if let Some(end) = rest.find("\", expected f64") {
            let number = &rest[..end];
            if number.parse::<f64>().is_ok_and(|v| v.is_infinite()) {
                let path = e.message[..start].trim_end().trim_end_matches(':');
                let at = e.message[start..]
                    .find(" at line ")
                    .map_or("", |p| &e.message[start + p..]);
                e.kind = ErrorKind::OutOfRange;
                e.item = path.to_string();
                e.message = format!(
                    "the number {number} is out of the range of a double (|x| <= 1.8e308){at}"
                );
                e.hint = "write a number of physical size".into();
                return e;
            }
        }
    }
    // A quoted string that did not close on its line, before the point of failure.
    let Ok(scan) = scan(text, &e.file) else {
        return e;
    };
    let failed = e.line.unwrap_or(usize::MAX);
    if let Some(q) = scan
        .open_quotes
        .iter()
        .rev()
        .find(|q| q.line <= failed && q.close.is_none_or(|c| failed <= c + 2))
    {
        let closes = match q.close {
            Some(c) => format!("runs on to line {c}"),
            None => "never closes".into(),
        };
        e.message = format!(
            "the quoted string that opens here (column {}) is not closed on its line: it {closes}, \
             where the parser then failed ({})",
            q.column, e.message
        );
        e.line = Some(q.line);
        e.hint = "close the quote on the line where it opens".into();
    }
    e
}
