//! Small hand-built logs: every format character, instance fields old and new, FMTU arriving
//! after the records it describes, records without time, metadata.

#![allow(clippy::unwrap_used)]

mod common;

use common::{fmt, fmt_of_fmt, padded, rec};
use sysid_core::Times;
use sysid_format_dataflash::{DataflashDecoder, DecodedLog};

fn ok(bytes: &[u8]) -> DecodedLog {
    DataflashDecoder::new().decode_log(&mut &bytes[..]).unwrap()
}

fn values(d: &DecodedLog, name: &str) -> Vec<f64> {
    d.log
        .channel(name)
        .unwrap_or_else(|| panic!("no channel {name}"))
        .values
        .clone()
}

/// A modern log's description types: FMTU 0x70, UNIT 0x71, MULT 0x72.
fn modern_head() -> Vec<u8> {
    let mut l = fmt_of_fmt();
    l.extend(fmt(0x70, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds"));
    l.extend(fmt(0x71, "UNIT", "QbZ", "TimeUS,Id,Label"));
    l.extend(fmt(0x72, "MULT", "Qbd", "TimeUS,Id,Mult"));
    for (id, label) in [
        (b's', "s"),
        (b'E', "rad/s"),
        (b'#', "instance"),
        (b'm', "m"),
    ] {
        let mut b = 0u64.to_le_bytes().to_vec();
        b.push(id);
        b.extend(padded(label.as_bytes(), 64));
        l.extend(rec(0x71, &b));
    }
    for (id, m) in [(b'F', 1e-6), (b'-', 0.0), (b'B', 0.01)] {
        let mut b = 0u64.to_le_bytes().to_vec();
        b.push(id);
        b.extend(f64::to_le_bytes(m));
        l.extend(rec(0x72, &b));
    }
    l
}

fn fmtu(ty: u8, units: &str, mults: &str) -> Vec<u8> {
    let mut b = 0u64.to_le_bytes().to_vec();
    b.push(ty);
    b.extend(padded(units.as_bytes(), 16));
    b.extend(padded(mults.as_bytes(), 16));
    rec(0x70, &b)
}

#[test]
fn every_format_character_decodes_to_the_value_pymavlink_gives() {
    let mut l = fmt_of_fmt();
    l.extend(fmt(
        0x81,
        "NUMS",
        "QbBhHiIfdcCeEL",
        // No column named `I`: in a log without FMTU that would be the instance column.
        "TimeUS,b,B,h,H,i,u32,f,d,c,C,e,E,L",
    ));
    l.extend(fmt(0x82, "MORE", "QMqgnNZa", "TimeUS,M,q,g,n,N,Z,a"));
    let mut b = 2_500_000u64.to_le_bytes().to_vec();
    b.extend((-5i8).to_le_bytes());
    b.extend(250u8.to_le_bytes());
    b.extend((-30000i16).to_le_bytes());
    b.extend(60000u16.to_le_bytes());
    b.extend((-2_000_000_000i32).to_le_bytes());
    b.extend(4_000_000_000u32.to_le_bytes());
    b.extend(1.5f32.to_le_bytes());
    b.extend((-2.25e300f64).to_le_bytes());
    b.extend((-12345i16).to_le_bytes());
    b.extend(54321u16.to_le_bytes());
    b.extend((-123_456_789i32).to_le_bytes());
    b.extend(4_000_000_000u32.to_le_bytes());
    b.extend((-473_977_000i32).to_le_bytes());
    l.extend(rec(0x81, &b));
    let mut b = 2_600_000u64.to_le_bytes().to_vec();
    b.push(16);
    b.extend((-9_000_000_000_000_000_000i64).to_le_bytes());
    b.extend(0x3c00u16.to_le_bytes());
    b.extend(*b"ABCD");
    b.extend(padded(b"sixteen", 16));
    b.extend(padded(b"text", 64));
    for k in 0..32i16 {
        b.extend((-3 * k).to_le_bytes());
    }
    l.extend(rec(0x82, &b));

    let d = ok(&l);
    assert!(d.log.warnings.is_empty(), "{:?}", d.log.warnings);
    let expect: &[(&str, f64)] = &[
        ("NUMS/b", -5.0),
        ("NUMS/B", 250.0),
        ("NUMS/h", -30000.0),
        ("NUMS/H", 60000.0),
        ("NUMS/i", -2e9),
        ("NUMS/u32", 4e9),
        ("NUMS/f", 1.5),
        ("NUMS/d", -2.25e300),
        // pymavlink divides by 1/mult: 100 for c C e E, 1e7 for L.
        ("NUMS/c", -12345.0 / 100.0),
        ("NUMS/C", 54321.0 / 100.0),
        ("NUMS/e", -123_456_789.0 / 100.0),
        ("NUMS/E", 4e9 / 100.0),
        ("NUMS/L", -473_977_000.0 / 1e7),
        ("MORE/M", 16.0),
        ("MORE/q", -9e18),
        ("MORE/g", 1.0),
    ];
    for &(name, v) in expect {
        assert_eq!(values(&d, name), [v], "{name}");
    }
    assert_eq!(d.log.channel("NUMS/b").unwrap().time, [2.5]);
    for k in 0..32 {
        assert_eq!(values(&d, &format!("MORE/a[{k}]")), [-3.0 * k as f64]);
    }
    // 13 + 3 numeric channels and 32 array elements; text and time columns are not channels.
    assert_eq!(d.log.channels.len(), 13 + 3 + 32);
    assert!(d.log.channel("MORE/n").is_none());
    assert!(d.log.channel("NUMS/TimeUS").is_none());
}

#[test]
fn the_channels_of_one_message_share_its_time_vector() {
    let mut l = modern_head();
    l.extend(fmt(0x82, "ATT", "Qff", "TimeUS,Roll,Pitch"));
    l.extend(fmt(0x83, "BARO", "Qf", "TimeUS,Alt"));
    for k in 1..4u64 {
        let mut b = (k * 1_000_000).to_le_bytes().to_vec();
        b.extend(1.5f32.to_le_bytes());
        b.extend(2.5f32.to_le_bytes());
        l.extend(rec(0x82, &b));
        let mut b = (k * 1_000_000 + 500_000).to_le_bytes().to_vec();
        b.extend(7.0f32.to_le_bytes());
        l.extend(rec(0x83, &b));
    }
    let d = ok(&l);
    let roll = d.log.channel("ATT/Roll").unwrap();
    let pitch = d.log.channel("ATT/Pitch").unwrap();
    let alt = d.log.channel("BARO/Alt").unwrap();
    assert_eq!(roll.time, [1.0, 2.0, 3.0]);
    assert_eq!(pitch.values, [2.5, 2.5, 2.5]);
    assert!(Times::ptr_eq(&roll.time, &pitch.time));
    assert_eq!(alt.time, [1.5, 2.5, 3.5]);
    assert!(!Times::ptr_eq(&roll.time, &alt.time));
}

#[test]
fn fmtu_after_the_first_records_moves_them_to_their_instance_channels() {
    let mut l = modern_head();
    l.extend(fmt(0x81, "IMU", "QBf", "TimeUS,I,GyrX"));
    let imu = |t: u64, i: u8, g: f32| {
        let mut b = (t * 1_000_000).to_le_bytes().to_vec();
        b.push(i);
        b.extend(g.to_le_bytes());
        rec(0x81, &b)
    };
    l.extend(imu(1, 0, 0.1));
    l.extend(imu(1, 1, 1.1));
    l.extend(imu(2, 0, 0.2));
    l.extend(fmtu(0x81, "s#E", "F--"));
    l.extend(imu(3, 1, 1.3));
    l.extend(imu(3, 0, 0.3));
    l.extend(imu(4, 2, 2.4));
    let d = ok(&l);
    assert!(d.log.warnings.is_empty(), "{:?}", d.log.warnings);
    let f = |x: f32| f64::from(x);
    let i0 = d.log.channel("IMU[0]/GyrX").unwrap();
    assert_eq!(i0.time, [1.0, 2.0, 3.0]);
    assert_eq!(i0.values, [f(0.1), f(0.2), f(0.3)]);
    assert_eq!(i0.unit.as_deref(), Some("rad/s"));
    assert_eq!(values(&d, "IMU[1]/GyrX"), [f(1.1), f(1.3)]);
    assert_eq!(values(&d, "IMU[2]/GyrX"), [f(2.4)]);
    let names: Vec<&str> = d.log.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["IMU[0]/GyrX", "IMU[1]/GyrX", "IMU[2]/GyrX"]);
    let t = &d.message_types["IMU"];
    assert_eq!((t.count, t.instance_field.as_deref()), (6, Some("I")));
    assert_eq!(t.time_field.as_deref(), Some("TimeUS"));
}

#[test]
fn a_text_instance_field_names_channels_by_its_text() {
    let mut l = modern_head();
    l.extend(fmt(0x81, "NVF", "QNf", "TimeUS,Name,Value"));
    l.extend(fmtu(0x81, "s#m", "F-B"));
    for (t, name, v) in [(1u64, "speed", 1.0f32), (2, "alt", 2.0), (3, "speed", 3.0)] {
        let mut b = (t * 1_000_000).to_le_bytes().to_vec();
        b.extend(padded(name.as_bytes(), 16));
        b.extend(v.to_le_bytes());
        l.extend(rec(0x81, &b));
    }
    let d = ok(&l);
    assert_eq!(values(&d, "NVF[speed]/Value"), [1.0, 3.0]);
    assert_eq!(values(&d, "NVF[alt]/Value"), [2.0]);
    // Multiplier B (0.01) on metres, not applied: the unit says centimetres, as pymavlink's does.
    let unit = d.log.channel("NVF[alt]/Value").unwrap().unit.clone();
    assert_eq!(unit.as_deref(), Some("cm"));
}

#[test]
fn old_logs_take_integer_i_or_instance_columns_as_instance_but_not_a_float_i() {
    let mut l = fmt_of_fmt();
    l.extend(fmt(0x81, "UBX1", "IBf", "TimeMS,Instance,v"));
    l.extend(fmt(0x82, "PIDR", "Iff", "TimeMS,P,I"));
    let mut b = 1500u32.to_le_bytes().to_vec();
    b.push(1);
    b.extend(2.0f32.to_le_bytes());
    l.extend(rec(0x81, &b));
    let mut b = 1600u32.to_le_bytes().to_vec();
    b.extend(0.5f32.to_le_bytes());
    b.extend(0.25f32.to_le_bytes());
    l.extend(rec(0x82, &b));
    let d = ok(&l);
    let v = d.log.channel("UBX1[1]/v").unwrap();
    assert_eq!(
        (v.time.as_slice(), v.values.as_slice()),
        (&[1.5][..], &[2.0][..])
    );
    assert_eq!(values(&d, "PIDR/I"), [0.25]);
    assert!(d.log.channel("UBX1/Instance").is_none());
}

#[test]
fn records_without_a_time_field_take_the_time_of_the_last_timed_record() {
    let mut l = fmt_of_fmt();
    l.extend(fmt(0x81, "EV", "B", "Id"));
    l.extend(fmt(0x82, "ATT", "If", "TimeMS,Roll"));
    l.extend(rec(0x81, &[10]));
    let mut b = 2500u32.to_le_bytes().to_vec();
    b.extend(1.0f32.to_le_bytes());
    l.extend(rec(0x82, &b));
    l.extend(rec(0x81, &[11]));
    l.extend(rec(0x81, &[12]));
    let d = ok(&l);
    let ev = d.log.channel("EV/Id").unwrap();
    assert_eq!(ev.time, [0.0, 2.5, 2.5]);
    assert_eq!(ev.values, [10.0, 11.0, 12.0]);
    // The repeated 2.5 is reported, since channels promise increasing times.
    assert_eq!(d.log.warnings.len(), 1, "{:?}", d.log.warnings);
    assert!(d.log.warnings[0].contains("EV/Id"));
}

#[test]
fn more_than_1024_instances_are_dropped_with_a_warning() {
    let mut l = fmt_of_fmt();
    l.extend(fmt(0x81, "ESC", "IHf", "TimeMS,I,RPM"));
    for i in 0..1100u16 {
        let mut b = u32::from(i).to_le_bytes().to_vec();
        b.extend(i.to_le_bytes());
        b.extend(1.0f32.to_le_bytes());
        l.extend(rec(0x81, &b));
    }
    let d = ok(&l);
    assert_eq!(d.log.channels.len(), 1024);
    assert_eq!(d.message_types["ESC"].count, 1100);
    assert_eq!(d.log.warnings.len(), 1, "{:?}", d.log.warnings);
    assert!(d.log.warnings[0].contains("dropped 76 record(s) of `ESC`"));
}

#[test]
fn parameters_texts_modes_and_identity_come_from_parm_msg_mode_and_gps() {
    let mut l = modern_head();
    l.extend(fmt(0x81, "PARM", "QNff", "TimeUS,Name,Value,Default"));
    l.extend(fmt(0x82, "MSG", "QZ", "TimeUS,Message"));
    l.extend(fmt(0x83, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn"));
    l.extend(fmt(0x84, "GPS", "QBBIHB", "TimeUS,I,Status,GMS,GWk,NSats"));
    let parm = |name: &str, v: f32| {
        let mut b = 0u64.to_le_bytes().to_vec();
        b.extend(padded(name.as_bytes(), 16));
        b.extend(v.to_le_bytes());
        b.extend(0f32.to_le_bytes());
        rec(0x81, &b)
    };
    let msg = |t: u64, text: &str| {
        let mut b = (t * 1_000_000).to_le_bytes().to_vec();
        b.extend(padded(text.as_bytes(), 64));
        rec(0x82, &b)
    };
    let mode = |t: u64, n: u8| {
        let mut b = (t * 1_000_000).to_le_bytes().to_vec();
        b.extend([n, n, 1]);
        rec(0x83, &b)
    };
    l.extend(parm("SYSID_THISMAV", 7.0));
    l.extend(parm("ATC_RAT_RLL_P", 0.125));
    l.extend(parm("ATC_RAT_RLL_P", 0.25));
    l.extend(msg(1, "ArduCopter V4.6.2 (1ebd4d99)"));
    l.extend(msg(1, "CubeOrange 003D0039 31385119 33333833"));
    l.extend(msg(1, "Frame: QUAD/X"));
    l.extend(mode(2, 0));
    l.extend(mode(3, 0));
    l.extend(mode(5, 16));
    l.extend(mode(9, 99));
    // GPS week 2360, 10.5 s into it, at 20 s after boot, 3D fix.
    let mut b = 20_000_000u64.to_le_bytes().to_vec();
    b.extend([0, 3]);
    b.extend(10_500u32.to_le_bytes());
    b.extend(2360u16.to_le_bytes());
    b.push(12);
    l.extend(rec(0x84, &b));

    let d = ok(&l);
    let m = &d.log.metadata;
    assert_eq!(m.parameters.len(), 2);
    assert_eq!(m.parameters["ATC_RAT_RLL_P"], 0.25);
    assert_eq!(m.info["sysid_thismav"], "7");
    assert_eq!(m.info["firmware"], "ArduCopter V4.6.2 (1ebd4d99)");
    assert_eq!(m.info["vehicle_type"], "copter");
    assert_eq!(m.info["frame"], "QUAD/X");
    assert_eq!(
        m.vehicle.as_deref(),
        Some("CubeOrange 003D0039 31385119 33333833")
    );
    assert_eq!(m.messages.len(), 3);
    assert_eq!(m.messages[0].time, 1.0);
    let modes: Vec<(&str, f64, f64)> = m
        .modes
        .iter()
        .map(|s| (s.mode.as_str(), s.start, s.end))
        .collect();
    assert_eq!(
        modes,
        [
            ("STABILIZE", 2.0, 5.0),
            ("POSHOLD", 5.0, 9.0),
            ("99", 9.0, 20.0)
        ]
    );
    // 2025-03-30T00:00:10.5 GPS = 2025-03-29T23:59:52.5 UTC at t = 20 s, so boot at 23:59:32.5.
    assert_eq!(m.start_time.as_deref(), Some("2025-03-29T23:59:32.500Z"));
    // PARM records are parameters, not channels.
    assert!(d.log.channel("PARM/Value").is_none());
}

#[test]
fn mode_numbers_stay_numbers_for_a_vehicle_that_is_not_a_copter() {
    let mut l = fmt_of_fmt();
    l.extend(fmt(0x82, "MSG", "QZ", "TimeUS,Message"));
    l.extend(fmt(0x83, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn"));
    let mut b = 0u64.to_le_bytes().to_vec();
    b.extend(padded(b"ArduPlane V4.5.0 (abcdef12)", 64));
    l.extend(rec(0x82, &b));
    let mut b = 1_000_000u64.to_le_bytes().to_vec();
    b.extend([10, 10, 1]);
    l.extend(rec(0x83, &b));
    let d = ok(&l);
    assert_eq!(d.log.metadata.info["vehicle_type"], "plane");
    assert_eq!(d.log.metadata.modes[0].mode, "10");
    assert_eq!(d.log.metadata.vehicle, None);
}

#[test]
fn two_message_types_of_one_name_do_not_share_channels() {
    let mut l = fmt_of_fmt();
    l.extend(fmt(0x81, "ATT", "If", "TimeMS,Roll"));
    l.extend(fmt(0x82, "ATT", "If", "TimeMS,Roll"));
    for (ty, t, v) in [
        (0x81u8, 1000u32, 1.0f32),
        (0x82, 1500, 2.0),
        (0x81, 2000, 3.0),
    ] {
        let mut b = t.to_le_bytes().to_vec();
        b.extend(v.to_le_bytes());
        l.extend(rec(ty, &b));
    }
    let d = ok(&l);
    let a = d.log.channel("ATT/Roll").unwrap();
    assert_eq!(
        (a.time.as_slice(), a.values.as_slice()),
        (&[1.0, 2.0][..], &[1.0, 3.0][..])
    );
    assert_eq!(values(&d, "ATT#130/Roll"), [2.0]);
    assert_eq!(d.message_types["ATT"].count, 3);
}
