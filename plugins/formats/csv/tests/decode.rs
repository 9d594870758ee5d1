//! Decoding real files bundled in `tests/fixtures` and hand-made tables, good and bad.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;

use sysid_core::{DecodeOptions, Decoder, Error, FlightLog};
use sysid_format_csv::{CsvDecoder, MAX_LINE_BYTES};

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../tests/fixtures")
        .join(rel)
}

fn decode_bytes(bytes: &[u8], options: &DecodeOptions) -> sysid_core::Result<FlightLog> {
    CsvDecoder.decode(&mut &bytes[..], options)
}

fn decode(text: &str) -> FlightLog {
    decode_bytes(text.as_bytes(), &DecodeOptions::default()).unwrap()
}

fn decode_file(rel: &str, options: &DecodeOptions) -> FlightLog {
    let mut file = std::fs::File::open(data(rel)).unwrap();
    CsvDecoder.decode(&mut file, options).unwrap()
}

/// The error message of a decode that must fail, checked to be one `csv` decode error.
fn error(bytes: &[u8], options: &DecodeOptions) -> (String, Option<u64>) {
    match decode_bytes(bytes, options) {
        Err(e @ Error::Decode { .. }) => {
            let Error::Decode { format, offset, .. } = &e else {
                unreachable!()
            };
            assert_eq!(format, "csv");
            (e.to_string(), *offset)
        }
        Err(other) => panic!("expected a decode error, got {other:?}"),
        Ok(log) => panic!("expected an error, decoded {} channels", log.channels.len()),
    }
}

fn err(text: &str) -> String {
    error(text.as_bytes(), &DecodeOptions::default()).0
}

