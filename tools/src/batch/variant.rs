//! `--variant NAME:KEY=VALUE[,KEY=VALUE...]` and `--seeds N` / `--seed LIST`
//! of `pliant sim batch`, parsed into configuration overrides.
//!
//! `KEY` is what `pliant set gains` takes (a dotted key of `[controller]`,
//! with or without `controller.`, the eight gain matrices by name alone:
//! `kp` is `gains.kp`), or a dotted key of `[plant]` / `[hal]` written with
//! its table (`plant.switches.frictionless`, `hal.current_limit`). `VALUE`
//! is a TOML value in the key's unit; commas inside `[...]` or quotes
//! belong to the value (`kd=[2,2,2,2,1,1,1],kp=30` is two assignments). The
//! values are checked later, whole, by the system file loader
//! ([`system::config::load_str_over`]): this module checks only the syntax.

use anyhow::{Result, bail};

use crate::live::GAIN_NAMES;

/// Longest variant name, characters (it names files and namespaces).
pub const NAME_MAX_LEN: usize = 32;

/// One configuration variant of a batch.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Its name: 1..=[`NAME_MAX_LEN`] of `A-Z a-z 0-9 _ -`.
    pub name: String,
    /// The `KEY=VALUE` assignments as given.
    pub assignments: Vec<String>,
    /// The overrides as a system file's tables (`controller`, `plant`, `hal`).
    pub overrides: toml::Table,
}

/// Parses one `--variant` argument. Errors name the flag, the argument and
/// what is accepted.
pub fn parse_variant(arg: &str) -> Result<Variant> {
    let (name, rest) = match arg.split_once(':') {
        Some((n, r)) => (n, r),
        None => (arg, ""),
    };
    let name_ok = !name.is_empty()
        && name.len() <= NAME_MAX_LEN
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if !name_ok {
        bail!(
            "--variant {arg:?}: the name {name:?} is not accepted: accepted 1..={NAME_MAX_LEN} letters, digits, '_' or '-' before the ':' (it names the run's files)"
        );
    }
    let assignments: Vec<String> = if rest.trim().is_empty() {
        Vec::new()
    } else {
        split_top_level(rest)
            .map_err(|m| anyhow::anyhow!("--variant {arg:?}: {m}"))?
            .into_iter()
            .map(|s| s.trim().to_string())
            .collect()
    };
    let mut overrides = toml::Table::new();
    for pair in &assignments {
        assign(&mut overrides, pair).map_err(|m| anyhow::anyhow!("--variant {arg:?}: {m}"))?;
    }
    Ok(Variant {
        name: name.to_string(),
        assignments,
        overrides,
    })
}

/// Checks a batch's variants together: names unique. No `--variant` at all
/// is one variant, `default`, the configuration unchanged.
pub fn check_variants(mut variants: Vec<Variant>) -> Result<Vec<Variant>> {
    if variants.is_empty() {
        variants.push(parse_variant("default")?);
    }
    for (i, v) in variants.iter().enumerate() {
        if variants[..i].iter().any(|w| w.name == v.name) {
            bail!(
                "--variant {}: the name {:?} is given twice: accepted one --variant per name",
                v.name,
                v.name
            );
        }
    }
    Ok(variants)
}

/// The plant seeds of a batch: `--seeds N` (seeds 0..N-1) or `--seed
/// LIST` (comma-separated, each once); neither: seed 0.
pub fn seeds(count: Option<u64>, list: Option<&str>) -> Result<Vec<u64>> {
    // A TOML integer is an i64: the largest seed a configuration holds.
    let max = i64::MAX as u64;
    match (count, list) {
        (Some(_), Some(_)) => bail!("--seeds and --seed: accepted one of them"),
        (Some(0), None) => bail!("--seeds 0: accepted 1..=100000 runs per variant"),
        (Some(n), None) if n > 100_000 => {
            bail!("--seeds {n}: accepted 1..=100000 runs per variant")
        }
        (Some(n), None) => Ok((0..n).collect()),
        (None, Some(list)) => {
            let mut out = Vec::new();
            for part in list.split(',') {
                let part = part.trim();
                let seed: u64 = part.parse().map_err(|_| {
                    anyhow::anyhow!(
                        "--seed {list}: {part:?} is not a seed: accepted comma-separated integers 0..={max}"
                    )
                })?;
                if seed > max {
                    bail!("--seed {list}: {seed}: accepted integers 0..={max}");
                }
                if out.contains(&seed) {
                    bail!("--seed {list}: seed {seed} is given twice: accepted each seed once");
                }
                out.push(seed);
            }
            Ok(out)
        }
        (None, None) => Ok(vec![0]),
    }
}

