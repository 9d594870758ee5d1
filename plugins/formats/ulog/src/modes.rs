//! PX4 `vehicle_status.nav_state` values and their names.

/// Name of a PX4 navigation state. Values whose meaning changed between PX4 releases
/// (6 to 9, 11 and 16: AUTO_RCRECOVER/POSITION_SLOW, AUTO_RTGS, AUTO_LANDENGFAIL/
/// ALTITUDE_CRUISE, AUTO_LANDGPSFAIL, UNUSED, RATTITUDE) and unknown values come back as the
/// number in text, so a name is never wrong for the firmware that wrote the log.
pub(crate) fn nav_state_name(v: u8) -> String {
    let name = match v {
        0 => "MANUAL",
        1 => "ALTCTL",
        2 => "POSCTL",
        3 => "AUTO_MISSION",
        4 => "AUTO_LOITER",
        5 => "AUTO_RTL",
        10 => "ACRO",
        12 => "DESCEND",
        13 => "TERMINATION",
        14 => "OFFBOARD",
        15 => "STAB",
        17 => "AUTO_TAKEOFF",
        18 => "AUTO_LAND",
        19 => "AUTO_FOLLOW_TARGET",
        20 => "AUTO_PRECLAND",
        21 => "ORBIT",
        22 => "AUTO_VTOL_TAKEOFF",
        23..=30 => return format!("EXTERNAL{}", v - 22),
        _ => return v.to_string(),
    };
    name.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nav_states_have_px4_names_and_unknown_ones_stay_numbers() {
        assert_eq!(nav_state_name(2), "POSCTL");
        assert_eq!(nav_state_name(17), "AUTO_TAKEOFF");
        assert_eq!(nav_state_name(23), "EXTERNAL1");
        assert_eq!(nav_state_name(6), "6");
        assert_eq!(nav_state_name(200), "200");
    }
}