fn ts(ts: f64) -> DecodeOptions {
    DecodeOptions {
        sample_time: Some(ts),
        ..DecodeOptions::default()
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * b.abs().max(1.0)
}

#[test]
fn dryer_dat_decodes_to_1000_rows_of_two_columns_with_the_given_sample_time() {
    let log = decode_file("datasets/daisy/dryer.dat", &ts(0.08));
    assert_eq!(log.format, "csv");
    assert_eq!(log.channels.len(), 2);
    let (u, y) = (&log.channels[0], &log.channels[1]);
    assert_eq!((u.name.as_str(), y.name.as_str()), ("c1", "c2"));
    assert_eq!((u.len(), y.len()), (1000, 1000));
    assert_eq!(u.values[0], 6.41);
    assert_eq!(y.values[0], 4.7660989);
    // Last row of the file: "   6.4100000e+00\t   4.6830789e+00\t".
    assert_eq!(u.values[999], 6.41);
    assert_eq!(y.values[999], 4.6830789);
    assert_eq!(u.time[0], 0.0);
    assert!(close(u.time[999], 999.0 * 0.08));
    assert!(close(u.median_period().unwrap(), 0.08));
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    assert_eq!(log.metadata.info["separator"], "whitespace");
}

#[test]
fn dryer_dat_takes_column_names_from_the_options() {
    let options = DecodeOptions {
        columns: Some(vec!["u".into(), "y [V]".into()]),
        sample_time: Some(0.08),
        ..DecodeOptions::default()
    };
    let log = decode_file("datasets/daisy/dryer.dat", &options);
    assert!(log.channel("u").is_some());
    let y = log.channel("y").unwrap();
    assert_eq!(y.unit.as_deref(), Some("V"));
    assert_eq!(y.values[1], 4.7636589);
}

#[test]
fn a_column_count_that_does_not_match_the_file_names_both_counts() {
    let options = DecodeOptions {
        columns: Some(vec!["u".into(), "y".into(), "z".into()]),
        ..DecodeOptions::default()
    };
    let bytes = std::fs::read(data("datasets/daisy/dryer.dat")).unwrap();
    let (msg, _) = error(&bytes, &options);
    assert!(
        msg.contains("3 column names") && msg.contains("has 2 columns"),
        "{msg}"
    );
}

#[test]
fn a_headerless_file_without_sample_time_assumes_one_second_and_warns() {
    let log = decode("1 2\n3 4\n5 6\n");
    assert_eq!(log.channels[0].time, vec![0.0, 1.0, 2.0]);
    assert_eq!(log.channels[1].values, vec![2.0, 4.0, 6.0]);
    assert_eq!(log.warnings.len(), 1);
    assert!(
        log.warnings[0].contains("Ts = 1 s") && log.warnings[0].contains("--ts"),
        "{:?}",
        log.warnings
    );
}

#[test]
fn a_header_without_time_column_takes_time_from_the_sample_time() {
    let log = decode_bytes(b"u,y\n1,2\n3,4\n", &ts(0.5)).unwrap();
    assert_eq!(log.channels[0].time, vec![0.0, 0.5]);
    assert!(log.warnings.is_empty());
    let log = decode("u,y\n1,2\n3,4\n");
    assert!(
        log.warnings[0].contains("no time column"),
        "{:?}",
        log.warnings
    );
}

#[test]
fn a_header_csv_with_t_u_y_gives_two_channels_sharing_time() {
    let log = decode("t,u,y\n0.0,1.5,-2\n0.01,2.5,-3e-1\n0.02,3.5,4\n");
    assert_eq!(log.channels.len(), 2);
    let u = log.channel("u").unwrap();
    let y = log.channel("y").unwrap();
    assert_eq!(u.time, vec![0.0, 0.01, 0.02]);
    assert_eq!(y.time, u.time);
    assert_eq!(u.values, vec![1.5, 2.5, 3.5]);
    assert_eq!(y.values, vec![-2.0, -0.3, 4.0]);
    assert!(log.warnings.is_empty());
    assert_eq!(log.metadata.info["time"], "column `t`");
}

#[test]
fn semicolon_files_read_decimal_commas() {
    let log = decode("t;u;y\n0;1,5;2\n0,5;2,5;3.25\n");
    assert_eq!(log.metadata.info["separator"], "semicolon");
    assert_eq!(log.channel("u").unwrap().time, vec![0.0, 0.5]);
    assert_eq!(log.channel("u").unwrap().values, vec![1.5, 2.5]);
    assert_eq!(log.channel("y").unwrap().values, vec![2.0, 3.25]);
}

#[test]
fn whitespace_files_split_on_runs_of_blanks_and_tabs() {
    let log = decode("  time   u\t y\n 0  1 \t 2\n\n1\t3     4 \n");
    assert_eq!(log.metadata.info["separator"], "whitespace");
    assert_eq!(log.channel("u").unwrap().values, vec![1.0, 3.0]);
    assert_eq!(log.channel("y").unwrap().time, vec![0.0, 1.0]);
}

#[test]
fn tab_files_keep_names_with_spaces() {
    let log = decode("time [ms]\tgyr x [rad/s]\tgyr y\n0\t1\t2\n4\t3\t4\n");
    assert_eq!(log.metadata.info["separator"], "tab");
    let g = log.channel("gyr x").unwrap();
    assert_eq!(g.unit.as_deref(), Some("rad/s"));
    assert_eq!(g.time, vec![0.0, 0.004]);
}

#[test]
fn time_and_timestamp_are_found_ignoring_case() {
    let log = decode("u,TIME\n1,0\n2,1\n");
    assert_eq!(log.channels.len(), 1);
    assert_eq!(log.channel("u").unwrap().time, vec![0.0, 1.0]);
    let log = decode("Timestamp,u\n10,1\n20,2\n");
    assert_eq!(log.channel("u").unwrap().time, vec![10.0, 20.0]);
}

#[test]
fn a_chosen_time_column_wins_over_the_default_names() {
    let options = DecodeOptions {
        time_column: Some("clock".into()),
        ..DecodeOptions::default()
    };
    let log = decode_bytes(b"t,clock,y\n5,0,1\n4,1,2\n", &options).unwrap();
    let names: Vec<&str> = log.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, vec!["t", "y"]);
    assert_eq!(log.channels[0].time, vec![0.0, 1.0]);
    assert_eq!(log.channels[0].values, vec![5.0, 4.0]);
}

#[test]
fn a_chosen_time_column_absent_from_the_header_lists_the_columns() {
    let options = DecodeOptions {
        time_column: Some("clock".into()),
        ..DecodeOptions::default()
    };
    let (msg, _) = error(b"t,u,y\n0,1,2\n", &options);
    assert!(
        msg.contains("`clock`") && msg.contains("`t`, `u`, `y`"),
        "{msg}"
    );
}

