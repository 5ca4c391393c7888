//! README.md as test input: its fenced code blocks by language, the commands
//! of a shell block split into words the way `sh` splits them, and the
//! workspace paths its text names. `tests/tests/readme.rs` runs them.
//!
//! The shell subset is deliberately small: words, single and double quotes,
//! backslash escapes, `\` line continuations, `#` comments, `&&` and a
//! trailing `&`. Anything else (pipes, redirections, `$`, globs, `;`) is an
//! error naming the README line, so a README command the test cannot run
//! exactly as written fails the test instead of being skipped.

use std::path::{Path, PathBuf};

/// Languages whose blocks are commands to run.
pub const COMMAND_LANGS: [&str; 3] = ["sh", "bash", "shell"];

/// The workspace root (the parent of the `tests` crate).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// The text of README.md.
pub fn text() -> String {
    let p = workspace_root().join("README.md");
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()))
}

/// One fenced code block.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Block {
    /// The info string's first word (`sh`, `toml`, ...); empty when unlabelled.
    pub lang: String,
    /// 1-based README line of the opening fence.
    pub line: usize,
    /// The lines between the fences, each with its 1-based README line.
    pub lines: Vec<(usize, String)>,
}

impl Block {
    /// The block's content as one string (lines joined by `\n`).
    pub fn body(&self) -> String {
        self.lines
            .iter()
            .map(|(_, l)| l.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// Every fenced block of `markdown`, in order. Panics on an unclosed fence.
pub fn parse_blocks(markdown: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut open: Option<Block> = None;
    for (i, raw) in markdown.lines().enumerate() {
        let n = i + 1;
        let fence = raw.trim_start().starts_with("```");
        match (&mut open, fence) {
            (None, true) => {
                let info = raw.trim_start().trim_start_matches('`').trim();
                open = Some(Block {
                    lang: info.split_whitespace().next().unwrap_or("").to_string(),
                    line: n,
                    lines: Vec::new(),
                });
            }
            (Some(_), true) => out.push(open.take().expect("open block")),
            (Some(b), false) => b.lines.push((n, raw.to_string())),
            (None, false) => {}
        }
    }
    if let Some(b) = open {
        panic!("README line {}: fenced block never closed", b.line);
    }
    out
}

/// README.md's fenced blocks in language `lang` (`"sh"`, `"toml"`, `""` for
/// unlabelled ones).
pub fn blocks(lang: &str) -> Vec<Block> {
    parse_blocks(&text())
        .into_iter()
        .filter(|b| b.lang == lang)
        .collect()
}

/// README.md's fenced blocks of every language.
pub fn all_blocks() -> Vec<Block> {
    parse_blocks(&text())
}

/// The files the README asks its reader to write: every block whose
/// preceding paragraph says "Save this as `NAME`", as (NAME, content). The
/// commands after it use the file by that name, so the test writes it into
/// each block's working directory first, exactly as the reader would.
pub fn saved_files(markdown: &str) -> Vec<(String, String)> {
    const CUE: &str = "Save this as `";
    let lines: Vec<&str> = markdown.lines().collect();
    let mut out = Vec::new();
    for b in parse_blocks(markdown) {
        // The paragraph right above the fence (1-based `line`).
        let mut para = Vec::new();
        let above = lines[..b.line - 1].iter().rev();
        for l in above.skip_while(|l| l.trim().is_empty()) {
            if l.trim().is_empty() {
                break;
            }
            para.push(*l);
        }
        para.reverse();
        let para = para.join(" ");
        if let Some(at) = para.find(CUE) {
            let rest = &para[at + CUE.len()..];
            if let Some(end) = rest.find('`') {
                out.push((rest[..end].to_string(), b.body() + "\n"));
            }
        }
    }
    out
}

/// One command line of a shell block (continuations joined).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Command {
    /// 1-based README line where it starts.
    pub line: usize,
    /// The source text, continuations joined, comment included.
    pub source: String,
    /// Its `#` comment, if any (without the `#`), trimmed.
    pub comment: Option<String>,
    /// The simple commands of an `a && b` list, each as its words.
    pub list: Vec<Vec<String>>,
    /// Ends in `&` (runs in the background).
    pub background: bool,
}

/// The commands of a shell block; `Err` names the README line of any syntax
/// outside the supported subset (see the module docs).
pub fn commands(block: &Block) -> Result<Vec<Command>, String> {
    let mut out = Vec::new();
    let mut pending: Option<(usize, String)> = None;
    for (n, raw) in &block.lines {
        let (start, mut joined) = match pending.take() {
            Some((s, acc)) => (s, acc + raw.trim_start()),
            None => (*n, raw.clone()),
        };
        if joined.trim().is_empty() {
            continue;
        }
        // A trailing backslash outside a comment continues the line.
        if joined.ends_with('\\') && !joined.contains('#') {
            joined.pop();
            pending = Some((start, joined));
            continue;
        }
        out.push(split(start, &joined)?);
    }
    if let Some((s, _)) = pending {
        return Err(format!(
            "README line {s}: the block ends inside a `\\` continuation"
        ));
    }
    Ok(out)
}

/// Split one command line into an `&&` list of word vectors.
fn split(line: usize, src: &str) -> Result<Command, String> {
    let err = |what: &str| {
        Err(format!(
            "README line {line}: {what} in `{src}` (the README test runs only words, quotes, `&&` and a trailing `&`)"
        ))
    };
    let mut list: Vec<Vec<String>> = vec![Vec::new()];
    let mut word: Option<String> = None;
    let mut background = false;
    let mut comment = None;
    let mut chars = src.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        if background && !c.is_whitespace() && c != '#' {
            return err("text after `&`");
        }
        match c {
            ' ' | '\t' => {
                if let Some(w) = word.take() {
                    list.last_mut().expect("list").push(w);
                }
            }
            '#' if word.is_none() => {
                comment = Some(src[i + 1..].trim().to_string());
                break;
            }
            '\'' => {
                let w = word.get_or_insert_with(String::new);
                loop {
                    match chars.next() {
                        Some((_, '\'')) => break,
                        Some((_, ch)) => w.push(ch),
                        None => return err("an unclosed single quote"),
                    }
                }
            }
            '"' => {
                let w = word.get_or_insert_with(String::new);
                loop {
                    match chars.next() {
                        Some((_, '"')) => break,
                        Some((_, '\\')) => match chars.next() {
                            Some((_, ch @ ('"' | '\\' | '$' | '`'))) => w.push(ch),
                            Some((_, ch)) => {
                                w.push('\\');
                                w.push(ch);
                            }
                            None => return err("an unclosed double quote"),
                        },
                        Some((_, '$' | '`')) => return err("a substitution"),
                        Some((_, ch)) => w.push(ch),
                        None => return err("an unclosed double quote"),
                    }
                }
            }
            '\\' => match chars.next() {
                Some((_, ch)) => word.get_or_insert_with(String::new).push(ch),
                None => return err("a lone backslash"),
            },
            '&' => {
                if let Some(w) = word.take() {
                    list.last_mut().expect("list").push(w);
                }
                if chars.peek().map(|&(_, ch)| ch) == Some('&') {
                    chars.next();
                    if list.last().expect("list").is_empty() {
                        return err("`&&` without a command before it");
                    }
                    list.push(Vec::new());
                } else {
                    background = true;
                }
            }
            '|' | ';' | '<' | '>' | '(' | ')' | '$' | '`' | '*' | '?' | '[' | ']' | '{' | '}'
            | '~' => return err(&format!("`{c}`")),
            _ => word.get_or_insert_with(String::new).push(c),
        }
    }
    if let Some(w) = word.take() {
        list.last_mut().expect("list").push(w);
    }
    if list.iter().any(|c| c.is_empty()) {
        return err("an empty command");
    }
    Ok(Command {
        line,
        source: src.trim().to_string(),
        comment,
        list,
        background,
    })
}

/// Relative paths into the workspace that `markdown` names: every
/// whitespace- or backtick-separated word whose first component is a
/// top-level entry of the workspace listed in `roots` (so service names
/// such as `pliant/<robot>/hal/sensors` are not taken for paths), with
/// surrounding punctuation removed. Each comes with its 1-based line.
pub fn named_paths(markdown: &str, roots: &[&str]) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (i, l) in markdown.lines().enumerate() {
        for w in l.split(|c: char| c.is_whitespace() || c == '`') {
            let w = w
                .trim_start_matches(|c: char| "([\"'*".contains(c))
                .trim_end_matches(|c: char| ")],;:.\"'*".contains(c));
            let Some((first, rest)) = w.split_once('/') else {
                continue;
            };
            if !rest.is_empty() && roots.contains(&first) {
                out.push((i + 1, w.to_string()));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn saved_files_are_the_blocks_the_text_says_to_save() {
        let md = "Intro.\n\nSave this as `a.toml` (then run it):\n\n```toml\nx = 1\n```\n\nOther:\n\n```toml\ny = 2\n```\n";
        assert_eq!(
            super::saved_files(md),
            vec![("a.toml".to_string(), "x = 1\n".to_string())]
        );
    }

    use super::*;

    fn block(body: &str) -> Block {
        let md = format!("x\n```sh\n{body}\n```\n");
        parse_blocks(&md).remove(0)
    }

    #[test]
    fn blocks_by_language_with_their_lines() {
        let md = "a\n```sh\nls -l\n```\n\n```toml\nk = 1\n```\n```\nplain\n```\n";
        let b = parse_blocks(md);
        assert_eq!(b.len(), 3);
        assert_eq!((b[0].lang.as_str(), b[0].line), ("sh", 2));
        assert_eq!(b[0].lines, vec![(3, "ls -l".to_string())]);
        assert_eq!(
            (b[1].lang.as_str(), b[1].body().as_str()),
            ("toml", "k = 1")
        );
        assert_eq!(b[2].lang, "");
    }

    #[test]
    #[should_panic(expected = "never closed")]
    fn an_unclosed_fence_is_an_error() {
        parse_blocks("```sh\nls\n");
    }

    #[test]
    fn words_lists_background_comments_and_continuations() {
        let c = commands(&block(
            "a --x 'q r' \"s\\\"t\" # note\n\nb && c \\\n   --y 1 &   # bg\nd\\ e",
        ))
        .unwrap();
        assert_eq!(c.len(), 3);
        assert_eq!(c[0].list, vec![vec!["a", "--x", "q r", "s\"t"]]);
        assert_eq!(c[0].comment.as_deref(), Some("note"));
        assert!(!c[0].background);
        assert_eq!(c[1].line, 5);
        assert_eq!(c[1].list, vec![vec!["b"], vec!["c", "--y", "1"]]);
        assert!(c[1].background);
        assert_eq!(c[1].comment.as_deref(), Some("bg"));
        assert_eq!(c[2].list, vec![vec!["d e"]]);
    }

    #[test]
    fn unsupported_shell_syntax_is_refused_with_its_line() {
        for bad in [
            "a | b", "a > f", "a $X", "a & b", "a *", "&& a", "a 'x", "a \\",
        ] {
            let e = commands(&block(bad)).unwrap_err();
            assert!(e.contains("README line"), "{bad}: {e}");
        }
    }

    #[test]
    fn paths_are_taken_only_under_the_given_roots() {
        let md = "see `controller/config/gen3.toml` and (sim-plant/src/gen3.toml),\n\
                  `pliant/<robot>/hal/sensors` is a service; target/release/pliant.\n\
                  what `.ci/run` runs";
        let p = named_paths(md, &["controller", "sim-plant", "target", ".ci"]);
        assert_eq!(
            p,
            vec![
                (1, "controller/config/gen3.toml".to_string()),
                (1, "sim-plant/src/gen3.toml".to_string()),
                (2, "target/release/pliant".to_string()),
                (3, ".ci/run".to_string()),
            ]
        );
    }
}
