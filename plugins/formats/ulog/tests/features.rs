//! Every ULog message kind lands where the crate docs say, on a synthetic log whose contents
//! are known exactly.
#![allow(clippy::unwrap_used)]

mod common;

use common::Writer;
use sysid_core::{Decoder, Times};
use sysid_format_ulog::{UlogDecoder, decode_bytes};

fn record(ts: u64, rest: &[u8]) -> Vec<u8> {
    let mut r = ts.to_le_bytes().to_vec();
    r.extend_from_slice(rest);
    r
}

fn synthetic() -> Vec<u8> {
    let mut w = Writer::new(500_000);
    w.flags(0, [0; 3])
        .format("vehicle_status:uint64_t timestamp;uint8_t nav_state;uint8_t[7] _padding0;")
        .format("sensor_gps:uint64_t timestamp;uint64_t time_utc_usec;char[4] tag;bool fix;")
        .info("char[3] sys_name", b"PX4")
        .info("char[8] ver_hw", b"PX4_SITL")
        .info("char[12] sys_uuid", b"0035002B3434")
        .info("uint32_t ver_sw_release", &17_760_256u32.to_le_bytes())
        .multi_info(false, "char[10] boot_console_output", b"NuttShell ")
        .multi_info(true, "char[10] boot_console_output", b"ready")
        .multi_info(false, "char[4] excluded", b"a")
        .multi_info(false, "char[4] excluded", b"b")
        .param_f32("MC_ROLL_P", 6.5)
        .param_i32("SYS_AUTOSTART", 4001)
        .default_param_i32(0b11, "SYS_AUTOSTART", 0)
        .default_param_i32(0b10, "COM_ARM", 1)
        .subscribe(0, 0, "vehicle_status")
        .subscribe(0, 1, "sensor_gps")
        .logged(b'6', 1_000_000, "[commander] Takeoff detected")
        .tagged(b'4', 7, 1_100_000, "low battery");
    let modes = [
        (1_000_000u64, 2u8),
        (2_000_000, 2),
        (3_000_000, 17),
        (4_000_000, 6),
    ];
    for (ts, nav) in modes {
        w.data(0, &record(ts, &[nav]));
    }
    w.data(
        1,
        &record(
            1_500_000,
            &[&0u64.to_le_bytes()[..], b"abcd", &[0]].concat(),
        ),
    );
    let utc = 1_710_773_351_000_000u64; // 1 s after the start below
    w.data(
        1,
        &record(1_600_000, &[&utc.to_le_bytes()[..], b"abcd", &[1]].concat()),
    );
    w.dropout(40).param_f32("MC_ROLL_P", 7.0).dropout(2);
    w.data(0, &record(5_000_000, &[6]));
    w.bytes
}

#[test]
fn metadata_collects_info_parameters_messages_and_modes() {
    let log = decode_bytes(&synthetic()).unwrap();
    let md = &log.metadata;
    assert_eq!(log.format, "ulog");
    assert_eq!(md.info["sys_name"], "PX4");
    assert_eq!(md.info["ver_hw"], "PX4_SITL");
    assert_eq!(md.info["ver_sw_release"], "17760256");
    assert_eq!(md.vehicle.as_deref(), Some("0035002B3434"));
    assert_eq!(md.info["boot_console_output"], "NuttShell ready");
    assert_eq!(md.info["excluded[0]"], "a");
    assert_eq!(md.info["excluded[1]"], "b");
    assert_eq!(md.parameters["MC_ROLL_P"], 7.0, "the latest value wins");
    assert_eq!(md.parameters["SYS_AUTOSTART"], 4001.0);
    assert_eq!(md.info["param_changes"], "1");
    assert_eq!(md.info["param_default.system.SYS_AUTOSTART"], "0");
    assert_eq!(md.info["param_default.current_setup.SYS_AUTOSTART"], "0");
    assert_eq!(md.info["param_default.current_setup.COM_ARM"], "1");
    assert!(!md.info.contains_key("param_default.system.COM_ARM"));

    assert_eq!(md.messages.len(), 2);
    assert_eq!(md.messages[0].level.as_deref(), Some("INFO"));
    assert_eq!(md.messages[0].time, 1.0);
    assert_eq!(md.messages[0].text, "[commander] Takeoff detected");
    assert_eq!(md.messages[1].level.as_deref(), Some("WARNING"));
    assert_eq!(md.messages[1].text, "[tag 7] low battery");

    let modes: Vec<(&str, f64, f64)> = md
        .modes
        .iter()
        .map(|m| (m.mode.as_str(), m.start, m.end))
        .collect();
    assert_eq!(
        modes,
        [
            ("POSCTL", 1.0, 3.0),
            ("AUTO_TAKEOFF", 3.0, 4.0),
            ("6", 4.0, 5.0)
        ]
    );
    // 1_710_773_351 s UTC at t = 1.6 s after boot; the log starts at 0.5 s.
    assert_eq!(
        md.start_time.as_deref(),
        Some("2024-03-18T14:49:09.900000Z")
    );
}

