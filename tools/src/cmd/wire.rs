//! `pliant wire layout [--json]`: the byte layout of every wire sample
//! (`wire::layout`), for clients in other languages to check their mirrors
//! against (the Python package's tests do); `pliant wire python`: the same
//! table with every field's unit and doc, as the Python module the
//! package's ctypes mirrors are built from (`python/pliant/_layout.py`).

use std::process::ExitCode;

use clap::Subcommand;

/// `pliant wire`.
#[derive(Debug, Subcommand)]
pub enum WireCommand {
    /// Every sample type's iceoryx2 type name, size, alignment and field
    /// offsets (bytes), and the contract's constants.
    Layout {
        /// One JSON object (schema `pliant-wire-layout/v1`) instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// The layout table (names, offsets, types, array lengths, units,
    /// docs) as the Python module `python/pliant/_layout.py`.
    Python,
}

/// The layout as JSON: `{"schema", "constants": {NAME: value},
/// "types": [{"rust_name", "type_name", "size", "align", "fields":
/// [{"name", "offset", "size", "kind"}]}]}`.
pub fn layout_json() -> serde_json::Value {
    let types: Vec<_> = wire::layout::all()
        .iter()
        .map(|t| {
            let fields: Vec<_> = t
                .fields
                .iter()
                .map(|f| {
                    serde_json::json!({
                        "name": f.name, "offset": f.offset, "size": f.size, "kind": f.kind(),
                    })
                })
                .collect();
            serde_json::json!({
                "rust_name": t.rust_name,
                "type_name": t.type_name,
                "size": t.size,
                "align": t.align,
                "fields": fields,
            })
        })
        .collect();
    let constants: serde_json::Map<_, _> = wire::layout::constants()
        .into_iter()
        .map(|(k, v)| (k.to_string(), serde_json::Value::from(v)))
        .collect();
    serde_json::json!({
        "schema": "pliant-wire-layout/v1",
        "constants": constants,
        "types": types,
    })
}

/// Run `pliant wire`.
pub fn run(c: WireCommand) -> ExitCode {
    match c {
        WireCommand::Layout { json: true } => {
            println!("{:#}", layout_json());
        }
        WireCommand::Layout { json: false } => {
            for t in wire::layout::all() {
                println!(
                    "{} ({}): size {} B, align {} B",
                    t.type_name, t.rust_name, t.size, t.align
                );
                for f in t.fields {
                    let line = format!(
                        "  {:>5}  {:<26} {:<8} {}",
                        f.offset,
                        f.name,
                        f.kind(),
                        f.unit
                    );
                    println!("{}", line.trim_end());
                }
            }
            for (k, v) in wire::layout::constants() {
                println!("{k} = {v}");
            }
        }
        WireCommand::Python => print!("{}", wire::layout::python::module()),
    }
    ExitCode::SUCCESS
}

#[cfg(test)]
mod tests {
    #[test]
    fn json_lists_every_type_with_its_fields() {
        let v = super::layout_json();
        let types = v["types"].as_array().unwrap();
        assert_eq!(types.len(), wire::layout::all().len());
        let status = types
            .iter()
            .find(|t| t["type_name"] == "pliant/Status/v1")
            .unwrap();
        assert_eq!(status["size"], core::mem::size_of::<wire::Status>());
        assert_eq!(status["fields"][0]["name"], "seq");
        assert_eq!(v["constants"]["MAX_JOINTS"], wire::MAX_JOINTS);
        let field = &status["fields"][14];
        assert_eq!(field["name"], "q_n");
        assert_eq!(field["kind"], "f64[16]");
        assert_eq!(field["size"], 128);
        let keys: Vec<_> = field.as_object().unwrap().keys().cloned().collect();
        assert_eq!(keys.len(), 4, "name, offset, size, kind: {keys:?}");
    }
}
