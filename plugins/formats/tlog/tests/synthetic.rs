//! Logs built with the `mavlink` crate's serializer: channel names, times, MAVLink 1 and 2,
//! several sources, metadata, enum values newer than the dialect, signed frames, detection.

#![allow(clippy::unwrap_used)]

mod common;

use common::{
    T0, attitude, copter_heartbeat, gcs_heartbeat, heartbeat, param_value, record, recrc,
    small_log, statustext,
};
use mavlink::dialects::ardupilotmega::{
    ATTITUDE_QUATERNION_DATA, GPS_RTCM_DATA_DATA, MavAutopilot, MavMessage, MavParamType,
    MavSeverity, MavType,
};
use sysid_core::DecodeOptions;
use sysid_format_tlog::{DecodedTlog, TlogDecoder, decoder, sniff};

const REFERENCE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/reference.tlog");
const ULOG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../tests/fixtures/logs/px4/sample_log_small.ulg"
);
const DATAFLASH: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../tests/fixtures/logs/ardupilot/log171.bin"
);
const MCAP: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../tests/fixtures/logs/mcap/rosbag2_talker.mcap"
);

fn ok(bytes: &[u8]) -> DecodedTlog {
    TlogDecoder.decode_log(&mut &bytes[..]).unwrap()
}

fn values(d: &DecodedTlog, name: &str) -> Vec<f64> {
    d.log
        .channel(name)
        .unwrap_or_else(|| panic!("no channel {name}"))
        .values
        .clone()
}

#[test]
fn channels_are_named_message_slash_field_as_the_xml_spells_them() {
    let d = ok(&small_log(true));
    for name in [
        "ATTITUDE/roll",
        "ATTITUDE/time_boot_ms",
        "RAW_IMU/xacc",
        "RAW_IMU/temperature",
        "SERVO_OUTPUT_RAW/servo1_raw",
        "SERVO_OUTPUT_RAW/servo9_raw",
        "HEARTBEAT/type",
        "HEARTBEAT/custom_mode",
    ] {
        assert!(d.log.channel(name).is_some(), "{name}");
    }
    assert!(
        d.log.channel("STATUSTEXT/severity").is_none(),
        "metadata, not a channel"
    );
    assert!(d.log.channel("PARAM_VALUE/param_value").is_none());
    assert_eq!(
        values(&d, "HEARTBEAT/type"),
        [2.0; 10],
        "MAV_TYPE_QUADROTOR as a number"
    );
    assert_eq!(values(&d, "RAW_IMU/xacc")[3], 60.0);
    let roll = values(&d, "ATTITUDE/roll");
    assert_eq!(roll.len(), 40);
    assert_eq!(roll[7], f64::from(0.07f32));
}

#[test]
fn time_is_the_tlog_stamp_in_seconds_from_the_first_record() {
    let d = ok(&small_log(true));
    let c = d.log.channel("ATTITUDE/roll").unwrap();
    // common::small_log: ATTITUDE k is stamped T0 + 1000 + 40 000 k µs, the first record T0.
    for (k, t) in c.time.iter().enumerate() {
        let want = (1000 + 40_000 * k as u64) as f64 / 1e6;
        assert!((t - want).abs() < 1e-12, "{k}: {t} vs {want}");
    }
    // The message's own boot time stays a channel.
    assert_eq!(values(&d, "ATTITUDE/time_boot_ms")[2], 80.0);
    assert_eq!(
        d.log.metadata.start_time.as_deref(),
        Some("2024-05-01T12:00:00.000000Z")
    );
    // The origin is kept exactly: integer nanoseconds and RFC 3339.
    assert_eq!(
        d.log.metadata.origin.as_deref(),
        Some("2024-05-01T12:00:00.000000000Z")
    );
    assert_eq!(d.log.metadata.origin_ns, Some(1_714_564_800_000_000_000));
}

#[test]
fn channels_count_from_the_first_stamp_so_any_epoch_gives_them_bit_for_bit() {
    // A tlog is stamped in Unix microseconds (never near zero): 2001 and 2023 give the same.
    let log = |t0: u64| {
        let mut bytes = Vec::new();
        for k in 0..500u64 {
            let roll = (k as f32 * 0.37).sin();
            bytes.extend(record(
                t0 + k * 10_000,
                true,
                1,
                1,
                k as u8,
                &attitude(k as u32 * 10, roll, 0.0, 0.0),
            ));
        }
        ok(&bytes).log
    };
    let (near, epoch) = (log(978_307_200_000_000), log(1_700_000_000_000_000));
    let (a, b) = (
        near.channel("ATTITUDE/roll").unwrap(),
        epoch.channel("ATTITUDE/roll").unwrap(),
    );
    assert_eq!(a.time, b.time);
    assert_eq!(a.values, b.values);
    assert_eq!(b.median_period(), Some(0.01));
    assert_eq!(
        epoch.metadata.origin.as_deref(),
        Some("2023-11-14T22:13:20.000000000Z")
    );
}

