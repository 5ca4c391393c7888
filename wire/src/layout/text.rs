//! Doc comments as plain text, for the places a reader sees no rustdoc
//! (a recording's JSON Schema in Foxglove, Python's `help`).

/// A doc comment (as the table holds it: rustdoc markup, one source line a
/// line) as plain text: lines of a paragraph joined by a space, paragraphs
/// by a blank line, intra-doc links reduced to their text, code spans and
/// bold unmarked.
///
/// ```
/// let doc = " [`Sensors::seq`](super::Sensors::seq) of the sample,\n **w, x, y, z**.\n\n More.\n";
/// assert_eq!(wire::layout::plain(doc), "Sensors::seq of the sample, w, x, y, z.\n\nMore.");
/// ```
pub fn plain(doc: &str) -> String {
    let mut paragraphs: Vec<String> = Vec::new();
    let mut current = String::new();
    for line in doc.lines().map(str::trim) {
        if line.is_empty() {
            if !current.is_empty() {
                paragraphs.push(std::mem::take(&mut current));
            }
            continue;
        }
        if !current.is_empty() {
            current.push(' ');
        }
        current.push_str(line);
    }
    if !current.is_empty() {
        paragraphs.push(current);
    }
    paragraphs
        .iter()
        .map(|p| unmark(p))
        .collect::<Vec<_>>()
        .join("\n\n")
}

/// Drops the markup of one paragraph: `` [`x`](target) `` and `` [`x`] ``
/// become `x`, then every backtick and `**` goes.
fn unmark(p: &str) -> String {
    let mut out = String::with_capacity(p.len());
    let mut rest = p;
    while let Some(start) = rest.find("[`") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        let Some(end) = after.find("`]") else {
            out.push_str(&rest[start..]);
            rest = "";
            break;
        };
        out.push_str(&after[..end]);
        rest = &after[end + 2..];
        if rest.starts_with('(')
            && let Some(close) = rest.find(')')
        {
            rest = &rest[close + 1..];
        }
    }
    out.push_str(rest);
    out.replace("**", "").replace('`', "")
}

#[cfg(test)]
mod tests {
    use super::plain;

    #[test]
    fn links_code_and_paragraphs() {
        assert_eq!(
            plain(" Active joint count, 1..=[`MAX_JOINTS`](super::MAX_JOINTS).\n"),
            "Active joint count, 1..=MAX_JOINTS."
        );
        assert_eq!(
            plain(" [`Readings::FAULT`], `x` [0, 1]\n continued\n"),
            "Readings::FAULT, x [0, 1] continued"
        );
        assert_eq!(plain(" a [`b\n"), "a [b");
        assert_eq!(plain(""), "");
        assert_eq!(plain(" one\n\n\n two\n"), "one\n\ntwo");
    }
}
