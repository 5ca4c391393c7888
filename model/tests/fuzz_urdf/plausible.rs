//! Plausible mutations (angles, limits, kinds, branches) of the Gen3 URDF: they still load.

use super::*;

/// Mutations a real arm file may have: other masses and inertias, offsets,
/// angles and limits, a joint turned fixed or continuous, a branch. They
/// load, and the dynamics stay finite.
#[derive(Debug, Clone)]
enum Plausible {
    Mass {
        link: usize,
        factor: f64,
    },
    Inertia {
        link: usize,
        factor: f64,
    },
    Offset {
        joint: usize,
        component: usize,
        delta: f64,
    },
    Angle {
        joint: usize,
        component: usize,
        angle: f64,
    },
    Limit {
        joint: usize,
        effort: f64,
        velocity: f64,
    },
    Kind {
        joint: usize,
        kind: &'static str,
    },
    Branch {
        joint: usize,
        parent: usize,
    },
}

fn plausible_text(p: &Plausible) -> (String, usize) {
    let text = gen3();
    let s = sites(text);
    let (links, joints) = chain();
    let value = |site: &Site| text[site.span.0..site.span.1].to_string();
    let scaled = |site: &Site, f: f64| format!("{}", value(site).parse::<f64>().unwrap() * f);
    let mut t = text.to_string();
    let mut nq = 7;
    // Replacements from the end of the text, so earlier spans stay valid.
    let mut edits: Vec<(Site, String)> = Vec::new();
    match *p {
        Plausible::Mass { link, factor } => {
            let site = attr_site(&s, &links[link], "mass", "value");
            edits.push((site.clone(), scaled(site, factor)));
        }
        Plausible::Inertia { link, factor } => {
            for a in ["ixx", "iyy", "izz", "ixy", "ixz", "iyz"] {
                let site = attr_site(&s, &links[link], "inertia", a);
                edits.push((site.clone(), scaled(site, factor)));
            }
        }
        Plausible::Offset {
            joint,
            component,
            delta,
        } => {
            let site = attr_site(&s, &joints[joint], "origin", "xyz");
            let mut v: Vec<f64> = value(site)
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            v[component] += delta;
            edits.push((site.clone(), format!("{} {} {}", v[0], v[1], v[2])));
        }
        Plausible::Angle {
            joint,
            component,
            angle,
        } => {
            let site = attr_site(&s, &joints[joint], "origin", "rpy");
            let mut v: Vec<String> = value(site).split_whitespace().map(String::from).collect();
            v[component] = angle.to_string();
            edits.push((site.clone(), v.join(" ")));
        }
        Plausible::Limit {
            joint,
            effort,
            velocity,
        } => {
            if joint < 7 {
                let e = attr_site(&s, &joints[joint], "limit", "effort");
                let v = attr_site(&s, &joints[joint], "limit", "velocity");
                edits.push((e.clone(), effort.to_string()));
                edits.push((v.clone(), velocity.to_string()));
            }
        }
        Plausible::Kind { joint, kind } => {
            if joint < 7 {
                let site = attr_site(&s, &joints[joint], "joint", "type");
                edits.push((site.clone(), kind.to_string()));
                if kind == "fixed" {
                    nq = 6;
                }
            }
        }
        Plausible::Branch { joint, parent } => {
            // A parent above the child: the arm becomes a tree.
            let site = attr_site(&s, &joints[joint], "parent", "link");
            edits.push((site.clone(), links[parent.min(joint)].clone()));
        }
    }
    edits.sort_by_key(|(site, _)| std::cmp::Reverse(site.span.0));
    for (site, with) in edits {
        t = replace(&t, site.span, &with);
    }
    (t, nq)
}

#[test]
fn plausible_mutations_still_load() {
    let (links, joints) = chain();
    let (nl, nj) = (links.len(), joints.len());
    let plausible = prop_oneof![
        // The massless end_effector_link (last) has no inertial to change.
        (0..nl - 1, 0.1..10.0f64).prop_map(|(link, factor)| Plausible::Mass { link, factor }),
        (0..nl - 1, 0.1..10.0f64).prop_map(|(link, factor)| Plausible::Inertia { link, factor }),
        (0..nj, 0..3usize, -0.1..0.1f64).prop_map(|(joint, component, delta)| Plausible::Offset {
            joint,
            component,
            delta
        }),
        (0..nj, 0..3usize, -3.2..3.2f64).prop_map(|(joint, component, angle)| Plausible::Angle {
            joint,
            component,
            angle
        }),
        (0..nj, 0.0..100.0f64, 0.0..10.0f64).prop_map(|(joint, effort, velocity)| {
            Plausible::Limit {
                joint,
                effort,
                velocity,
            }
        }),
        (
            0..nj,
            prop::sample::select(vec!["fixed", "continuous", "revolute", "prismatic"])
        )
            .prop_map(|(joint, kind)| Plausible::Kind { joint, kind }),
        (0..nj, 0..nl).prop_map(|(joint, parent)| Plausible::Branch { joint, parent }),
    ];
    let loaded = RefCell::new(0u32);
    runner(400, 52)
        .run(&plausible, |p| {
            let (t, nq) = plausible_text(&p);
            let m = Model::from_urdf_str(&t).unwrap_or_else(|e| panic!("{p:?}: {e}"));
            assert_eq!(m.nq(), nq, "{p:?}");
            sane(&m);
            let mut data = Data::new(&m);
            let q = model::math::JointVector::from_element(m.nq(), 0.3);
            assert!(
                gravity(&m, &mut data, &q).iter().all(|g| g.is_finite()),
                "{p:?}"
            );
            *loaded.borrow_mut() += 1;
            Ok(())
        })
        .unwrap();
    assert_eq!(loaded.into_inner(), 400);
}