/// Extension fields of the messages in `common::small_log`.
const V2_EXTENSIONS: [&str; 10] = [
    "RAW_IMU/id",
    "RAW_IMU/temperature",
    "SERVO_OUTPUT_RAW/servo9_raw",
    "SERVO_OUTPUT_RAW/servo10_raw",
    "SERVO_OUTPUT_RAW/servo11_raw",
    "SERVO_OUTPUT_RAW/servo12_raw",
    "SERVO_OUTPUT_RAW/servo13_raw",
    "SERVO_OUTPUT_RAW/servo14_raw",
    "SERVO_OUTPUT_RAW/servo15_raw",
    "SERVO_OUTPUT_RAW/servo16_raw",
];

#[test]
fn mavlink_1_and_2_frames_give_the_same_channels_but_for_the_v2_extensions() {
    let v1 = ok(&small_log(false));
    let v2 = ok(&small_log(true));
    assert_eq!(v1.log.metadata.info["mavlink"], "1");
    assert_eq!(v2.log.metadata.info["mavlink"], "2");
    let names = |d: &DecodedTlog| {
        d.log
            .channels
            .iter()
            .map(|c| c.name.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(names(&v1), names(&v2));
    for (a, b) in v1.log.channels.iter().zip(&v2.log.channels) {
        assert_eq!(a.time, b.time, "{}", a.name);
        if !V2_EXTENSIONS.contains(&a.name.as_str()) {
            assert_eq!(a.values, b.values, "{}", a.name);
        }
    }
    // MAVLink 1 has no room for the extension fields: they read as zero, as pymavlink's.
    for name in V2_EXTENSIONS {
        assert!(values(&v1, name).iter().all(|&v| v == 0.0), "{name}");
    }
    assert_eq!(values(&v2, "RAW_IMU/temperature")[0], 4500.0);
    assert_eq!(values(&v2, "SERVO_OUTPUT_RAW/servo9_raw")[0], 1108.0);
    assert_eq!(v1.log.metadata, v2.log.metadata.clone().with_mavlink("1"));
}

trait WithMavlink {
    fn with_mavlink(self, v: &str) -> Self;
}

impl WithMavlink for sysid_core::Metadata {
    fn with_mavlink(mut self, v: &str) -> Self {
        self.info.insert("mavlink".into(), v.into());
        self
    }
}

#[test]
fn metadata_holds_texts_parameters_modes_and_identity() {
    let d = ok(&small_log(true));
    let m = &d.log.metadata;
    assert_eq!(m.vehicle.as_deref(), Some("mavlink-sysid-1"));
    assert_eq!(m.info["autopilot"], "MAV_AUTOPILOT_ARDUPILOTMEGA");
    assert_eq!(m.info["mav_type"], "MAV_TYPE_QUADROTOR");
    assert_eq!(m.parameters.len(), 2);
    assert_eq!(m.parameters["ATC_RAT_RLL_P"], f64::from(0.135f32));
    assert_eq!(m.parameters["SYSID_THISMAV"], 1.0);
    let texts: Vec<(&str, &str)> = m
        .messages
        .iter()
        .map(|t| (t.level.as_deref().unwrap(), t.text.as_str()))
        .collect();
    assert_eq!(
        texts,
        [
            ("INFO", "ArduCopter V4.6.2"),
            ("WARNING", "Crash: Disarming")
        ]
    );
    // Heartbeats at T0 + 1000 + 160 000 j - 500 µs; LOITER from j = 5.
    let modes: Vec<(&str, f64, f64)> = m
        .modes
        .iter()
        .map(|s| (s.mode.as_str(), s.start, s.end))
        .collect();
    let last = d.log.span().unwrap().1;
    assert_eq!(modes.len(), 2);
    assert_eq!(modes[0].0, "STABILIZE");
    assert!((modes[0].1 - 0.0005).abs() < 1e-12 && (modes[0].2 - 0.8005).abs() < 1e-12);
    assert_eq!(modes[1].0, "LOITER");
    assert!((modes[1].1 - 0.8005).abs() < 1e-12 && modes[1].2 == last);
}

#[test]
fn other_sources_keep_their_channels_under_sysid_and_compid() {
    let mut log = record(T0, true, 255, 190, 0, &gcs_heartbeat());
    log.extend(record(T0 + 10, true, 2, 1, 0, &copter_heartbeat(5)));
    log.extend(record(T0 + 20, true, 1, 1, 0, &copter_heartbeat(0)));
    log.extend(record(T0 + 30, true, 1, 1, 1, &attitude(1, 0.1, 0.0, 0.0)));
    log.extend(record(T0 + 40, true, 2, 1, 1, &attitude(1, 0.2, 0.0, 0.0)));
    log.extend(record(
        T0 + 50,
        true,
        255,
        190,
        1,
        &statustext(MavSeverity::MAV_SEVERITY_INFO, "from the GCS", 0, 0),
    ));
    let d = ok(&log);
    // The first autopilot HEARTBEAT is system 2's: it is the vehicle.
    assert_eq!(d.vehicle, Some((2, 1)));
    assert_eq!(values(&d, "ATTITUDE/roll"), [f64::from(0.2f32)]);
    assert_eq!(values(&d, "ATTITUDE[1:1]/roll"), [f64::from(0.1f32)]);
    assert_eq!(values(&d, "HEARTBEAT[255:190]/type"), [6.0]);
    assert_eq!(d.log.metadata.info["sysid"], "2");
    assert_eq!(d.log.metadata.vehicle.as_deref(), Some("mavlink-sysid-2"));
    assert!(
        d.log.metadata.messages.is_empty(),
        "the GCS's text is not the vehicle's"
    );
    assert_eq!(d.log.metadata.modes[0].mode, "LOITER");
    assert!(d.log.warnings.is_empty(), "{:?}", d.log.warnings);
}

#[test]
fn arrays_become_one_channel_per_element_and_byte_payloads_none() {
    let q = MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
        q1: 1.0,
        repr_offset_q: [0.5, 0.25, 0.125, 0.0625],
        ..Default::default()
    });
    let rtcm = MavMessage::GPS_RTCM_DATA(GPS_RTCM_DATA_DATA {
        flags: 3,
        len: 180,
        data: [7; 180],
    });
    let mut log = record(T0, true, 1, 1, 0, &copter_heartbeat(0));
    log.extend(record(T0 + 1, true, 1, 1, 1, &q));
    log.extend(record(T0 + 2, true, 1, 1, 2, &rtcm));
    let d = ok(&log);
    assert_eq!(values(&d, "ATTITUDE_QUATERNION/repr_offset_q[2]"), [0.125]);
    assert_eq!(values(&d, "ATTITUDE_QUATERNION/q1"), [1.0]);
    assert_eq!(values(&d, "GPS_RTCM_DATA/len"), [180.0]);
    assert!(
        !d.log
            .channels
            .iter()
            .any(|c| c.name.starts_with("GPS_RTCM_DATA/data"))
    );
}

