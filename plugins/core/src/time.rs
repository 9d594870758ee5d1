//! Calendar arithmetic for decoders that turn log clocks into wall-clock dates, written by hand
//! because core takes no date crate for two functions.

/// Proleptic Gregorian `(year, month, day)` of a day count from 1970-01-01 (H. Hinnant's
/// algorithm).
pub fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// 2000-01-01T00:00:00Z in nanoseconds since the epoch: a clock reading past it is taken as
/// Unix time (boot clocks never run that long).
pub const EPOCH_2000_NS: i64 = 946_684_800_000_000_000;

/// RFC 3339 UTC with nanoseconds of a Unix time in nanoseconds
/// (`2023-11-14T22:13:20.000000001Z`).
pub fn rfc3339_ns(ns: i64) -> String {
    let secs = ns.div_euclid(1_000_000_000);
    let frac = ns.rem_euclid(1_000_000_000);
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{frac:09}Z",
        sod / 3600,
        sod % 3600 / 60,
        sod % 60
    )
}

/// The origin metadata of a clock reading `ns`: `(Some(ns), RFC 3339 when it is Unix time)`.
pub fn origin_of(ns: i64) -> (Option<i64>, Option<String>) {
    (Some(ns), (ns >= EPOCH_2000_NS).then(|| rfc3339_ns(ns)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unix_nanoseconds_print_as_rfc3339() {
        assert_eq!(rfc3339_ns(0), "1970-01-01T00:00:00.000000000Z");
        assert_eq!(
            rfc3339_ns(1_700_000_000_000_000_001),
            "2023-11-14T22:13:20.000000001Z"
        );
        assert_eq!(origin_of(5_000), (Some(5_000), None));
    }

    #[test]
    fn day_counts_map_to_known_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(civil_from_days(-1), (1969, 12, 31));
    }
}
