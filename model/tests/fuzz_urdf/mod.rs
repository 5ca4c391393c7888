//! Bad-input campaign, URDF loader (issue 12, deliverable 5): mutations of
//! the embedded Gen3 URDF (values replaced by NaN, infinities, huge or
//! negative numbers and garbage; lines removed; duplicate names; unknown or
//! looping parents; floating and planar joints; random byte corruption and
//! truncation) and mutations a real arm file may have (other masses,
//! offsets, limits, a branch). Zero panics; a refusal names the link or
//! joint and the field; plausible mutations still load.
//!
//! Property-based (proptest), seeded and bounded.

mod plausible;

use std::cell::RefCell;
use std::collections::BTreeMap;

use model::{Data, Model, ModelError, gravity};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

fn runner(cases: u32, seed: u8) -> TestRunner {
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    TestRunner::new_with_rng(
        config,
        TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]),
    )
}

/// The element that owns an attribute: a link or a joint, by name.
#[derive(Debug, Clone, PartialEq)]
enum Owner {
    Link(String),
    Joint(String),
}

impl Owner {
    fn name(&self) -> &str {
        match self {
            Owner::Link(n) | Owner::Joint(n) => n,
        }
    }
}

/// One attribute value of the Gen3 URDF: where its text is, which element
/// and attribute it is, and who owns it.
#[derive(Debug, Clone)]
struct Site {
    /// Byte range of the value (between the quotes).
    span: (usize, usize),
    /// Element (`mass`, `inertia`, `origin`, `limit`, `parent`, ...).
    tag: String,
    /// Attribute (`value`, `ixx`, `xyz`, `effort`, `link`, ...).
    attr: String,
    owner: Owner,
}

impl Site {
    fn numeric(&self) -> bool {
        !matches!(self.attr.as_str(), "name" | "link" | "type")
    }
    /// Attribute of a number list (three components).
    fn vector(&self) -> bool {
        matches!(self.attr.as_str(), "xyz" | "rpy")
    }
}

fn gen3() -> &'static str {
    Model::gen3_urdf()
}

/// The attribute sites of the text, outside comments, with their owners.
fn sites(text: &str) -> Vec<Site> {
    let mut out = Vec::new();
    let mut owner: Option<Owner> = None;
    let mut in_comment = false;
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        let start = at;
        at += line.len();
        let t = line.trim();
        if in_comment || t.starts_with("<!--") {
            in_comment = !t.ends_with("-->");
            continue;
        }
        let Some(tag) = t
            .strip_prefix('<')
            .and_then(|r| r.split([' ', '>', '/']).next())
        else {
            continue;
        };
        if tag.starts_with('?') {
            continue; // the XML declaration
        }
        let mut rest = 0;
        while let Some(eq) = line[rest..].find("=\"") {
            let name_end = rest + eq;
            let name_start = line[..name_end].rfind(' ').map_or(0, |i| i + 1);
            let attr = &line[name_start..name_end];
            let v0 = name_end + 2;
            let v1 = v0 + line[v0..].find('"').unwrap();
            if attr == "name" && (tag == "link" || tag == "joint") {
                let n = line[v0..v1].to_string();
                owner = Some(if tag == "link" {
                    Owner::Link(n)
                } else {
                    Owner::Joint(n)
                });
            }
            if tag != "robot" {
                out.push(Site {
                    span: (start + v0, start + v1),
                    tag: tag.to_string(),
                    attr: attr.to_string(),
                    owner: owner.clone().expect("attributes belong to a link or joint"),
                });
            }
            rest = v1 + 1;
        }
    }
    out
}

/// The chain of the Gen3 file: link names from the base, and joint names
/// (joint k connects link k to link k + 1).
fn chain() -> (Vec<String>, Vec<String>) {
    let s = sites(gen3());
    let names = |tag: &str| -> Vec<String> {
        s.iter()
            .filter(|x| x.tag == tag && x.attr == "name")
            .map(|x| x.owner.name().to_string())
            .collect()
    };
    (names("link"), names("joint"))
}