#[test]
fn an_enum_value_newer_than_the_dialect_is_kept_as_its_number() {
    // HEARTBEAT type 250 is no MAV_TYPE: the crate's typed decode refuses the message.
    let mut r = record(T0, true, 1, 1, 0, &copter_heartbeat(4));
    r[8 + 10 + 4] = 250;
    let r = recrc(r, 50);
    let payload = &r[18..18 + usize::from(r[9])];
    assert!(
        <MavMessage as mavlink::Message>::parse(mavlink::MavlinkVersion::V2, 0, payload).is_err()
    );
    let d = ok(&r);
    assert_eq!(values(&d, "HEARTBEAT/type"), [250.0]);
    assert_eq!(values(&d, "HEARTBEAT/custom_mode"), [4.0]);
    assert_eq!(d.log.metadata.info["mav_type"], "250");
    assert_eq!(
        d.log.metadata.modes[0].mode, "4",
        "not a copter type: the number"
    );
}

#[test]
fn px4_integer_parameters_are_read_back_from_their_bytes() {
    let px4 = heartbeat(
        MavType::MAV_TYPE_QUADROTOR,
        MavAutopilot::MAV_AUTOPILOT_PX4,
        0,
    );
    let mut log = record(T0, true, 1, 1, 0, &px4);
    let bytewise = f32::from_bits(123_456);
    log.extend(record(
        T0 + 1,
        true,
        1,
        1,
        1,
        &param_value(
            "SYS_AUTOSTART",
            bytewise,
            MavParamType::MAV_PARAM_TYPE_INT32,
        ),
    ));
    log.extend(record(
        T0 + 2,
        true,
        1,
        1,
        2,
        &param_value("MC_ROLL_P", 6.5, MavParamType::MAV_PARAM_TYPE_REAL32),
    ));
    let d = ok(&log);
    assert_eq!(d.log.metadata.parameters["SYS_AUTOSTART"], 123_456.0);
    assert_eq!(d.log.metadata.parameters["MC_ROLL_P"], 6.5);
    assert_eq!(d.log.metadata.info["autopilot"], "MAV_AUTOPILOT_PX4");
}

