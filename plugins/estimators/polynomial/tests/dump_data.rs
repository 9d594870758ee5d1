//! Writes the simulated records as CSV for the Python oracle (run by hand:
//! `SYSID_DUMP_DIR=/tmp cargo test -p sysid-polynomial --test dump_data -- --ignored`).
#![allow(clippy::unwrap_used)]

mod common;

use common::*;

#[test]
#[ignore = "writes files for the oracle; run by hand"]
fn dump_table1_records_as_csv() {
    let dir = std::env::var("SYSID_DUMP_DIR").unwrap_or_else(|_| "/tmp".into());
    write_csv(&format!("{dir}/altitude.csv"), &table1_data(ALTITUDE, 3));
    write_csv(&format!("{dir}/roll.csv"), &table1_data(ROLL, 1));
    write_csv(&format!("{dir}/pitch.csv"), &table1_data(PITCH, 2));
    write_csv(&format!("{dir}/oe.csv"), &oe_data(7));
}