#[test]
fn time_units_in_the_header_convert_to_seconds() {
    let log = decode("timestamp [us],u\n1000000,1\n1004000,2\n");
    assert_eq!(log.channels[0].time, vec![1.0, 1.004]);
    let msg = err("t [min],u\n0,1\n");
    assert!(msg.contains("unit `min`"), "{msg}");
}

#[test]
fn large_time_steps_without_unit_warn_about_microseconds() {
    let log = decode("timestamp,u\n1000000,1\n1004000,2\n");
    assert!(
        log.warnings.iter().any(|w| w.contains("[us]")),
        "{:?}",
        log.warnings
    );
}

#[test]
fn buck_id_csv_needs_its_time_column_named() {
    // `sampling_time` is not a default time name: without the option it is a channel and time
    // is assumed at 1 s with a warning.
    let log = decode_file("datasets/sysidentpy/buck_id.csv", &DecodeOptions::default());
    assert_eq!(log.channels.len(), 3);
    assert!(
        log.warnings[0].contains("no time column"),
        "{:?}",
        log.warnings
    );

    let options = DecodeOptions {
        time_column: Some("sampling_time".into()),
        ..DecodeOptions::default()
    };
    let log = decode_file("datasets/sysidentpy/buck_id.csv", &options);
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    let names: Vec<&str> = log.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, vec!["input", "y"]);
    let u = log.channel("input").unwrap();
    assert_eq!(u.len(), 1001);
    // First and last data rows: "0.0,2.21,14.0" and "0.01,2.2,15.6".
    assert_eq!((u.time[0], u.values[0]), (0.0, 2.21));
    assert_eq!((u.time[1000], u.values[1000]), (0.01, 2.2));
    assert_eq!(log.channel("y").unwrap().values[1000], 15.6);
    assert!((u.median_period().unwrap() - 1e-5).abs() < 1e-12);
}

#[test]
fn crlf_daisy_files_decode() {
    // heating_system.dat: "   0.00   9.000  129.320\r\n", 801 rows.
    let log = decode_file("datasets/daisy/heating_system.dat", &ts(2.0));
    assert_eq!(log.channels.len(), 3);
    assert_eq!(log.channels[2].len(), 801);
    assert_eq!(log.channels[2].values[0], 129.32);
}

#[test]
fn quoted_headers_lose_their_quotes_and_blanks() {
    let log = decode("\"t\", \" u [V] \",\"a, b\"\n0,\"1\",2\n1,3,4\n");
    let names: Vec<&str> = log.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, vec!["u", "a, b"]);
    assert_eq!(log.channels[0].unit.as_deref(), Some("V"));
    assert_eq!(log.channels[0].values, vec![1.0, 3.0]);
}

#[test]
fn comments_blank_lines_bom_and_a_trailing_separator_are_accepted() {
    let log =
        decode("\u{feff}# exported by a tool\n% matlab note\nt,u,\n\n0,1,\n  # mid comment\n1,2\n");
    assert_eq!(log.channel("u").unwrap().values, vec![1.0, 2.0]);
}

#[test]
fn nan_and_inf_cells_are_values_with_a_warning_naming_column_and_line() {
    let log = decode("t,u,y\n0,1,nan\n1,inf,2\n2,-Infinity,NaN\n");
    let u = log.channel("u").unwrap();
    assert!(u.values[1].is_infinite() && u.values[2] == f64::NEG_INFINITY);
    assert!(log.channel("y").unwrap().values[0].is_nan());
    assert_eq!(log.warnings.len(), 2, "{:?}", log.warnings);
    assert!(log.warnings[0].contains("`u`") && log.warnings[0].contains("line 3"));
    assert!(log.warnings[1].contains("`y`") && log.warnings[1].contains("line 2"));
}

#[test]
fn an_empty_header_name_becomes_its_column_number() {
    let log = decode(",a\n0,1\n1,2\n");
    assert!(log.channel("c1").is_some());
    assert!(log.warnings.iter().any(|w| w.contains("`c1`")));
}

// ---- bad input: one clear decode error each, never a panic ----

#[test]
fn an_empty_file_is_refused() {
    assert!(err("").contains("the file is empty"));
    assert!(err("\n  \n# only a comment\n").contains("only blank or comment lines"));
}

#[test]
fn a_header_without_data_rows_is_refused() {
    let msg = err("t,u,y\n# nothing\n");
    assert!(
        msg.contains("no data rows") && msg.contains("`t`, `u`, `y`"),
        "{msg}"
    );
}

