//! What a DataFlash log says about itself: vehicle kind, board identity, flight-mode names,
//! wall-clock time from GPS, and unit strings.

pub(crate) use sysid_core::modes::arducopter_mode_name as copter_mode_name;

/// Vehicle kind from a firmware banner, with the tests pymavlink uses (`DFReader._add_msg`).
pub(crate) fn vehicle_kind_from_text(text: &str) -> Option<&'static str> {
    if text.contains("Rover") {
        Some("rover")
    } else if text.contains("Plane") {
        Some("plane")
    } else if text.contains("Copter") {
        Some("copter")
    } else if text.starts_with("Antenna") {
        Some("tracker")
    } else if text.contains("ArduSub") {
        Some("sub")
    } else if text.contains("Blimp") {
        Some("blimp")
    } else {
        None
    }
}

/// Vehicle kind from VER's build type `BU` (ArduPilot `APM_BUILD_*`).
pub(crate) fn vehicle_kind_from_build(bu: i64) -> Option<&'static str> {
    Some(match bu {
        1 => "rover",
        2 | 13 => "copter",
        3 => "plane",
        4 => "tracker",
        7 => "sub",
        12 => "blimp",
        _ => return None,
    })
}

/// True for the firmware banner ArduPilot logs first, e.g. `ArduCopter V4.6.2 (1ebd4d99)` or
/// `APM:Copter V3.3-dev (ae3192b8)`.
pub(crate) fn is_firmware_banner(text: &str) -> bool {
    vehicle_kind_from_text(text).is_some() && text.contains(" V")
}

/// The board line ArduPilot logs at start-up: a board name followed by the three 32-bit words of
/// the processor's unique id, e.g. `Pixhawk4 0047002B 34385105 36363539`.
pub(crate) fn board_line(text: &str) -> Option<(String, String)> {
    let words: Vec<&str> = text.split_whitespace().collect();
    if words.len() < 4 {
        return None;
    }
    let (name, uid) = words.split_at(words.len() - 3);
    let hex8 = |w: &&str| w.len() == 8 && w.bytes().all(|b| b.is_ascii_hexdigit());
    if !uid.iter().all(hex8) || name.iter().any(|w| w.ends_with(':')) {
        return None;
    }
    Some((name.join(" "), uid.join(" ")))
}

/// Seconds since the Unix epoch of GPS week `week`, `ms` milliseconds into it, in UTC.
pub(crate) fn gps_to_unix(week: f64, ms: f64) -> f64 {
    const GPS_EPOCH: f64 = 315_964_800.0; // 1980-01-06T00:00:00Z
    let gps = GPS_EPOCH + week * 604_800.0 + ms / 1000.0;
    gps - leap_seconds(gps)
}

/// GPS minus UTC (s) at a GPS time expressed on the Unix scale.
fn leap_seconds(t: f64) -> f64 {
    const TABLE: [(f64, f64); 5] = [
        (1_483_228_800.0, 18.0), // 2017-01-01
        (1_435_708_800.0, 17.0), // 2015-07-01
        (1_341_100_800.0, 16.0), // 2012-07-01
        (1_230_768_000.0, 15.0), // 2009-01-01
        (1_136_073_600.0, 14.0), // 2006-01-01
    ];
    TABLE
        .iter()
        .find(|(from, _)| t >= from + 18.0)
        .map_or(13.0, |(_, s)| *s)
}

/// ISO 8601 UTC with milliseconds, e.g. `2015-06-01T12:00:00.000Z`.
pub(crate) fn iso_utc(unix: f64) -> Option<String> {
    if !unix.is_finite() || !(0.0..=253_402_300_799.0).contains(&unix) {
        return None;
    }
    let total_ms = (unix * 1000.0).round() as i64;
    let days = total_ms.div_euclid(86_400_000);
    let in_day = total_ms.rem_euclid(86_400_000);
    let (y, m, d) = civil_from_days(days);
    Some(format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{:03}Z",
        in_day / 3_600_000,
        in_day / 60_000 % 60,
        in_day / 1000 % 60,
        in_day % 1000
    ))
}

use sysid_core::time::civil_from_days;

