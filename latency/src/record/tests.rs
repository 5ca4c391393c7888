//! The unit tests of [`super`].

mod joins {
    use super::super::*;

    const HAL: u64 = 77;

    /// HdrHistogram keeps 3 significant digits: equal within 0.1 %.
    fn near(got: u64, want: u64) {
        assert!(got.abs_diff(want) * 1000 <= want, "{got} vs {want}");
    }

    fn sensors(seq: u64, stamp: u64, last_cmd: u64, arrival: u64) -> Sensors {
        Sensors {
            seq,
            stamp_ns: stamp,
            source_stamp_ns: stamp - 3_000,
            // Readings waited 0.5 µs for the HAL, 1.5 µs transport, 1 µs forward.
            source_ready_ns: stamp - 2_500,
            source_taken_ns: stamp - 1_000,
            hal_instance_id: HAL,
            period_ns: 1_000_000,
            last_command_sensor_seq: last_cmd,
            last_command_arrival_ns: arrival,
            ..Sensors::default()
        }
    }

    /// One lockstep-like cycle k at base time t: sensors at t, taken by the
    /// controller at t + 2 µs, law from t + 5 µs to t + 25 µs, command sent
    /// at t + 27 µs and taken at t + 32 µs, currents at t + 33 µs, taken by
    /// the plant at t + 40 µs, readings at t + 90 µs.
    fn cycle(r: &mut Recorder, k: u64, t: u64, order: u8) {
        let (s, tq, st, c, rd) = samples(k, t);
        if order == 0 {
            r.on_sensors(&s);
            r.on_torques(&tq);
            r.on_status(&st);
            r.on_currents(&c);
            r.on_readings(&rd);
        } else {
            r.on_readings(&rd);
            r.on_status(&st);
            r.on_currents(&c);
            r.on_torques(&tq);
            r.on_sensors(&s);
        }
    }

    /// The five samples of cycle k at base time t.
    fn samples(k: u64, t: u64) -> (Sensors, Torques, Status, Currents, Readings) {
        let prev_arrival = if k > 1 { t - 1_000_000 + 32_000 } else { 0 };
        let s = sensors(k, t, k - 1, prev_arrival);
        let tq = Torques {
            seq: k,
            stamp_ns: t + 25_000,
            sensor_seq: k,
            sensor_stamp_ns: t,
            hal_instance_id: HAL,
            sensor_taken_ns: t + 2_000,
            sent_ns: t + 27_000,
            ..Torques::default()
        };
        let st = Status {
            seq: k,
            stamp_ns: t + 25_000,
            sensor_seq: k,
            hal_instance_id: HAL,
            compute_ns: 20_000,
            commands: k,
            ..Status::default()
        };
        let c = Currents {
            seq: k,
            stamp_ns: t + 33_000,
            hal_instance_id: HAL,
            flags: if k.is_multiple_of(10) {
                Currents::HELD
            } else {
                0
            },
            ..Currents::default()
        };
        let rd = Readings {
            seq: k + 1,
            stamp_ns: t + 90_000,
            currents_seq: k,
            currents_taken_ns: t + 40_000,
            ..Readings::default()
        };
        (s, tq, st, c, rd)
    }

    /// The queues of the other services hold samples of cycles before the
    /// window's first sensors (the tool waited on the sensors alone): they
    /// are left out, and every cycle from the first sensors on counts.
    #[test]
    fn a_window_starts_at_its_first_sensors() {
        let t = |k: u64| 1_000_000_000 + k * 1_000_000;
        let mut r = Recorder::window();
        for k in 8..=10 {
            let (_, tq, st, c, rd) = samples(k, t(k));
            r.on_torques(&tq);
            r.on_status(&st);
            r.on_currents(&c);
            r.on_readings(&rd);
        }
        for k in 11..=20 {
            cycle(&mut r, k, t(k), 0);
        }
        let h = &r.hops;
        assert_eq!(r.seen.sensors_seen, 10);
        // Commands 11..=19 are reported by sensors 12..=20; sensors 11
        // reports cycle 10's, before the window.
        assert_eq!(h.end_to_end.len(), 9);
        assert_eq!(h.hal_to_controller.len(), 10);
        assert_eq!(h.controller_compute.len(), 10);
        assert_eq!(h.hal_to_plant.len(), 10);
    }

    #[test]
    fn joins_every_hop_whatever_the_arrival_order() {
        for order in [0, 1] {
            let mut r = Recorder::new();
            for k in 1..=100 {
                cycle(&mut r, k, 1_000_000_000 + k * 1_000_000, order);
            }
            let h = &r.hops;
            assert_eq!(h.plant_to_hal.len(), 100);
            near(h.plant_to_hal.quantile(0.5), 3_000);
            assert_eq!(h.hal_to_controller.len(), 100);
            near(h.hal_to_controller.quantile(0.5), 5_000);
            near(h.controller_compute.quantile(0.5), 20_000);
            // The arrival of command k is reported by sensors k + 1.
            assert_eq!(h.end_to_end.len(), 99, "order {order}");
            near(h.end_to_end.quantile(0.99), 32_000);
            near(h.controller_to_hal.quantile(0.5), 7_000);
            assert_eq!(h.hal_to_plant.len(), 100);
            near(h.hal_to_plant.quantile(0.5), 57_000);
            // The parts, from the same samples as their whole.
            for (part, n, want) in [
                (&h.hal_tick_wait, 100, 500),
                (&h.plant_to_hal_transport, 100, 1_500),
                (&h.hal_forward, 100, 1_000),
                (&h.hal_to_controller_transport, 99, 2_000),
                (&h.controller_answer, 99, 25_000),
                (&h.controller_to_hal_transport, 99, 5_000),
                (&h.hal_to_plant_transport, 100, 7_000),
                (&h.plant_step, 100, 50_000),
            ] {
                assert_eq!(part.len(), n, "order {order}");
                near(part.quantile(0.5), want);
            }
            assert_eq!(h.cycle_period.len(), 99);
            assert!((h.cycle_period.quantile(0.5) as i64 - 1_000_000).abs() < 1_000);
            assert_eq!(r.seen.held, 10);
            assert_eq!(r.seen.longest_miss_run, 1);
            assert_eq!(r.seen.sensors_seen, 100);
            assert_eq!(r.seen.sensors_lost, 0);
            assert_eq!(r.seen.inverted, 0);
        }
    }