#[test]
fn a_non_numeric_cell_names_line_column_and_text() {
    let (msg, offset) = error(b"t,u,y\n0,1,2\n1,abc,3\n", &DecodeOptions::default());
    assert!(
        msg.contains("line 3") && msg.contains("column `u`") && msg.contains("`abc`"),
        "{msg}"
    );
    assert_eq!(offset, Some(12));
}

#[test]
fn a_long_non_numeric_cell_is_truncated_in_the_message() {
    let long = "x".repeat(5000);
    let msg = err(&format!("t,u\n0,{long}\n"));
    assert!(msg.len() < 300 && msg.contains("xxx..."), "{msg}");
}

#[test]
fn a_ragged_row_names_its_line_and_field_counts() {
    let msg = err("t,u,y\n0,1,2\n1,2\n");
    assert!(
        msg.contains("line 3 has 2 fields") && msg.contains("3 columns"),
        "{msg}"
    );
    let msg = err("t,u,y\n0,1,2,3\n");
    assert!(msg.contains("line 2 has 4 fields"), "{msg}");
    let msg = err("1 2\n3\n");
    assert!(msg.contains("line 2 has 1 fields"), "{msg}");
}

#[test]
fn an_empty_cell_names_line_and_column() {
    let msg = err("t,u,y\n0,,2\n");
    assert!(
        msg.contains("line 2, column `u`: the cell is empty"),
        "{msg}"
    );
}

#[test]
fn binary_garbage_is_refused_as_not_csv() {
    let mut state = 12345u32;
    let garbage: Vec<u8> = (0..4000)
        .map(|_| {
            state = state.wrapping_mul(1_103_515_245).wrapping_add(12345);
            (state >> 16) as u8
        })
        .collect();
    assert!(!CsvDecoder.sniff(&garbage));
    let (msg, _) = error(&garbage, &DecodeOptions::default());
    assert!(msg.contains("not a CSV file"), "{msg}");
    let (msg, _) = error(b"t,u\n0,1\n1,\x00\x01\x02\n", &DecodeOptions::default());
    assert!(msg.contains("line 3 holds binary data"), "{msg}");
    let (msg, _) = error(b"\x00\x00\x00\x00", &DecodeOptions::default());
    assert!(msg.contains("line 1 holds binary data"), "{msg}");
}

#[test]
fn time_that_does_not_increase_names_the_line() {
    let msg = err("t,u\n0,1\n1,2\n1,3\n");
    assert!(
        msg.contains("line 4") && msg.contains("line 3") && msg.contains("strictly increase"),
        "{msg}"
    );
    let msg = err("t,u\n0,1\nnan,2\n");
    assert!(msg.contains("line 3") && msg.contains("finite"), "{msg}");
    let options = DecodeOptions {
        columns: Some(vec!["t".into(), "u".into()]),
        ..DecodeOptions::default()
    };
    let (msg, _) = error(b"# c\n5 1\n4 2\n", &options);
    assert!(msg.contains("line 3") && msg.contains("line 2"), "{msg}");
}

#[test]
fn a_line_over_the_limit_is_refused_without_reading_it_all() {
    let mut bytes = b"t,u\n".to_vec();
    bytes.extend(std::iter::repeat_n(b'1', MAX_LINE_BYTES + 10));
    let (msg, offset) = error(&bytes, &DecodeOptions::default());
    assert!(msg.contains("line 2 is longer than"), "{msg}");
    assert_eq!(offset, Some(4));
}

#[test]
fn too_many_columns_are_refused() {
    let header: Vec<String> = (0..10_001).map(|i| format!("c{i}")).collect();
    let msg = err(&format!("{}\n", header.join(",")));
    assert!(
        msg.contains("10001 columns") && msg.contains("10000 allowed"),
        "{msg}"
    );
}

#[test]
fn duplicate_names_are_refused() {
    let msg = err("t,u,u [V]\n0,1,2\n");
    assert!(msg.contains("columns 2 and 3 are both named `u`"), "{msg}");
}

#[test]
fn a_file_with_only_a_time_column_is_refused() {
    assert!(err("t\n0\n1\n").contains("only column is the time column"));
}