fn replace(text: &str, span: (usize, usize), with: &str) -> String {
    format!("{}{}{}", &text[..span.0], with, &text[span.1..])
}

fn attr_site<'a>(s: &'a [Site], owner: &str, tag: &str, attr: &str) -> &'a Site {
    s.iter()
        .find(|x| x.owner.name() == owner && x.tag == tag && x.attr == attr)
        .unwrap_or_else(|| panic!("no {tag} {attr} in {owner}"))
}

/// Numbers no arm has: each must be refused wherever it appears.
const NON_FINITE: [&str; 8] = [
    "nan", "NaN", "-nan", "inf", "-inf", "infinity", "1e309", "-1e999",
];

/// A mutation and what it must give.
#[derive(Debug, Clone)]
enum Mutation {
    /// Attribute `site` set to a non-finite number (one component of a
    /// vector): refused, naming the owner.
    NonFinite {
        site: usize,
        component: usize,
        value: usize,
    },
    /// Any attribute set to arbitrary text: no panic, clear outcome.
    Garbage { site: usize, text: String },
    /// A mass, effort or velocity made negative: refused, naming the owner.
    Negative { site: usize, value: f64 },
    /// One line removed (a missing tag or attribute set).
    RemoveLine { line: usize },
    /// Link or joint `a` renamed to the name of `b`: refused as a duplicate.
    Duplicate { joints: bool, a: usize, b: usize },
    /// Joint `joint`'s parent set to link `link` (None: an unknown link).
    Reparent { joint: usize, link: Option<usize> },
    /// Joint `joint` gets type `kind`.
    JointType { joint: usize, kind: &'static str },
    /// Random bytes written at random offsets.
    Corrupt { writes: Vec<(usize, u8)> },
    /// The file cut at `at` bytes.
    Truncate { at: usize },
}

fn mutation(n_sites: usize, n_lines: usize, len: usize) -> impl Strategy<Value = Mutation> {
    let (links, joints) = chain();
    let (nl, nj) = (links.len(), joints.len());
    let garbage = prop_oneof![
        Just(String::new()),
        Just(" ".to_string()),
        Just("x".to_string()),
        Just("1 2".to_string()),
        Just("1 2 3 4".to_string()),
        Just("1e308 1e308 1e308".to_string()),
        Just("-0.0".to_string()),
        Just("0x10".to_string()),
        Just("&amp;".to_string()),
        Just("\u{e9}\u{0}".to_string()),
        "[ -~]{0,12}",
        any::<f64>().prop_map(|v| v.to_string()),
        prop_oneof![
            Just(1e300),
            Just(-1e300),
            Just(f64::MAX),
            Just(f64::MIN_POSITIVE)
        ]
        .prop_map(|v| format!("{v:e}")),
    ];
    prop_oneof![
        3 => (0..n_sites, 0..3usize, 0..NON_FINITE.len())
            .prop_map(|(site, component, value)| Mutation::NonFinite { site, component, value }),
        3 => (0..n_sites, garbage).prop_map(|(site, text)| Mutation::Garbage { site, text }),
        1 => (0..n_sites, prop_oneof![Just(-1e-12), Just(-1.0), Just(-1e300), -100.0..-1e-9])
            .prop_map(|(site, value)| Mutation::Negative { site, value }),
        2 => (0..n_lines).prop_map(|line| Mutation::RemoveLine { line }),
        1 => (any::<bool>(), 0..nl.max(nj), 0..nl.max(nj))
            .prop_filter("two different elements", move |(j, a, b)| {
                let n = if *j { nj } else { nl };
                a != b && *a < n && *b < n
            })
            .prop_map(|(joints, a, b)| Mutation::Duplicate { joints, a, b }),
        1 => (0..nj, prop::option::weighted(0.8, 0..nl))
            .prop_map(|(joint, link)| Mutation::Reparent { joint, link }),
        1 => (0..nj, prop::sample::select(vec![
                "floating", "planar", "spherical", "fixed", "prismatic", "continuous",
                "revolute", "hinge", "",
            ]))
            .prop_map(|(joint, kind)| Mutation::JointType { joint, kind }),
        2 => prop::collection::vec((0..len, any::<u8>()), 1..6)
            .prop_map(|writes| Mutation::Corrupt { writes }),
        1 => (0..len).prop_map(|at| Mutation::Truncate { at }),
    ]
}

/// What a mutation must give: a refusal naming `names` (all of them), or
/// anything that is not a panic (`Free`).
#[derive(Debug, PartialEq)]
enum Expect {
    Refused(Vec<String>),
    Free,
}

/// Applies `m` to the Gen3 text; returns the new text and the expectation.
// Long because it is one table: an arm per kind of mutation, each with
// the error it must produce.
fn mutate(m: &Mutation) -> (String, Expect) {
    let text = gen3();
    let s = sites(text);
    let (links, joints) = chain();
    let site_of = |owner: &str, tag: &str, attr: &str| attr_site(&s, owner, tag, attr).clone();
    match m {
        Mutation::NonFinite {
            site,
            component,
            value,
        } => {
            let site = &s[*site];
            let bad = NON_FINITE[*value];
            if !site.numeric() {
                return (replace(text, site.span, bad), Expect::Free);
            }
            let with = if site.vector() {
                let mut v: Vec<String> = text[site.span.0..site.span.1]
                    .split_whitespace()
                    .map(String::from)
                    .collect();
                v[*component] = bad.to_string();
                v.join(" ")
            } else {
                bad.to_string()
            };
            let t = replace(text, site.span, &with);
            // The owner by name, and the element or attribute.
            let field = if site.tag == "inertia" {
                &site.attr
            } else {
                &site.tag
            };
            (
                t,
                Expect::Refused(vec![site.owner.name().to_string(), field.clone()]),
            )
        }
        Mutation::Garbage { site, text: g } => (replace(text, s[*site].span, g), Expect::Free),
        Mutation::Negative { site, value } => {
            let site = &s[*site];
            let checked = matches!(
                (site.tag.as_str(), site.attr.as_str()),
                ("mass", "value") | ("limit", "effort") | ("limit", "velocity")
            );
            let t = replace(text, site.span, &format!("{value:e}"));
            if checked {
                (t, Expect::Refused(vec![site.owner.name().to_string()]))
            } else {
                (t, Expect::Free)
            }
        }
        Mutation::RemoveLine { line } => {
            let t: String = text
                .split_inclusive('\n')
                .enumerate()
                .filter(|(i, _)| i != line)
                .map(|(_, l)| l)
                .collect();
            (t, Expect::Free)
        }
        Mutation::Duplicate { joints: j, a, b } => {
            let (names, tag) = if *j {
                (&joints, "joint")
            } else {
                (&links, "link")
            };
            let (a, b) = (&names[*a], &names[*b]);
            let site = site_of(a, tag, "name");
            let t = replace(text, site.span, b);
            if *j {
                (
                    t,
                    Expect::Refused(vec![format!("two joints are named '{b}'")]),
                )
            } else {
                // The renamed link's own references now point at `b`; the
                // duplicate is found first.
                (
                    t,
                    Expect::Refused(vec![format!("two links are named '{b}'")]),
                )
            }
        }
        Mutation::Reparent { joint, link } => {
            let name = &joints[*joint];
            let site = site_of(name, "parent", "link");
            match link {
                None => (
                    replace(text, site.span, "nowhere_link"),
                    Expect::Refused(vec![name.clone(), "nowhere_link".into()]),
                ),
                Some(l) => {
                    let t = replace(text, site.span, &links[*l]);
                    // Joint k connects link k to link k + 1: a parent at or
                    // below its child closes a loop; any other is a branch.
                    if *l > *joint {
                        (t, Expect::Refused(vec!["loop".into()]))
                    } else {
                        (t, Expect::Free)
                    }
                }
            }
        }
        Mutation::JointType { joint, kind } => {
            let name = &joints[*joint];
            let t = replace(text, site_of(name, "joint", "type").span, kind);
            match *kind {
                "floating" | "planar" | "spherical" => {
                    (t, Expect::Refused(vec![name.clone(), kind.to_string()]))
                }
                "hinge" | "" => (t, Expect::Refused(vec![])),
                _ => (t, Expect::Free),
            }
        }
        Mutation::Corrupt { writes } => {
            let mut b = text.as_bytes().to_vec();
            for &(at, v) in writes {
                b[at] = v;
            }
            (String::from_utf8_lossy(&b).into_owned(), Expect::Free)
        }
        Mutation::Truncate { at } => (text[..*at].to_string(), Expect::Free),
    }
}

/// A loaded model keeps the loader's promise: finite inertias, origins and
/// placements, limits that are ranges; and the algorithms run on it.
fn sane(m: &Model) {
    for (b, i) in m.body_inertias().iter().enumerate() {
        assert!(i.m.is_finite() && i.m >= 0.0, "body {b} mass {}", i.m);
        assert!(
            i.h.iter().chain(i.i_o.iter()).all(|v| v.is_finite()),
            "body {b}"
        );
    }
    for j in m.joints() {
        assert!(
            j.origin.translation.vector.iter().all(|v| v.is_finite()),
            "{}",
            j.name
        );
        assert!(j.lower <= j.upper, "{}", j.name);
        assert!(j.velocity.is_finite() && j.effort.is_finite(), "{}", j.name);
    }
    let mut data = Data::new(m);
    let q = model::math::JointVector::zeros(m.nq());
    let _ = gravity(m, &mut data, &q);
}

/// A refusal is one line that says what is wrong: for everything but an
/// XML parse error, with the element's name in quotes.
fn clear(e: &ModelError) -> String {
    let msg = e.to_string();
    assert!(
        !msg.is_empty() && !msg.contains('\n') || matches!(e, ModelError::Parse(_)),
        "{msg}"
    );
    match e {
        ModelError::Parse(_) => assert!(msg.starts_with("cannot parse URDF: "), "{msg}"),
        ModelError::Structure(_) => assert!(msg.starts_with("URDF structure: "), "{msg}"),
        _ => assert!(msg.contains('\''), "names the link or joint: {msg}"),
    }
    msg
}

#[test]
fn mutated_gen3_urdfs_load_or_are_refused_by_name() {
    let text = gen3();
    let (n_sites, n_lines) = (sites(text).len(), text.lines().count());
    assert!(n_sites > 100, "{n_sites} sites");
    let tally: RefCell<BTreeMap<String, usize>> = RefCell::default();
    let examples: RefCell<BTreeMap<String, String>> = RefCell::default();
    runner(1500, 51)
        .run(&mutation(n_sites, n_lines, text.len()), |m| {
            let (t, expect) = mutate(&m);
            let kind = format!("{m:?}")
                .split([' ', '{'])
                .next()
                .unwrap()
                .to_string();
            let result = Model::from_urdf_str(&t);
            let verdict = match (&result, &expect) {
                (Ok(model), Expect::Free) => {
                    sane(model);
                    "loaded"
                }
                (Ok(_), Expect::Refused(_)) => panic!("{m:?} was accepted"),
                (Err(e), expect) => {
                    let msg = clear(e);
                    if let (Expect::Refused(names), false) =
                        (expect, matches!(e, ModelError::Parse(_)))
                    {
                        for n in names {
                            assert!(msg.contains(n.as_str()), "{m:?}: {msg} does not name {n}");
                        }
                    }
                    examples.borrow_mut().entry(kind.clone()).or_insert(msg);
                    "refused"
                }
            };
            *tally
                .borrow_mut()
                .entry(format!("{kind} {verdict}"))
                .or_default() += 1;
            Ok(())
        })
        .unwrap();
    let tally = tally.into_inner();
    eprintln!("URDF campaign: {tally:?}");
    for (kind, msg) in examples.into_inner() {
        eprintln!("  e.g. {kind}: {msg}");
    }
    for kind in ["NonFinite", "Garbage", "RemoveLine", "Corrupt", "Reparent"] {
        assert!(
            tally
                .get(&format!("{kind} refused"))
                .is_some_and(|&n| n > 0),
            "{tally:?}"
        );
    }
}
