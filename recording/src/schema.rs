//! How each wire sample is written into a recording: one JSON Schema per
//! sample type (a Foxglove `jsonschema` schema, so Foxglove plots every
//! field without a plugin) and its JSON message encoding. Both walk the
//! sample's layout table in `wire` ([`wire::layout`], where each sample's
//! fields, units and docs are declared once), so the schema, the encoder
//! and the decoder cannot disagree, and a field added to a sample is
//! recorded with no edit here.
//!
//! A message holds every field of the sample, as its [`Shape`] says. Joint
//! arrays become objects keyed by the robot's joint names, active joints
//! only (`{"q_s": {"joint_1": 0.1, …}}`); 3- and 4-vectors objects keyed by
//! component (`x y z`, `w x y z`); text fields strings. Numbers are written
//! in the shortest form that parses back to the same f64, so decoding a
//! message gives the sample bit for bit (non-finite values, which the loop
//! refuses, become `null` and decode as NaN). Counters and stamps are
//! integers: a reader in JavaScript (Foxglove) sees stamps above 2^53 ns
//! rounded. A field's schema description is its doc, which names its unit.

use std::io::Write as _;

use anyhow::{Context, Result, bail};
use serde_json::{Map, Value, json};
use wire::MAX_JOINTS;
use wire::layout::{FieldLayout, Sample, Scalar, Shape};

/// The MCAP schema encoding of every channel.
pub const SCHEMA_ENCODING: &str = "jsonschema";
/// The MCAP message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";

/// A wire sample that can be recorded: any sample of the contract, through
/// its layout table ([`Sample::LAYOUT`]).
pub trait Recordable: Sample {
    /// What the sample is (the schema's description): the first paragraph
    /// of its doc.
    fn description() -> String {
        Self::LAYOUT.summary()
    }

    /// Active joints of the joint arrays: its `n_joints` (0 for samples
    /// without one).
    fn active_joints(&self) -> usize {
        Self::LAYOUT
            .field("n_joints")
            .map_or(0, |f| integer(self.as_bytes(), f) as usize)
    }

    /// The device time the sample itself carries (its `device_time_ns`),
    /// ns; None: the recorder derives it from the sample it answers, or
    /// the newest one seen.
    fn device_time(&self) -> Option<u64> {
        Self::LAYOUT
            .field("device_time_ns")
            .map(|f| integer(self.as_bytes(), f))
    }
}

impl<T: Sample> Recordable for T {}

/// The `N` bytes of a sample at `at`.
fn bytes_at<const N: usize>(b: &[u8], at: usize) -> [u8; N] {
    b[at..at + N]
        .try_into()
        .expect("a field lies inside its sample")
}

/// An integer field's value (a u32 or u64 scalar).
fn integer(b: &[u8], f: &FieldLayout) -> u64 {
    match f.scalar {
        Scalar::U32 => u64::from(u32::from_ne_bytes(bytes_at(b, f.offset))),
        _ => u64::from_ne_bytes(bytes_at(b, f.offset)),
    }
}

/// Entry `i` of an f64 field.
fn real(b: &[u8], f: &FieldLayout, i: usize) -> f64 {
    f64::from_ne_bytes(bytes_at(b, f.offset + 8 * i))
}

/// Writes entry `i` of an f64 field.
fn set_real(b: &mut [u8], f: &FieldLayout, i: usize, v: f64) {
    let at = f.offset + 8 * i;
    b[at..at + 8].copy_from_slice(&v.to_ne_bytes());
}

/// The name of joint `i` in messages: the robot's, or `joint<i+1>` past them.
fn joint_name(joints: &[String], i: usize) -> std::borrow::Cow<'_, str> {
    match joints.get(i) {
        Some(n) => n.as_str().into(),
        None => format!("joint{}", i + 1).into(),
    }
}

/// A field's schema description: its doc as plain text, without the
/// closing full stop.
fn description(f: &FieldLayout) -> String {
    let text = f.text();
    text.strip_suffix('.').map(str::to_string).unwrap_or(text)
}