#[test]
fn invalid_utf8_is_refused_with_a_hint() {
    let msg = error(b"t,temp \xb0C\n0,1\n", &DecodeOptions::default()).0;
    assert!(msg.contains("line 1 is not UTF-8"), "{msg}");
}

#[test]
fn bad_options_are_invalid_arguments() {
    let e = decode_bytes(b"1 2\n", &ts(0.0)).unwrap_err();
    assert_eq!(e.field(), Some("sample_time"));
    let e = decode_bytes(b"1 2\n", &ts(f64::NAN)).unwrap_err();
    assert_eq!(e.field(), Some("sample_time"));
}

#[test]
fn sniff_accepts_text_and_refuses_binary() {
    assert!(CsvDecoder.sniff(b"t,u,y\n0,1,2\n"));
    assert!(CsvDecoder.sniff(b"   6.4100000e+00\t   4.7660989e+00\t\n"));
    assert!(CsvDecoder.sniff(b"# only a comment"));
    assert!(!CsvDecoder.sniff(b""));
    assert!(!CsvDecoder.sniff(b"   \n\n"));
    assert!(!CsvDecoder.sniff(b"ULog\x01\x12\x35\x01\x00\x00"));
    let ulog = std::fs::read(data("logs/px4/sample.ulg")).unwrap();
    assert!(!CsvDecoder.sniff(&ulog[..4096.min(ulog.len())]));
    let bin = std::fs::read(data("logs/ardupilot/log171.bin")).unwrap();
    assert!(!CsvDecoder.sniff(&bin[..4096.min(bin.len())]));
}

#[test]
fn every_daisy_file_decodes_without_error() {
    for (file, rows, cols) in [
        ("CD_player_arm.dat", 2048, 4),
        ("ballbeam.dat", 1000, 2),
        ("dryer2.dat", 867, 7),
        ("exchanger.dat", 4000, 3),
        ("flutter.dat", 1024, 2),
        ("robot_arm.dat", 1024, 2),
        ("powerplant.dat", 200, 12),
    ] {
        let log = decode_file(&format!("datasets/daisy/{file}"), &ts(1.0));
        assert_eq!(log.channels.len(), cols, "{file}");
        assert!(log.channels.iter().all(|c| c.len() == rows), "{file}");
    }
}

#[test]
fn truncated_inputs_never_panic() {
    let text = b"# c\n\"t\",u [V];x\n0,1,2\n1,\"2\",3\n2,nan,4";
    for n in 0..text.len() {
        let _ = decode_bytes(&text[..n], &DecodeOptions::default());
        let _ = CsvDecoder.sniff(&text[..n]);
    }
}

#[test]
fn a_long_line_with_its_newline_past_the_limit_is_refused() {
    let mut bytes = b"t,u\n0,".to_vec();
    bytes.extend(std::iter::repeat_n(b'1', MAX_LINE_BYTES + 10));
    bytes.extend(b"\n1,2\n");
    let (msg, offset) = error(&bytes, &DecodeOptions::default());
    assert!(msg.contains("line 2 is longer than"), "{msg}");
    assert_eq!(offset, Some(4));
}

/// Every value as `f64` bits, per channel, and the time vector.
fn bits(log: &FlightLog) -> Vec<Vec<u64>> {
    let mut out = vec![log.channels[0].time.iter().map(|t| t.to_bits()).collect()];
    out.extend(
        log.channels
            .iter()
            .map(|c| c.values.iter().map(|v| v.to_bits()).collect()),
    );
    out
}

