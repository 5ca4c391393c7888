//! The Kortex 1 kHz path allocates nothing once its buffers exist: decode
//! the feedback datagram, build the next command from it, encode the
//! request datagram (and the emulator's mirror of it), counted by a global
//! allocator after one warm-up cycle.

use hal::Actuators;
use hal_kortex::messages::{ActuatorFeedback, BaseFeedback, Command, Empty, Feedback};
use hal_kortex::{
    HeaderInfo, RefreshBuilder, TcpFramer, decode_frame, decode_payload, encode_frame,
    encode_tcp_frame, rpc,
};

/// Everything one side of the link keeps between cycles.
struct Link {
    builder: RefreshBuilder,
    feedback: Feedback,
    command: Command,
    tx: Vec<u8>,
    rx: Vec<u8>,
    framer: TcpFramer,
}

/// One cycle: the robot's feedback datagram is decoded, the command is
/// built and encoded, the "robot" decodes it and answers.
fn cycle(l: &mut Link, tau: &[f64], message_id: u16) {
    // Client: decode the feedback datagram in l.rx.
    let (info, payload) = decode_frame(&l.rx).unwrap();
    assert_eq!(info.rpc, rpc::REFRESH);
    decode_payload(payload, "BaseCyclic.Feedback", &mut l.feedback).unwrap();
    // Client: build and encode the command.
    let cmd = l.builder.torque(&l.feedback, tau).unwrap();
    l.tx.clear();
    encode_frame(
        &HeaderInfo::request(rpc::REFRESH, 1, message_id, 0),
        cmd,
        &mut l.tx,
    )
    .unwrap();
    // Robot: decode the command, move the joints a little, answer.
    let (req, payload) = decode_frame(&l.tx).unwrap();
    decode_payload(payload, "BaseCyclic.Command", &mut l.command).unwrap();
    l.feedback.frame_id = l.command.frame_id;
    for (f, c) in l.feedback.actuators.iter_mut().zip(&l.command.actuators) {
        f.position = (c.position + 0.001 * c.torque_joint).rem_euclid(360.0);
        f.command_id = c.command_id;
    }
    l.rx.clear();
    encode_frame(&req.response(), &l.feedback, &mut l.rx).unwrap();
    // A TCP keep-alive through the framer as well.
    l.tx.clear();
    encode_tcp_frame(
        &HeaderInfo::request(rpc::KEEP_ALIVE, 1, message_id, 0),
        &Empty {},
        &mut l.tx,
    )
    .unwrap();
    l.framer.push(&l.tx);
    assert!(l.framer.next_frame().unwrap().is_some());
}

#[test]
fn refresh_cycle_allocates_nothing() {
    let n = 7;
    let feedback = Feedback {
        frame_id: 0,
        base: Some(BaseFeedback {
            arm_voltage: 24.0,
            ..Default::default()
        }),
        actuators: vec![
            ActuatorFeedback {
                position: 10.0,
                voltage: 24.0,
                ..Default::default()
            };
            n
        ],
    };
    let mut l = Link {
        builder: RefreshBuilder::new(Actuators::gen3()),
        feedback: Feedback::default(),
        command: Command::default(),
        tx: Vec::with_capacity(1024),
        rx: Vec::with_capacity(1024),
        framer: TcpFramer::new(1024),
    };
    encode_frame(
        &HeaderInfo::request(rpc::REFRESH, 1, 0, 0).response(),
        &feedback,
        &mut l.rx,
    )
    .unwrap();
    let tau = [1.0, -2.0, 0.5, 0.0, 0.3, -0.1, 0.05];
    cycle(&mut l, &tau, 0); // warm-up: Frame payload and message Vecs grow here

    let (allocations, ()) = alloc_count::count(|| {
        for k in 1..1000u16 {
            cycle(&mut l, &tau, k);
        }
    });
    assert_eq!(allocations, 0);
    // The loop really ran: 999 more commands were built.
    assert_eq!(l.builder.frame_id(), 1000);
}
