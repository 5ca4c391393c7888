use super::*;
use crate::iceoryx2::prelude::ZeroCopySend;

/// The table of `T` against the compiler's view of `T`: name, size,
/// alignment, and the derive's type name.
fn agrees<T: Sample + ZeroCopySend>(rust_name: &str) -> &'static TypeLayout {
    let t = T::LAYOUT;
    assert_eq!(t.rust_name, rust_name);
    assert_eq!(t.size, size_of::<T>(), "{rust_name}");
    assert_eq!(t.align, align_of::<T>(), "{rust_name}");
    assert_eq!(t.type_name, T::TYPE_NAME, "{rust_name}");
    // SAFETY: type_name is unsafe only because implementors promise it is
    // unique; reading it is harmless.
    assert_eq!(t.type_name, unsafe { <T as ZeroCopySend>::type_name() });
    t
}

#[test]
fn every_sample_is_in_the_table_once_and_agrees_with_the_compiler() {
    let listed = [
        agrees::<Readings>("Readings"),
        agrees::<Currents>("Currents"),
        agrees::<Sensors>("Sensors"),
        agrees::<Torques>("Torques"),
        agrees::<Setpoint>("Setpoint"),
        agrees::<SetpointReply>("SetpointReply"),
        agrees::<Status>("Status"),
        agrees::<Wrench>("Wrench"),
        agrees::<Truth>("Truth"),
        agrees::<HalControl>("HalControl"),
        agrees::<HalOwner>("HalOwner"),
        agrees::<SupervisorRequest>("SupervisorRequest"),
        agrees::<ConfigRequest>("ConfigRequest"),
        agrees::<ConfigReply>("ConfigReply"),
        agrees::<GripperState>("GripperState"),
        agrees::<Contact>("Contact"),
    ];
    assert_eq!(
        all(),
        &listed[..],
        "wire::layout::all lists every sample once"
    );
}

#[test]
fn fields_tile_every_struct_without_gaps() {
    for t in all() {
        let mut end = 0;
        for f in t.fields {
            assert_eq!(
                f.offset, end,
                "{}: field {} at {} (previous field ends at {end}): padding or a field missing from the table",
                t.type_name, f.name, f.offset
            );
            assert_eq!(
                f.size,
                f.scalar.size() * f.count(),
                "{}.{}",
                t.rust_name,
                f.name
            );
            end = f.offset + f.size;
        }
        assert_eq!(
            end, t.size,
            "{}: fields end at {end}, struct size {}: padding or a field missing from the table",
            t.type_name, t.size
        );
        assert_eq!(t.align, 8, "{}", t.type_name);
    }
}

#[test]
fn the_table_addresses_the_real_fields() {
    // A value written through the table's offset is read back from the
    // struct's own field, for one field of each shape.
    let mut s = Status::zeroed();
    let put = |s: &mut Status, name: &str, index: usize, bytes: &[u8]| {
        let f = Status::LAYOUT.field(name).unwrap();
        let at = f.offset + index * f.scalar.size();
        s.as_bytes_mut()[at..at + bytes.len()].copy_from_slice(bytes);
    };
    put(&mut s, "sensor_seq", 0, &7u64.to_ne_bytes());
    put(&mut s, "state", 0, &3u32.to_ne_bytes());
    put(&mut s, "tau_c", 5, &1.5f64.to_ne_bytes());
    put(&mut s, "x_n_orientation", 3, &(-0.25f64).to_ne_bytes());
    assert_eq!((s.sensor_seq, s.state, s.tau_c[5]), (7, 3, 1.5));
    assert_eq!(s.x_n_orientation, [0.0, 0.0, 0.0, -0.25]);
    let mut w = Wrench::zeroed();
    let f = Wrench::LAYOUT.field("link_name").unwrap();
    w.as_bytes_mut()[f.offset..f.offset + 3].copy_from_slice(b"arm");
    assert_eq!(w.link().unwrap(), "arm");
    assert_eq!(w.as_bytes().len(), size_of::<Wrench>());
    assert_eq!(
        &Sensors::zeroed().as_bytes()[..8],
        &[0; 8],
        "zeroed is all zero"
    );
}

#[test]
fn kinds_name_scalar_and_count() {
    let status = Status::LAYOUT;
    let kind = |n: &str| status.field(n).unwrap().kind();
    assert_eq!(kind("seq"), "u64");
    assert_eq!(kind("state"), "u32");
    assert_eq!(kind("q_n"), format!("f64[{MAX_JOINTS}]"));
    assert_eq!(kind("x_n_orientation"), "f64[4]");
    assert_eq!(Wrench::LAYOUT.field("link_name").unwrap().kind(), "u8[64]");
    assert_eq!(status.field("q_n").unwrap().shape(), Shape::Joints);
    assert_eq!(
        status.field("x_n_orientation").unwrap().shape(),
        Shape::Vector(WXYZ)
    );
    assert_eq!(Shape::of(Scalar::F64, Some(5)), None);
    assert_eq!(Shape::of(Scalar::U64, Some(2)), None);
}

/// The units a field may declare.
const UNITS: &[&str] = &[
    "", "1", "ns", "s", "rad", "rad/s", "Nm", "A", "m", "m/s", "N", "K",
];

#[test]
fn every_field_has_a_doc_and_a_unit_the_doc_names() {
    for t in all() {
        assert!(!t.summary().is_empty(), "{}: no doc", t.rust_name);
        for f in t.fields {
            let at = format!("{}.{}", t.rust_name, f.name);
            let text = f.text();
            assert!(!text.is_empty(), "{at}: no doc");
            assert!(
                UNITS.contains(&f.unit),
                "{at}: unit {:?} is not one of {UNITS:?}",
                f.unit
            );
            assert_eq!(
                f.name.ends_with("_ns"),
                f.unit == "ns",
                "{at}: a time in ns is named *_ns and has unit ns"
            );
            if f.scalar == Scalar::F64 {
                assert!(!f.unit.is_empty(), "{at}: a real value has a unit");
            } else {
                assert!(
                    f.unit.is_empty() || f.unit == "ns",
                    "{at}: an integer or text field is no quantity, or a time in ns"
                );
            }
            if !f.unit.is_empty() && f.unit != "1" {
                let named = text
                    .split(|c: char| !(c.is_alphanumeric() || c == '/'))
                    .any(|word| word == f.unit);
                assert!(
                    named,
                    "{at}: the doc does not name the unit {}: {text}",
                    f.unit
                );
            }
        }
    }
}

#[test]
fn docs_read_as_plain_text() {
    let seq = Sensors::LAYOUT.field("seq").unwrap().text();
    assert!(
        seq.contains("Torques::sensor_seq") && !seq.contains('`') && !seq.contains("super::"),
        "{seq}"
    );
    let summary = Sensors::LAYOUT.summary();
    assert!(
        summary.starts_with("The measurement the control law reads"),
        "{summary}"
    );
    assert!(!summary.contains('\n'), "{summary}");
}