#[test]
fn channels_skip_padding_chars_and_the_time_stamp() {
    let log = decode_bytes(&synthetic()).unwrap();
    let names: Vec<&str> = log.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "vehicle_status[0]/nav_state",
            "sensor_gps[0]/time_utc_usec",
            "sensor_gps[0]/fix"
        ]
    );
    let nav = log.channel("vehicle_status/nav_state").unwrap();
    assert_eq!(nav.time, [1.0, 2.0, 3.0, 4.0, 5.0]);
    assert_eq!(nav.values, [2.0, 2.0, 17.0, 6.0, 6.0]);
    assert!(nav.unit.is_none());
    // The fields of one topic instance share its time vector; other topics have their own.
    let utc = &log.channels[1].time;
    assert_eq!(*utc, [1.5, 1.6]);
    assert!(Times::ptr_eq(utc, &log.channels[2].time));
    assert!(!Times::ptr_eq(utc, &nav.time));
}

#[test]
fn dropouts_are_one_warning_with_count_total_and_times() {
    let log = decode_bytes(&synthetic()).unwrap();
    assert_eq!(
        log.warnings,
        [
            "2 logging dropout(s) totalling 42 ms (40 ms at t = 4.000 s, 2 ms at t = 4.000 s): the \
          logger lost messages of every topic there, so those stretches are gaps in the data"
        ]
    );
}

#[test]
fn the_decoder_sniffs_the_magic_and_reads_any_reader() {
    let d = sysid_format_ulog::decoder();
    assert_eq!(d.id(), "ulog");
    let bytes = synthetic();
    assert!(d.sniff(&bytes[..64]));
    assert!(!d.sniff(b"ULog\x01\x12"));
    assert!(!d.sniff(b"timestamp,x\n"));
    // A reader that gives one byte per call decodes the same log.
    struct OneByte<'a>(&'a [u8]);
    impl std::io::Read for OneByte<'_> {
        fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
            match (self.0.split_first(), out.first_mut()) {
                (Some((b, rest)), Some(o)) => {
                    *o = *b;
                    self.0 = rest;
                    Ok(1)
                }
                _ => Ok(0),
            }
        }
    }
    let slow = UlogDecoder
        .decode(&mut OneByte(&bytes), &Default::default())
        .unwrap();
    assert_eq!(slow, decode_bytes(&bytes).unwrap());
}

#[test]
fn channels_come_in_subscription_order_whatever_the_size_of_each_topic() {
    // Topics are cut into columns largest first (to reuse memory); the channels must still
    // come in the order the log subscribed the topics, fields in definition order.
    let mut w = Writer::new(0);
    w.format("small:uint64_t timestamp;float a;float b;")
        .format("big:uint64_t timestamp;double c;int16_t d;")
        .format("mid:uint64_t timestamp;uint8_t e;")
        .subscribe(0, 0, "small")
        .subscribe(0, 1, "big")
        .subscribe(0, 2, "mid")
        .subscribe(1, 3, "small");
    for k in 0..5000u64 {
        w.data(
            1,
            &record(k, &[&(k as f64).to_le_bytes()[..], &[1, 0]].concat()),
        );
        if k % 10 == 0 {
            w.data(2, &record(k, &[7]));
        }
        if k % 1000 == 0 {
            w.data(0, &record(k, &[0; 8]));
            w.data(3, &record(k, &[0; 8]));
        }
    }
    let log = decode_bytes(&w.bytes).unwrap();
    let names: Vec<&str> = log.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "small[0]/a",
            "small[0]/b",
            "big[0]/c",
            "big[0]/d",
            "mid[0]/e",
            "small[1]/a",
            "small[1]/b"
        ]
    );
    let lens: Vec<usize> = log.channels.iter().map(|c| c.len()).collect();
    assert_eq!(lens, [5, 5, 5000, 5000, 500, 5, 5]);
    let c = &log.channels[2];
    assert_eq!(c.values[4321], 4321.0);
    assert_eq!(c.time[4321], 4321e-6);
}