/// The unit of a value that still carries its FMTU multiplier, as pymavlink's
/// `DFFormat.set_mult_ids` writes it: an SI prefix where one fits (`cm`, `µs`), else
/// `"<mult> <unit>"`.
pub(crate) fn unit_with_multiplier(unit: &str, mult: f64) -> String {
    let prefix = if mult == 0.0 || mult == 1.0 {
        Some("")
    } else if mult == 1e-1 {
        Some("d")
    } else if mult == 1e-2 {
        Some("c")
    } else if mult == 1e-3 {
        Some("m")
    } else if mult == 1e-6 {
        Some("µ")
    } else if mult == 1e-9 {
        Some("n")
    } else {
        None
    };
    match prefix {
        Some(p) => format!("{p}{unit}"),
        None => format!("{} {unit}", format_g4(mult)),
    }
}

/// C's `%.4g`: four significant digits, trailing zeros dropped, exponent form outside 1e-4..1e4.
fn format_g4(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let sci = format!("{x:.3e}");
    let (mant, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let trim = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    if !(-4..4).contains(&exp) {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", trim(mant), exp.abs())
    } else {
        let decimals = usize::try_from(3 - exp).unwrap_or(0);
        trim(&format!("{x:.decimals$}"))
    }
}

/// Rounds to 7 significant digits, as pymavlink does to MULT values (`float("%.7g" % x)`):
/// they are single-precision values stored as doubles.
pub(crate) fn round7(x: f64) -> f64 {
    format!("{x:.6e}").parse().unwrap_or(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn board_lines_are_recognised_and_other_text_is_not() {
        assert_eq!(
            board_line("Pixhawk4 0047002B 34385105 36363539"),
            Some(("Pixhawk4".into(), "0047002B 34385105 36363539".into()))
        );
        assert_eq!(
            board_line("PX4v2 004A002F 33345119 32383433").map(|b| b.0),
            Some("PX4v2".into())
        );
        assert_eq!(board_line("PX4: 60133536 NuttX: 1e53bc3d"), None);
        assert_eq!(board_line("u-blox 1 HW: 00080000 SW: EXT CORE 3.01"), None);
        assert_eq!(board_line("Frame: QUAD"), None);
    }

    #[test]
    fn gps_week_converts_to_utc_with_leap_seconds() {
        // GPS week 1851, 0 ms = 2015-06-28T00:00:00 GPS = 2015-06-27T23:59:44 UTC (16 s).
        assert_eq!(
            iso_utc(gps_to_unix(1851.0, 0.0)).as_deref(),
            Some("2015-06-27T23:59:44.000Z")
        );
        // GPS week 2360, 1.5 s = 2025-03-30T00:00:01.5 GPS, 18 s ahead of UTC.
        assert_eq!(
            iso_utc(gps_to_unix(2360.0, 1500.0)).as_deref(),
            Some("2025-03-29T23:59:43.500Z")
        );
        assert_eq!(iso_utc(f64::NAN), None);
    }

    #[test]
    fn units_carry_the_multiplier_like_pymavlink() {
        assert_eq!(unit_with_multiplier("s", 1e-6), "µs");
        assert_eq!(unit_with_multiplier("m", 1e-2), "cm");
        assert_eq!(unit_with_multiplier("m", 1.0), "m");
        assert_eq!(unit_with_multiplier("deg", 1e-7), "1e-07 deg");
        assert_eq!(unit_with_multiplier("Ah", 1e-4), "0.0001 Ah");
        assert_eq!(unit_with_multiplier("A", 3600.0), "3600 A");
        assert_eq!(unit_with_multiplier("A", 3.6), "3.6 A");
        assert_eq!(unit_with_multiplier("A", 1e-5), "1e-05 A");
    }

    #[test]
    fn multipliers_round_to_single_precision_digits() {
        assert_eq!(round7(f64::from(0.01f32)), 0.01);
        assert_eq!(round7(f64::from(1e-7f32)), 1e-7);
    }

    #[test]
    fn firmware_banners_name_the_vehicle() {
        assert!(is_firmware_banner("APM:Copter V3.3-dev (ae3192b8)"));
        assert!(is_firmware_banner("ArduCopter V4.6.2 (1ebd4d99)"));
        assert!(!is_firmware_banner("Frame: QUAD"));
        assert_eq!(vehicle_kind_from_text("ArduPlane V4.5.0"), Some("plane"));
        assert_eq!(copter_mode_name(16), Some("POSHOLD"));
        assert_eq!(copter_mode_name(8), None);
    }
}
