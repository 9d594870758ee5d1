//! Builds tlogs for the tests with the `mavlink` crate's own serializer.

#![allow(dead_code, clippy::unwrap_used)]

use mavlink::dialects::ardupilotmega::{
    ATTITUDE_DATA, HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavParamType,
    MavSeverity, MavState, MavType, PARAM_VALUE_DATA, RAW_IMU_DATA, SERVO_OUTPUT_RAW_DATA,
    STATUSTEXT_DATA,
};
use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader};

/// 2024-05-01T12:00:00Z in µs since the epoch.
pub const T0: u64 = 1_714_564_800_000_000;

/// One tlog record: the big-endian timestamp and the frame the crate serializes.
pub fn record(ts: u64, v2: bool, sysid: u8, compid: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(sysid),
        component_id: compid,
        sequence: seq,
    };
    let mut r = ts.to_be_bytes().to_vec();
    if v2 {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, msg);
        r.extend_from_slice(raw.raw_bytes());
    } else {
        let mut raw = MAVLinkV1MessageRaw::new();
        raw.serialize_message(header, msg);
        r.extend_from_slice(raw.raw_bytes());
    }
    r
}

/// A record with the CRC recomputed after `edit` changed the frame (header or payload).
pub fn recrc(mut r: Vec<u8>, crc_extra: u8) -> Vec<u8> {
    let v2 = r[8] == 0xFD;
    let header = if v2 { 10 } else { 6 };
    let len = usize::from(r[9]);
    let end = 8 + header + len;
    let crc = mavlink::calculate_crc(&r[9..end], crc_extra);
    r[end..end + 2].copy_from_slice(&crc.to_le_bytes());
    r
}

pub fn heartbeat(mav_type: MavType, autopilot: MavAutopilot, custom_mode: u32) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: mav_type,
        autopilot,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

pub fn copter_heartbeat(custom_mode: u32) -> MavMessage {
    heartbeat(
        MavType::MAV_TYPE_QUADROTOR,
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        custom_mode,
    )
}

pub fn gcs_heartbeat() -> MavMessage {
    heartbeat(
        MavType::MAV_TYPE_GCS,
        MavAutopilot::MAV_AUTOPILOT_INVALID,
        0,
    )
}

pub fn attitude(time_boot_ms: u32, roll: f32, pitch: f32, yaw: f32) -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms,
        roll,
        pitch,
        yaw,
        rollspeed: 0.5 * roll,
        pitchspeed: 0.5 * pitch,
        yawspeed: 0.5 * yaw,
    })
}

pub fn raw_imu(time_usec: u64, xacc: i16) -> MavMessage {
    MavMessage::RAW_IMU(RAW_IMU_DATA {
        time_usec,
        xacc,
        yacc: -xacc,
        zacc: -1000,
        xgyro: 1,
        ygyro: 2,
        zgyro: 3,
        xmag: 100,
        ymag: 200,
        zmag: 300,
        id: 0,
        temperature: 4500,
    })
}

pub fn servo_output(time_usec: u32, base: u16) -> MavMessage {
    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        time_usec,
        servo1_raw: base,
        servo2_raw: base + 1,
        servo3_raw: base + 2,
        servo4_raw: base + 3,
        servo5_raw: 0,
        servo6_raw: 0,
        servo7_raw: 0,
        servo8_raw: 0,
        port: 0,
        servo9_raw: base + 8,
        servo10_raw: 0,
        servo11_raw: 0,
        servo12_raw: 0,
        servo13_raw: 0,
        servo14_raw: 0,
        servo15_raw: 0,
        servo16_raw: 0,
    })
}

pub fn statustext(severity: MavSeverity, text: &str, id: u16, chunk_seq: u8) -> MavMessage {
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: text.into(),
        id,
        chunk_seq,
    })
}

pub fn param_value(name: &str, value: f32, ty: MavParamType) -> MavMessage {
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: value,
        param_count: 1,
        param_index: 0,
        param_id: name.into(),
        param_type: ty,
    })
}

/// A small mixed log: vehicle 1:1 (copter), ground station 255:190 first; MAVLink 1 and 2.
/// 10 vehicle heartbeats (STABILIZE then LOITER), 40 ATTITUDE, 20 RAW_IMU, 20 SERVO_OUTPUT_RAW,
/// 2 STATUSTEXT, 2 PARAM_VALUE, 10 GCS heartbeats; every ATTITUDE at 25 Hz exactly.
pub fn small_log(v2: bool) -> Vec<u8> {
    let mut out = Vec::new();
    let mut seq = 0u8;
    let mut push = |out: &mut Vec<u8>, ts: u64, sysid: u8, compid: u8, m: &MavMessage| {
        out.extend(record(ts, v2, sysid, compid, seq, m));
        seq = seq.wrapping_add(1);
    };
    push(&mut out, T0, 255, 190, &gcs_heartbeat());
    for k in 0..40u64 {
        let ts = T0 + 1000 + k * 40_000;
        if k % 4 == 0 {
            let mode = if k < 20 { 0 } else { 5 };
            push(&mut out, ts - 500, 1, 1, &copter_heartbeat(mode));
            push(&mut out, ts - 400, 255, 190, &gcs_heartbeat());
        }
        let r = 0.01 * k as f32;
        push(&mut out, ts, 1, 1, &attitude(k as u32 * 40, r, -r, 2.0 * r));
        if k % 2 == 0 {
            push(
                &mut out,
                ts + 100,
                1,
                1,
                &raw_imu(k * 40_000, k as i16 * 10),
            );
            push(
                &mut out,
                ts + 200,
                1,
                1,
                &servo_output(k as u32 * 40_000, 1100 + k as u16),
            );
        }
        if k == 3 {
            push(
                &mut out,
                ts + 300,
                1,
                1,
                &statustext(MavSeverity::MAV_SEVERITY_INFO, "ArduCopter V4.6.2", 0, 0),
            );
            push(
                &mut out,
                ts + 310,
                1,
                1,
                &param_value("ATC_RAT_RLL_P", 0.135, MavParamType::MAV_PARAM_TYPE_REAL32),
            );
        }
        if k == 30 {
            push(
                &mut out,
                ts + 300,
                1,
                1,
                &statustext(MavSeverity::MAV_SEVERITY_WARNING, "Crash: Disarming", 0, 0),
            );
            push(
                &mut out,
                ts + 310,
                1,
                1,
                &param_value("SYSID_THISMAV", 1.0, MavParamType::MAV_PARAM_TYPE_INT8),
            );
        }
    }
    out
}

/// Byte offsets where each record of a well-formed tlog ends.
pub fn record_ends(data: &[u8]) -> Vec<usize> {
    let mut ends = Vec::new();
    let mut pos = 0;
    while pos + 10 <= data.len() {
        let stx = data[pos + 8];
        assert!(stx == 0xFE || stx == 0xFD, "well-formed at {pos}");
        let len = usize::from(data[pos + 9]);
        let total = if stx == 0xFD {
            let signed = data[pos + 10] & 1 != 0;
            8 + 10 + len + 2 + if signed { 13 } else { 0 }
        } else {
            8 + 6 + len + 2
        };
        if pos + total > data.len() {
            break;
        }
        pos += total;
        ends.push(pos);
    }
    ends
}