    #[test]
    fn repeats_gaps_idle_statuses_and_miss_runs() {
        let mut r = Recorder::new();
        r.on_sensors(&sensors(1, 10_000, 0, 0));
        // A lockstep repeat of seq 1 with a later stamp: not a new cycle.
        r.on_sensors(&sensors(1, 20_000, 0, 0));
        r.on_sensors(&sensors(4, 30_000, 0, 0));
        assert_eq!(r.seen.sensors_seen, 2);
        assert_eq!(r.seen.sensors_lost, 2);
        assert_eq!(r.hops.cycle_period.len(), 0, "no period across a gap");
        // An idle status (no command, other stamp) matches no torques.
        let t = Torques {
            sensor_seq: 4,
            stamp_ns: 40_000,
            sensor_stamp_ns: 30_000,
            hal_instance_id: HAL,
            ..Torques::default()
        };
        r.on_torques(&t);
        r.on_status(&Status {
            sensor_seq: 4,
            stamp_ns: 99_000,
            hal_instance_id: HAL,
            ..Status::default()
        });
        assert_eq!(r.hops.controller_compute.len(), 0);
        for (seq, held) in [
            (1, true),
            (2, true),
            (3, false),
            (4, true),
            (5, true),
            (6, true),
        ] {
            r.on_currents(&Currents {
                seq,
                hal_instance_id: HAL,
                flags: if held { Currents::HELD } else { 0 },
                ..Currents::default()
            });
        }
        assert_eq!(r.seen.held, 5);
        assert_eq!(r.seen.longest_miss_run, 3);
        // A new HAL instance restarts the seq bookkeeping.
        let mut s = sensors(1, 50_000, 0, 0);
        s.hal_instance_id = HAL + 1;
        r.on_sensors(&s);
        assert_eq!(r.seen.hal_switches, 1);
        assert_eq!(r.seen.sensor_seq_first, Some(1));
    }
}

mod split {
    use super::super::*;

    /// Readings published after the HAL started reading (lockstep): no
    /// tick wait, transport from the publish; published before (real time,
    /// the HAL asleep until its tick): the wait until the tick, transport
    /// from there. Either way the parts add up to the publish-to-publish hop.
    #[test]
    fn tick_wait_is_what_the_readings_waited_for_the_hal() {
        for (ready, wait, transport) in [(500, 0, 4_000), (900_000, 899_000, 3_000)] {
            let mut r = Recorder::new();
            r.on_sensors(&Sensors {
                seq: 1,
                source_stamp_ns: 1_000,
                source_ready_ns: ready,
                source_taken_ns: 1_000 + wait + transport,
                stamp_ns: 1_000 + wait + transport + 2_000,
                hal_instance_id: 5,
                ..Sensors::default()
            });
            let h = &r.hops;
            assert_eq!(h.hal_tick_wait.len(), 1);
            assert!(h.hal_tick_wait.quantile(0.5).abs_diff(wait) <= wait / 1000);
            assert!(h.plant_to_hal_transport.quantile(0.5).abs_diff(transport) <= transport / 1000);
            assert!(h.hal_forward.quantile(0.5).abs_diff(2_000) <= 2);
            assert_eq!(r.seen.inverted, 0);
        }
    }

    /// A sample with a missing or out-of-order stamp records none of the
    /// parts nor the whole (counts stay equal) and is counted.
    #[test]
    fn out_of_order_or_missing_stamps_record_nothing() {
        let mut r = Recorder::new();
        r.on_sensors(&Sensors {
            seq: 1,
            source_stamp_ns: 1_000,
            source_ready_ns: 0,
            source_taken_ns: 2_000,
            stamp_ns: 3_000,
            hal_instance_id: 5,
            ..Sensors::default()
        });
        r.on_currents(&Currents {
            seq: 1,
            stamp_ns: 10_000,
            hal_instance_id: 5,
            ..Currents::default()
        });
        r.on_readings(&Readings {
            seq: 2,
            currents_seq: 1,
            currents_taken_ns: 9_000,
            stamp_ns: 20_000,
            ..Readings::default()
        });
        let h = &r.hops;
        assert!(h.plant_to_hal.is_empty() && h.hal_tick_wait.is_empty());
        assert!(h.hal_to_plant.is_empty() && h.plant_step.is_empty());
        assert_eq!(r.seen.inverted, 2);
    }
}

mod gaps {
    use super::super::gap;

    #[test]
    fn counts_forward_gaps_only() {
        let mut last = 0;
        assert_eq!(gap(&mut last, 5), 0, "the first seq is no gap");
        assert_eq!(gap(&mut last, 6), 0);
        assert_eq!(gap(&mut last, 6), 0, "a repeat");
        assert_eq!(gap(&mut last, 9), 2);
        assert_eq!(gap(&mut last, 4), 0, "an old sample");
        assert_eq!(last, 9);
    }
}
