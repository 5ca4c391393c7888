//! The unit tests of [`super`].

use super::*;

#[test]
fn schedule_alternates_and_splits_the_iterations() {
    let s = schedule(10, true);
    assert_eq!(s.iter().filter(|p| !p.record).count(), 2);
    for mode in [Mode::Event, Mode::BusyPoll, Mode::Paced] {
        for t in [Transport::Pliant, Transport::Raw] {
            let n: u64 = s
                .iter()
                .filter(|p| p.record && p.mode == mode && p.transport == t)
                .map(|p| p.count)
                .sum();
            assert_eq!(n, 10, "{mode:?} {t:?}");
        }
    }
    let firsts: Vec<_> = s
        .iter()
        .filter(|p| p.record && p.mode == Mode::Event)
        .map(|p| p.transport)
        .collect();
    assert_eq!(firsts[0], Transport::Pliant);
    assert_eq!(firsts[2], Transport::Raw, "round 2 starts with raw");
    assert!(!schedule(10, false).iter().any(|p| p.mode == Mode::BusyPoll));
}

#[test]
fn echo_arguments_carry_every_option() {
    let o = BenchOptions {
        iterations: 5,
        fifo: Some(10),
        pin: Some(0),
        mlock: true,
    };
    let a = o.echo_args("pfx_").join(" ");
    assert_eq!(
        a,
        "latency echo --prefix pfx_ --iterations 5 --fifo 10 --pin 0 --mlock"
    );
}