#[test]
fn rows_the_fast_path_reads_equal_the_same_rows_read_by_the_general_path() {
    // Quoting every cell sends every row through the general (quoted) path; the plain file
    // takes the fast path. Cells cover blanks, signs, exponents, inf/nan, long mantissas,
    // and rows the fast path must hand over (a quote, a trailing blank before the newline).
    let cells = [
        ["0", " 1.5 ", "-2e-3"],
        ["0.004", "+.5", "1E+300"],
        ["0.008", "inf", "-NaN"],
        [
            "1.25e-2",
            "0.30000000000000004",
            "123456789012345678901234567890",
        ],
        ["0.016 ", "\t-0", "4.9e-324"],
    ];
    for sep in [",", ";", "\t"] {
        let mut plain = format!("t{sep}u{sep}y\n");
        let mut quoted = plain.clone();
        for (k, row) in cells.iter().enumerate() {
            let row: Vec<&str> = if sep == "\t" {
                row.iter().map(|c| c.trim_matches('\t')).collect()
            } else {
                row.to_vec()
            };
            plain.push_str(&row.join(sep));
            quoted.push_str(
                &row.iter()
                    .map(|c| format!("\"{c}\""))
                    .collect::<Vec<_>>()
                    .join(sep),
            );
            let end = if k % 2 == 0 { "\n" } else { "\r\n" };
            plain.push_str(end);
            quoted.push_str(end);
        }
        let fast = decode(&plain);
        let general = decode(&quoted);
        assert_eq!(fast.channels.len(), 2, "{sep:?}");
        assert_eq!(fast.channels[0].len(), cells.len(), "{sep:?}");
        assert_eq!(bits(&fast), bits(&general), "separator {sep:?}");
        assert_eq!(fast.channels[1].values[0], -2e-3);
    }
    // Whitespace files (no quotes there): blanks and tabs in runs, leading and trailing.
    let ws = decode("  1\t 2.5   -3\n2 \t4 5e1  \n");
    assert_eq!(ws.channels.len(), 3);
    assert_eq!(ws.channels[1].values, vec![2.5, 4.0]);
    assert_eq!(ws.channels[2].values, vec![-3.0, 50.0]);
}

#[test]
fn rows_the_fast_path_hands_over_still_get_the_general_errors() {
    for (text, want) in [
        (
            "t,u\n0,1\n1,1.5e\n",
            "line 3, column `u`: `1.5e` is not a number",
        ),
        ("t,u\n0,1\n1,\n", "line 3, column `u`: the cell is empty"),
        (
            "t,u\n0,1\n1,2,3\n",
            "line 3 has 3 fields but the table has 2 columns",
        ),
        (
            "t,u\n0,1\n1 2,3\n",
            "line 3, column `t`: `1 2` is not a number",
        ),
        (
            "t,u\n0,1\n0,3\n",
            "line 3: time `t` = 0 s is not after 0 s on line 2",
        ),
        ("1 2\n2 3x\n", "line 2, column `c2`: `3x` is not a number"),
        (
            "1 2\n2-3\n",
            "line 2 has 1 fields but the table has 2 columns",
        ),
    ] {
        let msg = err(text);
        assert!(msg.contains(want), "{text:?}: {msg}");
    }
    let mut latin1 = b"t,u\n0,1\n1,2\xe9\n".to_vec();
    let (msg, offset) = error(&latin1, &DecodeOptions::default());
    assert!(msg.contains("line 3 is not UTF-8"), "{msg}");
    assert_eq!(offset, Some(8));
    latin1 = b"t,u\n0,1\n# caf\xe9\n1,2\n".to_vec();
    let (msg, _) = error(&latin1, &DecodeOptions::default());
    assert!(msg.contains("line 3 is not UTF-8"), "{msg}");
}

#[test]
fn a_time_column_stepping_by_hundreds_of_seconds_warns_with_its_median_step() {
    // Steps 50, 150, 150, 150: median 150 s.
    let log = decode("t,u\n0,1\n50,2\n200,3\n350,4\n500,5\n");
    let warning = log
        .warnings
        .iter()
        .find(|w| w.contains("steps by"))
        .expect("a warning about the time steps");
    assert!(warning.contains("steps by 150 s (median)"), "{warning}");
    // Steps 50, 50, 150: median 50 s, no warning; nor with a unit on the header.
    for text in [
        "t,u\n0,1\n50,2\n100,3\n250,4\n",
        "t [ms],u\n0,1\n500,2\n1000,3\n",
    ] {
        let log = decode(text);
        assert!(
            !log.warnings.iter().any(|w| w.contains("steps by")),
            "{text:?}: {:?}",
            log.warnings
        );
    }
    // A given sample time unlike the median step is named with the median.
    let options = DecodeOptions {
        sample_time: Some(0.01),
        ..DecodeOptions::default()
    };
    let log = decode_bytes(b"t,u\n0,1\n0.02,2\n0.04,3\n", &options).unwrap();
    assert!(
        log.warnings
            .iter()
            .any(|w| w.contains("sample time 0.01 s was not used") && w.contains("0.02 s")),
        "{:?}",
        log.warnings
    );
}