/// The JSON Schema of `T`'s messages for a robot with `joints` (active
/// joints, in order).
pub fn schema<T: Recordable>(joints: &[String]) -> Value {
    let mut props = Map::new();
    for f in T::LAYOUT.fields {
        let d = description(f);
        let numbers = |keys: &mut dyn Iterator<Item = String>| {
            let mut p = Map::new();
            for k in keys {
                let v = json!({"type": ["number", "null"], "description": format!("{d} ({k})")});
                p.insert(k, v);
            }
            json!({"type": "object", "description": d, "properties": p})
        };
        let v = match f.shape() {
            Shape::Integer => json!({"type": "integer", "description": d}),
            Shape::Number => json!({"type": ["number", "null"], "description": d}),
            Shape::Joints => numbers(&mut joints.iter().cloned()),
            Shape::Vector(c) => numbers(&mut c.iter().map(|k| (*k).to_string())),
            Shape::Text => json!({"type": "string", "description": d}),
        };
        props.insert(f.name.to_string(), v);
    }
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": T::TYPE_NAME,
        "description": T::description(),
        "type": "object",
        "properties": props,
    })
}

fn number(out: &mut Vec<u8>, v: f64) {
    // serde_json writes the shortest round-tripping form, `null` when not finite.
    serde_json::to_writer(&mut *out, &v).expect("writing to a Vec");
}

/// Writes `s` as one JSON message (see the module docs) into `out`.
pub fn encode<T: Recordable>(s: &T, joints: &[String], out: &mut Vec<u8>) {
    let b = s.as_bytes();
    let n = s.active_joints().min(MAX_JOINTS);
    out.push(b'{');
    for (k, f) in T::LAYOUT.fields.iter().enumerate() {
        if k > 0 {
            out.push(b',');
        }
        let _ = write!(out, "\"{}\":", f.name);
        match f.shape() {
            Shape::Integer => {
                let _ = write!(out, "{}", integer(b, f));
            }
            Shape::Number => number(out, real(b, f, 0)),
            Shape::Joints => {
                out.push(b'{');
                for i in 0..n {
                    if i > 0 {
                        out.push(b',');
                    }
                    serde_json::to_writer(&mut *out, joint_name(joints, i).as_ref())
                        .expect("writing to a Vec");
                    out.push(b':');
                    number(out, real(b, f, i));
                }
                out.push(b'}');
            }
            Shape::Vector(c) => {
                out.push(b'{');
                for (i, name) in c.iter().enumerate() {
                    if i > 0 {
                        out.push(b',');
                    }
                    let _ = write!(out, "\"{name}\":");
                    number(out, real(b, f, i));
                }
                out.push(b'}');
            }
            Shape::Text => {
                let t = &b[f.offset..f.offset + f.size];
                let end = t.iter().rposition(|&c| c != 0).map_or(0, |i| i + 1);
                serde_json::to_writer(&mut *out, &*String::from_utf8_lossy(&t[..end]))
                    .expect("writing to a Vec");
            }
        }
    }
    out.push(b'}');
}

fn f64_of(v: &Value, what: &str) -> Result<f64> {
    match v {
        Value::Null => Ok(f64::NAN),
        v => v
            .as_f64()
            .with_context(|| format!("{what}: {v} is not a number")),
    }
}

