//! Names for the numbers MAVLink metadata carries: flight modes, severities, firmware versions,
//! and the wall-clock time of a tlog timestamp.

/// `MAV_AUTOPILOT_ARDUPILOTMEGA`.
pub(crate) const AUTOPILOT_ARDUPILOT: u8 = 3;
/// `MAV_AUTOPILOT_INVALID`: a component that is not a flight controller.
pub(crate) const AUTOPILOT_INVALID: u8 = 8;
/// `MAV_AUTOPILOT_PX4`.
pub(crate) const AUTOPILOT_PX4: u8 = 12;
/// `MAV_TYPE_GCS`.
pub(crate) const TYPE_GCS: u8 = 6;

/// The `MAV_TYPE`s ArduCopter reports (pymavlink's `AP_MAV_TYPE_MODE_MAP` gives them the
/// copter modes): quad, coaxial, heli, hexa, octo, tri, dodeca, deca.
pub(crate) fn is_copter_type(mav_type: u8) -> bool {
    matches!(mav_type, 2 | 3 | 4 | 13 | 14 | 15 | 29 | 35)
}

/// ArduCopter flight-mode names by number (shared with the DataFlash decoder).
pub(crate) fn copter_mode_name(n: u32) -> Option<&'static str> {
    sysid_core::modes::arducopter_mode_name(i64::from(n))
}

/// `MAV_SEVERITY` names without the prefix; the number as text beyond them.
pub(crate) fn severity_name(s: u8) -> String {
    let name = match s {
        0 => "EMERGENCY",
        1 => "ALERT",
        2 => "CRITICAL",
        3 => "ERROR",
        4 => "WARNING",
        5 => "NOTICE",
        6 => "INFO",
        7 => "DEBUG",
        other => return other.to_string(),
    };
    name.to_string()
}

/// `AUTOPILOT_VERSION.flight_sw_version` as `major.minor.patch (type)`: MAVLink packs it as
/// bytes major, minor, patch, `FIRMWARE_VERSION_TYPE` from the most significant down.
pub(crate) fn sw_version(v: u32) -> String {
    let [major, minor, patch, kind] = v.to_be_bytes();
    let kind = match kind {
        0 => "dev".to_string(),
        64 => "alpha".to_string(),
        128 => "beta".to_string(),
        192 => "rc".to_string(),
        255 => "official".to_string(),
        other => format!("type {other}"),
    };
    format!("{major}.{minor}.{patch} ({kind})")
}

/// RFC 3339 UTC with microseconds, e.g. `2024-05-01T12:00:00.000000Z`, of µs since the epoch.
pub(crate) fn rfc3339_us(us: u64) -> String {
    let secs = us / 1_000_000;
    let frac = us % 1_000_000;
    let days = (secs / 86_400) as i64;
    let in_day = secs % 86_400;
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{frac:06}Z",
        in_day / 3600,
        in_day / 60 % 60,
        in_day % 60
    )
}

use sysid_core::time::civil_from_days;

/// Upper-case hex of `bytes` with trailing zero bytes dropped; `None` when all are zero.
pub(crate) fn hex_id(bytes: &[u8]) -> Option<String> {
    let end = bytes.iter().rposition(|&b| b != 0)? + 1;
    Some(bytes[..end].iter().map(|b| format!("{b:02X}")).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_matches_known_instants() {
        assert_eq!(rfc3339_us(0), "1970-01-01T00:00:00.000000Z");
        // `date -u -d @1714564800.123456 +%FT%T.%6NZ`
        assert_eq!(
            rfc3339_us(1_714_564_800_123_456),
            "2024-05-01T12:00:00.123456Z"
        );
        assert_eq!(
            rfc3339_us(951_782_400_000_000),
            "2000-02-29T00:00:00.000000Z"
        );
    }

    #[test]
    fn firmware_version_bytes_read_major_first() {
        assert_eq!(sw_version(0x0406_02FF), "4.6.2 (official)");
        assert_eq!(sw_version(0x0105_0040), "1.5.0 (alpha)");
    }

    #[test]
    fn hex_id_drops_trailing_zeros_and_refuses_all_zero() {
        assert_eq!(hex_id(&[0x00, 0x47, 0x2B, 0, 0]).as_deref(), Some("00472B"));
        assert_eq!(hex_id(&[0; 18]), None);
    }
}