/// Splits `s` at the commas outside brackets, braces and quotes.
pub fn split_top_level(s: &str) -> std::result::Result<Vec<&str>, String> {
    let mut out = Vec::new();
    let mut depth: i32 = 0;
    let mut quote: Option<char> = None;
    let mut start = 0;
    for (i, c) in s.char_indices() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => {
                depth -= 1;
                if depth < 0 {
                    return Err(format!("an unmatched '{c}' at character {i}"));
                }
            }
            (None, ',') if depth == 0 => {
                out.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    if quote.is_some() || depth != 0 {
        return Err(
            "an unclosed quote or bracket: accepted KEY=VALUE with VALUE a TOML value".into(),
        );
    }
    out.push(&s[start..]);
    Ok(out)
}

/// Adds `KEY=VALUE` to the system tables in `root`.
fn assign(root: &mut toml::Table, pair: &str) -> std::result::Result<(), String> {
    let Some((key, value)) = pair.split_once('=') else {
        return Err(format!(
            "{pair:?}: accepted KEY=VALUE, e.g. kp=30, null_space.stiffness=5 or plant.switches.frictionless=true"
        ));
    };
    let key = key.trim();
    let mut path: Vec<&str> = key.split('.').collect();
    let table = match path[0] {
        "plant" | "hal" | "controller" if path.len() > 1 => path.remove(0),
        _ => "controller",
    };
    if table == "controller" && path.len() == 1 && GAIN_NAMES.contains(&path[0]) {
        path.insert(0, "gains");
    }
    if path.iter().any(|p| p.is_empty()) {
        return Err(format!(
            "{pair:?}: the key {key:?} has an empty part: accepted a dotted key, e.g. gains.kp or plant.seed"
        ));
    }
    if table == "plant" && path == ["seed"] {
        return Err(format!(
            "{pair:?}: plant.seed is what --seeds / --seed set: accepted any other key"
        ));
    }
    let parsed: toml::Table = toml::from_str(&format!("v = {}", value.trim())).map_err(|_| {
        format!(
            "{pair:?}: {:?} is not a TOML value: accepted a number, a [list], a [[matrix]], true/false or a \"string\"",
            value.trim()
        )
    })?;
    let value = parsed.get("v").cloned().expect("parsed 'v = ...'");
    let mut t = root;
    for part in std::iter::once(table).chain(path[..path.len() - 1].iter().copied()) {
        let entry = t
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let toml::Value::Table(sub) = entry else {
            return Err(format!(
                "{pair:?}: {part} is given a value and a key below it"
            ));
        };
        t = sub;
    }
    let last = path[path.len() - 1];
    if t.contains_key(last) {
        return Err(format!(
            "{pair:?}: {table}.{} is given twice",
            path.join(".")
        ));
    }
    t.insert(last.to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at<'a>(t: &'a toml::Table, path: &[&str]) -> &'a toml::Value {
        let mut v = t.get(path[0]).unwrap_or_else(|| panic!("{path:?} in {t}"));
        for p in &path[1..] {
            v = v.get(p).unwrap_or_else(|| panic!("{path:?} in {t}"));
        }
        v
    }

    #[test]
    fn keys_go_to_their_tables_and_gain_names_stand_alone() {
        let v = parse_variant(
            "stiff:kp=40,controller.gains.kd=[2,2,2,2,1,1,1],null_space.stiffness=5,plant.switches.frictionless=true,hal.current_limit=[9,9,9,9,9,9,9]",
        )
        .unwrap();
        assert_eq!(v.name, "stiff");
        assert_eq!(v.assignments.len(), 5);
        let o = &v.overrides;
        assert_eq!(at(o, &["controller", "gains", "kp"]).as_integer(), Some(40));
        assert_eq!(
            at(o, &["controller", "gains", "kd"])
                .as_array()
                .unwrap()
                .len(),
            7
        );
        assert_eq!(
            at(o, &["controller", "null_space", "stiffness"]).as_integer(),
            Some(5)
        );
        assert_eq!(
            at(o, &["plant", "switches", "frictionless"]).as_bool(),
            Some(true)
        );
        assert!(at(o, &["hal", "current_limit"]).is_array());
    }

    #[test]
    fn commas_inside_values_belong_to_them() {
        assert_eq!(
            split_top_level("a=[1,2],b=\"x,y\",c=[[1,0],[0,1]]").unwrap(),
            vec!["a=[1,2]", "b=\"x,y\"", "c=[[1,0],[0,1]]"]
        );
        assert!(split_top_level("a=[1,2").is_err());
        assert!(split_top_level("a=1]").is_err());
        let v = parse_variant("law:law=\"joint-impedance\"").unwrap();
        assert_eq!(
            at(&v.overrides, &["controller", "law"]).as_str(),
            Some("joint-impedance")
        );
    }

    #[test]
    fn a_name_alone_is_the_configuration_unchanged() {
        for arg in ["base", "base:"] {
            let v = parse_variant(arg).unwrap();
            assert_eq!(v.name, "base");
            assert!(v.overrides.is_empty() && v.assignments.is_empty());
        }
        assert_eq!(check_variants(Vec::new()).unwrap()[0].name, "default");
    }

    #[test]
    fn bad_variants_name_the_flag_and_what_is_accepted() {
        let e = |arg: &str| parse_variant(arg).unwrap_err().to_string();
        for (arg, says) in [
            (":kp=1", "the name \"\""),
            ("a b:kp=1", "letters, digits"),
            ("x:kp", "accepted KEY=VALUE"),
            ("x:kp=", "not a TOML value"),
            ("x:kp=30,kp=40", "given twice"),
            ("x:gains..kp=1", "empty part"),
            ("x:plant.seed=3", "--seeds / --seed"),
            ("x:kp=[1,2", "unclosed"),
        ] {
            let m = e(arg);
            assert!(m.contains("--variant") && m.contains(says), "{arg}: {m}");
        }
        let long = format!("{}:kp=1", "a".repeat(NAME_MAX_LEN + 1));
        assert!(e(&long).contains("1..=32"));
        let twice = vec![
            parse_variant("a:kp=1").unwrap(),
            parse_variant("a:kp=2").unwrap(),
        ];
        let m = check_variants(twice).unwrap_err().to_string();
        assert!(m.contains("given twice"), "{m}");
    }

    #[test]
    fn seeds_count_or_list() {
        assert_eq!(seeds(None, None).unwrap(), vec![0]);
        assert_eq!(seeds(Some(3), None).unwrap(), vec![0, 1, 2]);
        assert_eq!(seeds(None, Some("7, 3")).unwrap(), vec![7, 3]);
        for (n, l, says) in [
            (Some(0), None, "--seeds 0"),
            (Some(1), Some("1"), "one of them"),
            (None, Some("1,x"), "\"x\" is not a seed"),
            (None, Some("1,1"), "given twice"),
            (None, Some("-1"), "not a seed"),
            (None, Some("18446744073709551615"), "0..="),
        ] {
            let m = seeds(n, l).unwrap_err().to_string();
            assert!(m.contains(says), "{n:?} {l:?}: {m}");
        }
    }
}