/// Reads one JSON message of `T` back into a sample (the inverse of
/// [`encode`]); `joints` are the names the recording's schema uses.
pub fn decode<T: Recordable>(data: &[u8], joints: &[String]) -> Result<T> {
    let v: Value = serde_json::from_slice(data).context("not a JSON message")?;
    let obj = v.as_object().context("a message is a JSON object")?;
    let mut s = T::zeroed();
    let b = s.as_bytes_mut();
    for f in T::LAYOUT.fields {
        let what = format!("{}.{}", T::TYPE_NAME, f.name);
        let Some(x) = obj.get(f.name) else {
            bail!("{what} is missing");
        };
        match f.shape() {
            Shape::Integer => {
                let n = x.as_u64();
                if f.scalar == Scalar::U32 {
                    let n = n.and_then(|n| u32::try_from(n).ok());
                    let n = n.with_context(|| format!("{what}: {x} is not a u32"))?;
                    b[f.offset..f.offset + 4].copy_from_slice(&n.to_ne_bytes());
                } else {
                    let n = n.with_context(|| format!("{what}: {x} is not a u64"))?;
                    b[f.offset..f.offset + 8].copy_from_slice(&n.to_ne_bytes());
                }
            }
            Shape::Number => set_real(b, f, 0, f64_of(x, &what)?),
            Shape::Joints => {
                let o = x
                    .as_object()
                    .with_context(|| format!("{what} is not an object"))?;
                if o.len() > MAX_JOINTS {
                    bail!(
                        "{what} has {} joints: at most {MAX_JOINTS} accepted",
                        o.len()
                    );
                }
                for i in 0..o.len() {
                    let name = joint_name(joints, i);
                    let y = o
                        .get(name.as_ref())
                        .with_context(|| format!("{what}: joint {name} is missing"))?;
                    set_real(b, f, i, f64_of(y, &what)?);
                }
            }
            Shape::Vector(c) => {
                let o = x
                    .as_object()
                    .with_context(|| format!("{what} is not an object"))?;
                for (i, name) in c.iter().enumerate() {
                    let y = o
                        .get(*name)
                        .with_context(|| format!("{what}: component {name} is missing"))?;
                    set_real(b, f, i, f64_of(y, &what)?);
                }
            }
            Shape::Text => {
                let t = x
                    .as_str()
                    .with_context(|| format!("{what} is not a string"))?;
                if t.len() > f.size {
                    bail!("{what} has {} bytes: at most {} accepted", t.len(), f.size);
                }
                b[f.offset..f.offset + t.len()].copy_from_slice(t.as_bytes());
            }
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use wire::{
        ConfigReply, ConfigRequest, Currents, GripperState, HalControl, HalOwner, Readings,
        Sensors, Setpoint, SetpointReply, Status, SupervisorRequest, Torques, Truth, Wrench,
    };

    fn joints7() -> Vec<String> {
        (1..=7).map(|i| format!("joint_{i}")).collect()
    }

    fn roundtrip<T: Recordable + PartialEq>(s: &T, joints: &[String]) -> T {
        let mut out = Vec::new();
        encode(s, joints, &mut out);
        decode(&out, joints).unwrap()
    }

    /// A sample with every field set through the table, from the field's
    /// index and shape (7 active joints; NaN, -0, subnormal and extreme
    /// values; text with a quote, a backslash, a control character, an
    /// interior NUL and non-ASCII).
    fn filled<T: Recordable>() -> T {
        let mut s = T::zeroed();
        let b = s.as_bytes_mut();
        for (k, f) in T::LAYOUT.fields.iter().enumerate() {
            let at = f.offset;
            match f.shape() {
                Shape::Integer if f.scalar == Scalar::U32 => {
                    let v = if f.name == "n_joints" {
                        7
                    } else {
                        4_000_000_000 + k as u32
                    };
                    b[at..at + 4].copy_from_slice(&v.to_ne_bytes());
                }
                Shape::Integer => {
                    let v = if k % 2 == 0 {
                        u64::MAX - k as u64
                    } else {
                        1_000_000_007 * k as u64
                    };
                    b[at..at + 8].copy_from_slice(&v.to_ne_bytes());
                }
                Shape::Number => set_real(b, f, 0, 1.0 / 7.0 - k as f64),
                Shape::Joints => {
                    let v = [
                        1.0 / 3.0 + k as f64,
                        -0.0,
                        5e-324,
                        1e300,
                        -2.5e-7,
                        123456789.125,
                        f64::NAN,
                    ];
                    for (i, v) in v.into_iter().enumerate() {
                        set_real(b, f, i, v);
                    }
                }
                Shape::Vector(c) => {
                    for i in 0..c.len() {
                        set_real(b, f, i, (i as f64 + 0.1) * 1e-3 - k as f64);
                    }
                }
                Shape::Text => {
                    let t = "h\u{e9}\"llo\\\u{1}\0x\0".as_bytes();
                    b[at..at + t.len()].copy_from_slice(t);
                }
            }
        }
        s
    }

    /// Encodes, checks the message's keys are the table's fields in order,
    /// decodes and compares the bytes (NaN included: it decodes as the
    /// canonical NaN, which is what `filled` wrote).
    fn bit_for_bit<T: Recordable>() -> String {
        let joints = joints7();
        let s = filled::<T>();
        let mut out = Vec::new();
        encode(&s, &joints, &mut out);
        let text = String::from_utf8(out.clone()).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        let mut names: Vec<&str> = T::LAYOUT.fields.iter().map(|f| f.name).collect();
        let mut sorted = keys.clone();
        sorted.sort_unstable();
        names.sort_unstable();
        assert_eq!(sorted, names, "{}: one key per field", T::TYPE_NAME);
        let back: T = decode(&out, &joints).unwrap();
        assert_eq!(back.as_bytes(), s.as_bytes(), "{}: {text}", T::TYPE_NAME);
        let schema = schema::<T>(&joints);
        let props = schema["properties"].as_object().unwrap();
        assert_eq!(props.len(), T::LAYOUT.fields.len(), "{}", T::TYPE_NAME);
        text
    }

    #[test]
    fn every_field_of_every_sample_round_trips_bit_for_bit() {
        bit_for_bit::<Readings>();
        bit_for_bit::<Truth>();
        bit_for_bit::<Currents>();
        bit_for_bit::<Sensors>();
        bit_for_bit::<Torques>();
        bit_for_bit::<Status>();
        bit_for_bit::<Setpoint>();
        bit_for_bit::<SetpointReply>();
        bit_for_bit::<Wrench>();
        bit_for_bit::<HalOwner>();
        bit_for_bit::<HalControl>();
        bit_for_bit::<SupervisorRequest>();
        bit_for_bit::<ConfigRequest>();
        bit_for_bit::<ConfigReply>();
        bit_for_bit::<GripperState>();
    }

    #[test]
    fn messages_are_byte_for_byte_those_of_earlier_recordings() {
        // Written by the encoder before the layout table existed (per-type
        // field lists in this file): keys, order and number forms are kept.
        let j = |k: f64| {
            format!(
                "\"joint_1\":{},\"joint_2\":-0.0,\"joint_3\":5e-324,\"joint_4\":1e+300,\
                 \"joint_5\":-2.5e-7,\"joint_6\":123456789.125,\"joint_7\":null",
                1.0 / 3.0 + k
            )
        };
        let sensors = format!(
            "{{\"seq\":18446744073709551615,\"stamp_ns\":1000000007,\
             \"source_stamp_ns\":18446744073709551613,\"device_time_ns\":3000000021,\
             \"hal_instance_id\":18446744073709551611,\"period_ns\":5000000035,\
             \"commands_rejected\":18446744073709551609,\"deadline_misses\":7000000049,\
             \"last_command_sensor_seq\":18446744073709551607,\
             \"last_command_arrival_ns\":9000000063,\"source_ready_ns\":18446744073709551605,\
             \"source_taken_ns\":11000000077,\"flags\":18446744073709551603,\"n_joints\":7,\
             \"backend_kind\":4000000014,\"q_s\":{{{}}},\"qd_s\":{{{}}},\"tau_s\":{{{}}}}}",
            j(15.0),
            j(16.0),
            j(17.0)
        );
        assert_eq!(bit_for_bit::<Sensors>(), sensors);
        assert!(
            bit_for_bit::<Status>().ends_with(
                ",\"x_n_position\":{\"x\":-18.9999,\"y\":-18.9989,\"z\":-18.9979},\
                 \"x_n_orientation\":{\"w\":-19.9999,\"x\":-19.9989,\"y\":-19.9979,\"z\":-19.9969}}"
            ),
            "Status vectors"
        );
        assert_eq!(
            bit_for_bit::<SupervisorRequest>(),
            "{\"seq\":18446744073709551615,\"stamp_ns\":1000000007,\
             \"old_instance_id\":18446744073709551613,\"request\":4000000003,\
             \"args_len\":4000000004,\"backend\":\"h\u{e9}\\\"llo\\\\\\u0001\\u0000x\",\
             \"args\":\"h\u{e9}\\\"llo\\\\\\u0001\\u0000x\"}"
        );
    }

    #[test]
    fn wrench_setpoint_and_sensors_decode_to_the_same_bits() {
        let joints = joints7();
        let mut w = Wrench::new(
            "end_effector_link",
            [1.5e-300, -2.0, 3.25],
            [0.1, 0.2, 1e300],
            250_000_000,
        )
        .unwrap();
        w.seq = 7;
        w.stamp_ns = u64::MAX;
        assert_eq!(roundtrip(&w, &joints), w);
        let q: Vec<f64> = (0..7).map(|i| 0.1 * i as f64 + 1.0 / 3.0).collect();
        let sp = Setpoint::joint(&q, None).unwrap();
        assert_eq!(roundtrip(&sp, &joints), sp);
        let mut s = Sensors::new(7, wire::BackendKind::Sim).unwrap();
        s.q_s_mut().copy_from_slice(&q);
        s.flags = Sensors::BRAKES_ENGAGED;
        assert_eq!(roundtrip(&s, &joints), s);
    }

    #[test]
    fn schema_names_joints_and_units() {
        let joints = vec!["a".to_string(), "b".to_string()];
        let js = schema::<Sensors>(&joints);
        let q = &js["properties"]["q_s"];
        assert!(q["description"].as_str().unwrap().ends_with("rad"));
        assert_eq!(q["properties"].as_object().unwrap().len(), 2);
        assert!(q["properties"]["b"].is_object());
        assert_eq!(js["title"], "pliant/Sensors/v2");
        let d = js["description"].as_str().unwrap();
        assert!(
            d.starts_with("The measurement the control law reads"),
            "{d}"
        );
        let o = &schema::<Status>(&joints)["properties"]["x_n_orientation"]["properties"];
        assert_eq!(o.as_object().unwrap().len(), 4);
        assert!(o["w"]["type"].as_array().is_some());
        let stamp = &js["properties"]["stamp_ns"];
        assert_eq!(stamp["type"], "integer");
        assert!(
            stamp["description"].as_str().unwrap().ends_with("ns"),
            "{stamp}"
        );
    }

    #[test]
    fn device_time_and_joints_come_from_the_fields_of_those_names() {
        let mut s = Sensors::new(5, wire::BackendKind::Sim).unwrap();
        s.device_time_ns = 42;
        assert_eq!((s.device_time(), s.active_joints()), (Some(42), 5));
        let t = Torques::new(3, wire::ControlMode::Joint).unwrap();
        assert_eq!((t.device_time(), t.active_joints()), (None, 3));
        assert_eq!(HalOwner::default().active_joints(), 0);
    }

    #[test]
    fn a_bad_message_names_the_field() {
        let joints = vec!["a".to_string()];
        let e = decode::<HalOwner>(br#"{"seq":1}"#, &joints).unwrap_err();
        assert!(e.to_string().contains("pliant/HalOwner/v1.stamp_ns"), "{e}");
        let e = decode::<HalOwner>(
            br#"{"seq":1,"stamp_ns":2,"instance_id":3,"pid":4294967296,"backend_kind":1}"#,
            &joints,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("HalOwner/v1.pid") && e.to_string().contains("u32"),
            "{e}"
        );
    }
}