#[test]
fn a_signed_mavlink_2_frame_is_read_past_its_signature() {
    let mut signed = record(T0 + 1, true, 1, 1, 1, &attitude(5, 0.3, 0.0, 0.0));
    signed[10] = 0x01; // incompatibility flags: signed
    let mut signed = recrc(signed, 39);
    signed.extend([0xAA; 13]);
    let mut log = record(T0, true, 1, 1, 0, &copter_heartbeat(0));
    log.extend(signed);
    log.extend(record(T0 + 2, true, 1, 1, 2, &attitude(6, 0.4, 0.0, 0.0)));
    let d = ok(&log);
    assert_eq!(
        values(&d, "ATTITUDE/roll"),
        [f64::from(0.3f32), f64::from(0.4f32)]
    );
    assert!(d.log.warnings.is_empty(), "{:?}", d.log.warnings);
}

#[test]
fn repeated_time_stamps_are_kept_and_named_in_one_warning() {
    let mut log = record(T0, true, 1, 1, 0, &copter_heartbeat(0));
    log.extend(record(T0 + 5, true, 1, 1, 1, &attitude(1, 0.1, 0.0, 0.0)));
    log.extend(record(T0 + 5, true, 1, 1, 2, &attitude(2, 0.2, 0.0, 0.0)));
    let d = ok(&log);
    assert_eq!(values(&d, "ATTITUDE/roll").len(), 2);
    assert_eq!(d.log.warnings.len(), 1, "{:?}", d.log.warnings);
    assert!(
        d.log.warnings[0].contains("do not increase")
            && d.log.warnings[0].contains("ATTITUDE (1 times)"),
        "{}",
        d.log.warnings[0]
    );
}

#[test]
fn a_log_of_ground_station_messages_only_has_no_vehicle() {
    let mut log = record(T0, false, 255, 190, 0, &gcs_heartbeat());
    log.extend(record(T0 + 1_000_000, false, 255, 190, 1, &gcs_heartbeat()));
    let d = ok(&log);
    assert_eq!(d.vehicle, None);
    assert_eq!(values(&d, "HEARTBEAT[255:190]/type"), [6.0, 6.0]);
    assert!(
        d.log.warnings[0].starts_with("no vehicle"),
        "{:?}",
        d.log.warnings
    );
    assert_eq!(d.log.metadata.vehicle, None);
}

#[test]
fn sniff_accepts_tlogs_and_refuses_other_formats() {
    let head = |v: &[u8]| v[..v.len().min(4096)].to_vec();
    assert!(sniff(&head(&small_log(true))));
    assert!(sniff(&head(&small_log(false))));
    let reference = std::fs::read(REFERENCE).unwrap();
    assert!(sniff(&reference[..4096]));
    // A file of one record is all there is: its head is the whole file.
    assert!(sniff(&record(T0, true, 1, 1, 0, &copter_heartbeat(0))));
    for path in [ULOG, DATAFLASH, MCAP] {
        let bytes = std::fs::read(path).unwrap();
        assert!(!sniff(&head(&bytes)), "{path}");
    }
    assert!(!sniff(b""));
    assert!(!sniff(b"time,roll,pitch\n0.0,0.1,0.2\n"));
    assert!(!sniff(&[0u8; 4096]));
    assert!(!sniff(&[0xA3, 0x95, 0x80, 0x80, 0x59]));
    // A plausible first record followed by noise is not enough in a 4 KiB head.
    let mut one_then_noise = record(T0, true, 1, 1, 0, &copter_heartbeat(0));
    one_then_noise.resize(4096, 0x55);
    assert!(!sniff(&one_then_noise));
    // Three records whose CRCs all fail are not a tlog either.
    let mut bad = head(&small_log(true));
    for b in bad.iter_mut().skip(9).step_by(11) {
        *b ^= 0x10;
    }
    assert!(!sniff(&bad));
}

#[test]
fn the_plugin_entry_point_decodes_through_the_decoder_trait() {
    let d = decoder();
    assert_eq!(d.id(), "tlog");
    let log = d
        .decode(&mut small_log(true).as_slice(), &DecodeOptions::default())
        .unwrap();
    assert_eq!(log.format, "tlog");
    assert_eq!(log.channel("ATTITUDE/roll").unwrap().len(), 40);
}
