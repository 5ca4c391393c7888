//! Property-based bad-input campaign of the system configuration loader
//! (seeded, bounded): random values and random TOML trees (NaN, ±inf, huge,
//! negative, wrong types, unknown keys and tables) put at random key paths
//! of files that are otherwise valid. Never a panic; every refusal names
//! the file and a key path that its message repeats; an unknown key or a
//! non-finite number is always refused, naming exactly that key; a refusal
//! leaves an earlier result as it was (the loader is a pure function).

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::cell::Cell;
use system::config::{SystemConfig, defaults, load_str_for};

/// Cases per property: a few seconds in the test profile.
const CASES: u32 = 1000;

#[derive(Debug, Clone)]
enum Seg {
    Key(String),
    Index(usize),
}

/// Every key path of the defaults (tables, entries and leaves).
fn paths(v: &toml::Value, prefix: &mut Vec<Seg>, out: &mut Vec<Vec<Seg>>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                prefix.push(Seg::Key(k.clone()));
                out.push(prefix.clone());
                paths(v, prefix, out);
                prefix.pop();
            }
        }
        toml::Value::Array(a) if a.iter().all(toml::Value::is_table) => {
            for (i, e) in a.iter().enumerate() {
                prefix.push(Seg::Index(i));
                paths(e, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

fn path_string(p: &[Seg]) -> String {
    let mut s = String::new();
    for seg in p {
        match seg {
            Seg::Key(k) if s.is_empty() => s.push_str(k),
            Seg::Key(k) => {
                s.push('.');
                s.push_str(k)
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Puts `value` at `path` in `root`, creating tables and (empty) array
/// entries on the way.
fn put(root: &mut toml::Table, path: &[Seg], value: toml::Value) {
    let mut cur = root;
    for (i, seg) in path.iter().enumerate() {
        let last = i + 1 == path.len();
        let Seg::Key(k) = seg else {
            unreachable!("a path starts with a key")
        };
        if last {
            cur.insert(k.clone(), value);
            return;
        }
        match &path[i + 1] {
            Seg::Index(n) => {
                let arr = cur
                    .entry(k.clone())
                    .or_insert_with(|| toml::Value::Array(Vec::new()));
                if !arr.is_array() {
                    *arr = toml::Value::Array(Vec::new());
                }
                let a = arr.as_array_mut().unwrap();
                while a.len() <= *n {
                    a.push(toml::Value::Table(toml::Table::new()));
                }
                if i + 2 == path.len() {
                    a[*n] = value;
                    return;
                }
                if !a[*n].is_table() {
                    a[*n] = toml::Value::Table(toml::Table::new());
                }
                return put(a[*n].as_table_mut().unwrap(), &path[i + 2..], value);
            }
            Seg::Key(_) => {
                let t = cur
                    .entry(k.clone())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                if !t.is_table() {
                    *t = toml::Value::Table(toml::Table::new());
                }
                cur = t.as_table_mut().unwrap();
            }
        }
    }
}

fn leaf() -> impl Strategy<Value = toml::Value> {
    prop_oneof![
        Just(toml::Value::Float(f64::NAN)),
        Just(toml::Value::Float(f64::INFINITY)),
        Just(toml::Value::Float(f64::NEG_INFINITY)),
        Just(toml::Value::Float(1e308)),
        Just(toml::Value::Float(-1e308)),
        Just(toml::Value::Float(1e-308)),
        Just(toml::Value::Float(0.0)),
        Just(toml::Value::Float(-0.0)),
        Just(toml::Value::Integer(i64::MAX)),
        Just(toml::Value::Integer(i64::MIN)),
        Just(toml::Value::Integer(-1)),
        Just(toml::Value::Integer(0)),
        (-1e6f64..1e6).prop_map(toml::Value::Float),
        any::<f64>().prop_map(toml::Value::Float),
        any::<i64>().prop_map(toml::Value::Integer),
        any::<bool>().prop_map(toml::Value::Boolean),
        "[a-z_]{0,8}".prop_map(toml::Value::String),
        Just(toml::Value::String("joint".into())),
        Just(toml::Value::String("task".into())),
    ]
}

/// A random TOML tree: leaves, lists (of numbers, or of anything) and tables.
fn tree() -> impl Strategy<Value = toml::Value> {
    leaf().prop_recursive(3, 24, 8, |inner| {
        prop_oneof![
            prop::collection::vec(-1e3f64..1e3, 0..9)
                .prop_map(|v| toml::Value::Array(v.into_iter().map(toml::Value::Float).collect())),
            prop::collection::vec(inner.clone(), 0..8).prop_map(toml::Value::Array),
            prop::collection::btree_map("[a-z_]{1,6}", inner, 0..4)
                .prop_map(|m| toml::Value::Table(m.into_iter().collect())),
        ]
    })
}

#[derive(Debug, Clone)]
enum Mutation {
    /// A value (or tree) at a known key path.
    Set(usize, toml::Value),
    /// A key no table has, under a known table path (or at the root).
    Unknown(Option<usize>, String, toml::Value),
}

fn mutation(n_paths: usize) -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => (0..n_paths, leaf()).prop_map(|(p, v)| Mutation::Set(p, v)),
        2 => (0..n_paths, tree()).prop_map(|(p, v)| Mutation::Set(p, v)),
        1 => (prop::option::of(0..n_paths), "x_[a-z]{1,6}", leaf())
            .prop_map(|(p, k, v)| Mutation::Unknown(p, k, v)),
    ]
}

fn runner() -> TestRunner {
    TestRunner::new_with_rng(
        Config {
            cases: CASES,
            failure_persistence: None,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[12u8; 32]),
    )
}

/// Default values copied into the file at these paths (a valid file).
fn valid_file(all: &[Vec<Seg>], table: &toml::Table, picks: &[usize]) -> toml::Table {
    let mut file = toml::Table::new();
    for &i in picks {
        let p = &all[i];
        let mut v = toml::Value::Table(table.clone());
        for seg in p {
            v = match (seg, v) {
                (Seg::Key(k), toml::Value::Table(t)) => t[k].clone(),
                (Seg::Index(n), toml::Value::Array(a)) => a[*n].clone(),
                _ => unreachable!(),
            };
        }
        if !v.is_table() {
            put(&mut file, p, v);
        }
    }
    file
}

#[test]
// Long because it is one property over every key of the file: the
// strategies and the check of each error share the key table.
fn random_values_and_trees_in_valid_files_never_panic_and_name_the_key() {
    let model = model::Model::gen3();
    let d = defaults().to_table();
    let mut all = Vec::new();
    paths(&toml::Value::Table(d.clone()), &mut Vec::new(), &mut all);
    let good_text = "[plant]\nseed = 7\n[plant.switches]\nfrictionless = true\n";
    let good: SystemConfig = load_str_for(good_text, "good.toml", &model).unwrap();
    let (tried, refused) = (Cell::new(0u32), Cell::new(0u32));
    let strategy = (
        prop::collection::vec(0..all.len(), 0..6),
        prop::collection::vec(mutation(all.len()), 1..4),
    );
    let result = runner().run(&strategy, |(picks, muts)| {
        tried.set(tried.get() + 1);
        let mut file = valid_file(&all, &d, &picks);
        // The key a single mutation must be refused for, if any.
        // (key path, whether the error names exactly it or a key under it).
        let mut must_refuse: Option<(String, bool)> = None;
        for m in &muts {
            match m {
                Mutation::Set(p, v) => {
                    put(&mut file, &all[*p], v.clone());
                    if has_non_finite(v) {
                        must_refuse = Some((path_string(&all[*p]), false));
                    }
                }
                Mutation::Unknown(p, k, v) => {
                    let mut path = p.map(|p| all[p].clone()).unwrap_or_default();
                    // Under a leaf there are no keys: put it beside the leaf.
                    if let Some(i) = p
                        && !is_table_path(&d, &all[*i])
                    {
                        path.pop();
                    }
                    path.push(Seg::Key(k.clone()));
                    if let Some(Seg::Index(_)) = path.first() {
                        unreachable!()
                    }
                    put(&mut file, &path, v.clone());
                    must_refuse = Some((path_string(&path), true));
                }
            }
        }
        let text = toml::to_string(&file).expect("a TOML table serialises");
        match load_str_for(&text, "case.toml", &model) {
            Ok(_) => {
                prop_assert!(
                    must_refuse.is_none() || muts.len() > 1,
                    "accepted although {must_refuse:?} is bad:\n{text}"
                );
            }
            Err(e) => {
                refused.set(refused.get() + 1);
                let msg = e.to_string();
                let key = e.key.clone();
                prop_assert!(key.is_some(), "no key path: {msg}\n{text}");
                let key = key.unwrap();
                prop_assert!(msg.starts_with("case.toml"), "{msg}");
                prop_assert!(msg.contains(&key), "message lacks its key {key}: {msg}");
                let root = key.split(['.', '[']).next().unwrap();
                prop_assert!(
                    ["controller", "plant", "hal"].contains(&root) || file.contains_key(root),
                    "{msg}"
                );
                if muts.len() == 1
                    && let Some((k, exact)) = &must_refuse
                {
                    if *exact {
                        prop_assert_eq!(&key, k, "{}\n{}", msg, text);
                    } else {
                        prop_assert!(
                            key == *k
                                || key.starts_with(&format!("{k}."))
                                || key.starts_with(&format!("{k}[")),
                            "{k} was bad, the error names {key}: {msg}\n{text}"
                        );
                    }
                }
            }
        }
        // A refusal changed nothing: the earlier result loads the same.
        prop_assert_eq!(
            &load_str_for(good_text, "good.toml", &model).unwrap(),
            &good
        );
        Ok(())
    });
    eprintln!(
        "config loader campaign: {} cases, {} refused, {} accepted: {}",
        tried.get(),
        refused.get(),
        tried.get() - refused.get(),
        if result.is_ok() {
            "no panic, every refusal names its key"
        } else {
            "FAILED"
        }
    );
    result.unwrap();
    assert!(tried.get() >= CASES);
    assert!(refused.get() > 0 && refused.get() < tried.get());
}

fn has_non_finite(v: &toml::Value) -> bool {
    match v {
        toml::Value::Float(x) => !x.is_finite(),
        toml::Value::Array(a) => a.iter().any(has_non_finite),
        toml::Value::Table(t) => t.values().any(has_non_finite),
        _ => false,
    }
}

fn is_table_path(root: &toml::Table, p: &[Seg]) -> bool {
    let mut v = toml::Value::Table(root.clone());
    for seg in p {
        v = match (seg, v) {
            (Seg::Key(k), toml::Value::Table(t)) => match t.get(k) {
                Some(x) => x.clone(),
                None => return false,
            },
            (Seg::Index(n), toml::Value::Array(a)) => match a.get(*n) {
                Some(x) => x.clone(),
                None => return false,
            },
            _ => return false,
        };
    }
    v.is_table()
}

#[test]
fn random_text_never_panics() {
    let model = model::Model::gen3();
    let tried = Cell::new(0u32);
    // Bytes near TOML: brackets, quotes, keys, numbers, newlines.
    let strategy = prop::collection::vec(
        prop_oneof![
            Just("[plant]\n".to_string()),
            Just("[[plant.joint]]\n".to_string()),
            Just("[controller.gains]\n".to_string()),
            Just("[hal]\n".to_string()),
            Just(" = ".to_string()),
            Just("\n".to_string()),
            Just("nan".to_string()),
            Just("-inf".to_string()),
            Just("1e999".to_string()),
            "[a-z_]{1,10}",
            "[\\[\\]\"'=.,0-9+-]{1,4}",
        ],
        0..40,
    )
    .prop_map(|v| v.concat());
    let mut r = TestRunner::new_with_rng(
        Config {
            cases: CASES,
            failure_persistence: None,
            ..Config::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[5u8; 32]),
    );
    let result = r.run(&strategy, |text| {
        tried.set(tried.get() + 1);
        if let Err(e) = load_str_for(&text, "t.toml", &model) {
            let msg = e.to_string();
            prop_assert!(msg.starts_with("t.toml"), "{msg}");
            if let Some(k) = &e.key {
                prop_assert!(msg.contains(k.as_str()), "{msg}");
            } else {
                prop_assert!(msg.contains("not valid TOML"), "{msg}");
            }
        }
        Ok(())
    });
    eprintln!("config loader random text: {} cases, no panic", tried.get());
    result.unwrap();
}
