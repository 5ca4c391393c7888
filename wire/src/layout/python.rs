//! The layout table as a Python module: the data the Python package's
//! ctypes mirrors are built from (`python/pliant/wire.py` makes one
//! `ctypes.Structure` per entry). `pliant wire python` prints it; the
//! repository holds the output at [`PATH`], and a test of this crate fails
//! while the two differ.

use std::fmt::Write as _;

use super::{all, constants};

/// Where the repository keeps the module, from the workspace root.
pub const PATH: &str = "python/pliant/_layout.py";

/// A Python string literal of `s` (a JSON string is one: the same escapes,
/// and Python reads its source as UTF-8).
fn quoted(s: &str) -> String {
    serde_json::to_string(s).expect("a string serialises")
}

/// The module's text.
pub fn module() -> String {
    let mut out = String::new();
    out.push_str(&format!(
        r#""""The wire samples' layout table, generated from the Rust crate ``wire``
(``wire::layout``, where each sample is declared once) by
``pliant wire python``: do not edit. Regenerate it with
``pliant wire python > {PATH}``;
``cargo test -p wire`` fails while it differs from the Rust types.

``SAMPLES``: one ``(rust_name, type_name, doc, fields)`` per sample, in the
order of ``wire::layout::all``; each field is ``(name, offset, scalar,
array_len, unit, doc)``: offset in bytes, scalar ``u8``/``u32``/``u64``/
``f64``, array_len ``None`` for a scalar, unit SI (``""``: no quantity,
``"1"``: dimensionless). ``CONSTANTS``: ``wire::layout::constants``.
"""

"#
    ));
    out.push_str("SAMPLES = [\n");
    for t in all() {
        let _ = writeln!(out, "    (");
        let _ = writeln!(out, "        {},", quoted(t.rust_name));
        let _ = writeln!(out, "        {},", quoted(t.type_name));
        let _ = writeln!(out, "        {},", quoted(&super::plain(t.doc)));
        let _ = writeln!(out, "        [");
        for f in t.fields {
            let len = f.array_len.map_or("None".to_string(), |n| n.to_string());
            let _ = writeln!(
                out,
                "            ({}, {}, {}, {len}, {}, {}),",
                quoted(f.name),
                f.offset,
                quoted(f.scalar.name()),
                quoted(f.unit),
                quoted(&f.text()),
            );
        }
        let _ = writeln!(out, "        ],");
        let _ = writeln!(out, "    ),");
    }
    out.push_str("]\n\nCONSTANTS = {\n");
    for (k, v) in constants() {
        let _ = writeln!(out, "    {}: {v},", quoted(k));
    }
    out.push_str("}\n");
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_committed_python_module_is_the_generated_one() {
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../python/pliant/_layout.py");
        let committed = std::fs::read_to_string(file).unwrap_or_default();
        let generated = super::module();
        if committed != generated {
            let line = committed
                .lines()
                .zip(generated.lines())
                .position(|(a, b)| a != b)
                .map_or(
                    committed.lines().count().min(generated.lines().count()),
                    |i| i,
                );
            panic!(
                "{file} is stale (first difference at line {}): regenerate it with \
                 `cargo run --release -p tools --bin pliant -- wire python > {}`",
                line + 1,
                super::PATH
            );
        }
    }

    #[test]
    fn every_field_is_a_tuple_line_with_its_unit() {
        let m = super::module();
        assert!(
            m.contains(r#"("q_s", 112, "f64", 16, "rad", "q_s: joint position"#),
            "{m}"
        );
        assert!(m.contains(r#"("seq", 0, "u64", None, "", "#));
        assert!(m.contains(r#""MAX_JOINTS": 16,"#));
    }
}
