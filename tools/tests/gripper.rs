//! `pliant gripper` against the emulated Franka Hand of `pliant
//! franka-emulator` (its own process, an ephemeral hand port): homing,
//! move, a grasp that closes on the object and one that does not, a
//! refused width, the state; each answer one JSON line. Franka's own
//! libfranka `Gripper` is run against the same hand by
//! `python/tests/test_franka.py`.

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};

/// Kills the emulator even when an assertion fails.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Runs `pliant gripper ARGS` at `hand`: exit code and the JSON answer.
fn gripper(hand: SocketAddr, args: &[&str]) -> (i32, serde_json::Value, String) {
    let mut all = vec!["gripper".to_string()];
    all.extend(args.iter().map(|s| s.to_string()));
    all.extend([
        "--address".into(),
        hand.ip().to_string(),
        "--port".into(),
        hand.port().to_string(),
    ]);
    let out = Command::new(env!("CARGO_BIN_EXE_pliant"))
        .args(&all)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let json = stdout
        .lines()
        .last()
        .and_then(|l| serde_json::from_str(l).ok())
        .unwrap_or(serde_json::Value::Null);
    (out.status.code().unwrap_or(-1), json, stderr)
}

#[test]
fn the_gripper_command_drives_the_emulated_hand() {
    let child = Command::new(env!("CARGO_BIN_EXE_pliant"))
        .args([
            "franka-emulator",
            "--port",
            "0",
            "--gripper-port",
            "0",
            "--object-width",
            "0.03",
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut emu = Guard(child);
    let mut stderr = BufReader::new(emu.0.stderr.take().unwrap());
    // "franka-emulator: hand tcp 127.0.0.1:P (…)"
    let hand: SocketAddr = loop {
        let mut line = String::new();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "emulator ended");
        if let Some(rest) = line.strip_prefix("franka-emulator: hand tcp ") {
            break rest.split_whitespace().next().unwrap().parse().unwrap();
        }
    };
    let (code, j, err) = gripper(hand, &["homing"]);
    assert_eq!(code, 0, "{j} {err}");
    assert_eq!(j["status"], "success", "{j}");
    assert_eq!(j["max_width_m"], 0.08, "{j}");
    let (code, j, err) = gripper(hand, &["move", "0.05", "--speed", "0.1"]);
    assert_eq!((code, &j["status"]), (0, &"success".into()), "{j} {err}");
    assert!((j["width_m"].as_f64().unwrap() - 0.05).abs() < 1e-9, "{j}");
    assert!(j["reply_s"].as_f64().unwrap() > 0.0, "{j}");
    // Closing on the 3 cm object: held.
    let (code, j, err) = gripper(hand, &["grasp", "0.03", "--force", "20"]);
    assert_eq!((code, &j["status"]), (0, &"success".into()), "{j} {err}");
    assert_eq!(j["is_grasped"], true, "{j}");
    let (code, j, _) = gripper(hand, &["state"]);
    assert_eq!(code, 0);
    assert_eq!(j["is_grasped"], true, "{j}");
    assert!((j["width_m"].as_f64().unwrap() - 0.03).abs() < 1e-9, "{j}");
    // Expecting 1 cm, the fingers stop on the 3 cm object: not grasped, exit 2.
    let (code, j, err) = gripper(hand, &["grasp", "0.01", "--force", "20"]);
    assert_eq!(
        (code, &j["status"]),
        (2, &"unsuccessful".into()),
        "{j} {err}"
    );
    assert_eq!(j["is_grasped"], false, "{j}");
    // Refused before anything is sent, naming the value and the range.
    let (code, _, err) = gripper(hand, &["move", "0.2"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("WIDTH 0.2 m: accepted 0 ..= 0.08 m"), "{err}");
    let (code, _, err) = gripper(hand, &["grasp", "0.02", "--force", "500"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("--force 500 N: accepted 0 < F <= 140 N"),
        "{err}"
    );
    let (code, j, _) = gripper(hand, &["stop"]);
    assert_eq!((code, &j["status"]), (0, &"success".into()), "{j}");
}
