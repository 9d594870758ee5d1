//! Epoch time bases (issue: a ROS 2 bag or a CSV with Unix times lost its samples to f64
//! rounding). The same signals written with times near zero and with Unix-epoch times give
//! bit-identical datasets, the nominal sample time, the origin in the metadata, and the ARX
//! estimate of numpy's least squares on the exact values.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::io::Cursor;

use sysid_core::signal::Rng;
use sysid_core::{Dataset, DatasetSpec, DecodeOptions, FitContext, FlightLog, RawParams};
use sysid_plugins::{FitRequest, decode_bytes, fit};

const N: usize = 2000;
/// 2023-11-14T22:13:20Z.
const EPOCH_S: u64 = 1_700_000_000;

/// `y(k) = 1.319 y(k-1) - 0.5 y(k-2) + 0.449 u(k-1) + 0.1 u(k-2) + 0.01 e(k)`, u a PRBS held 2
/// samples, 100 Hz.
fn signals() -> (Vec<f64>, Vec<f64>) {
    let mut rng = Rng::new(3);
    let u = rng.prbs(N, 1.0, 2);
    let e = rng.white(N, 0.01);
    let mut y = vec![0.0; N];
    for k in 2..N {
        y[k] = 1.319 * y[k - 1] - 0.5 * y[k - 2] + 0.449 * u[k - 1] + 0.1 * u[k - 2] + e[k];
    }
    (u, y)
}

fn csv(base_s: u64) -> Vec<u8> {
    let (u, y) = signals();
    let mut s = String::from("t,u,y\n");
    for k in 0..N {
        s.push_str(&format!(
            "{}.{:02},{:?},{:?}\n",
            base_s + k as u64 / 100,
            k % 100,
            u[k],
            y[k]
        ));
    }
    s.into_bytes()
}

/// A schemaless JSON topic `/sig` with `{"u": .., "y": ..}` every 10 ms from `base_ns`.
fn mcap(base_ns: u64) -> Vec<u8> {
    let (u, y) = signals();
    let mut buf = Vec::new();
    {
        let mut w = mcap::WriteOptions::new()
            .create(Cursor::new(&mut buf))
            .unwrap();
        let id = w.add_channel(0, "/sig", "json", &BTreeMap::new()).unwrap();
        for k in 0..N {
            let t = base_ns + k as u64 * 10_000_000;
            let payload = format!("{{\"u\": {:?}, \"y\": {:?}}}", u[k], y[k]);
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: k as u32,
                    log_time: t,
                    publish_time: t,
                },
                payload.as_bytes(),
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    buf
}

fn decode(bytes: &[u8], format: &str) -> FlightLog {
    decode_bytes(bytes, Some(format), &DecodeOptions::default()).unwrap()
}

fn channel(log: &FlightLog, field: &str) -> String {
    log.channels
        .iter()
        .map(|c| c.name.clone())
        .find(|n| n == field || n.ends_with(&format!("/{field}")))
        .unwrap()
}

fn dataset(log: &FlightLog) -> Dataset {
    let spec = DatasetSpec::new(vec![channel(log, "u")], channel(log, "y"));
    Dataset::from_log(log, &spec).unwrap()
}

/// `numpy.linalg.lstsq` on the exact values: `cargo test -p sysid-plugins --test epoch --
/// --ignored` writes /tmp/epoch.csv, then `"$ORACLE_PY" -c` with
/// `d = np.loadtxt('/tmp/epoch.csv', delimiter=',', skiprows=1); u, y = d[:,1], d[:,2];
/// k = np.arange(2, len(y)); A = np.column_stack([-y[k-1], -y[k-2], u[k-1], u[k-2]]);
/// np.linalg.lstsq(A, y[k], rcond=None)[0]`: a1, a2, b1, b2.
const NUMPY: [f64; 4] = [
    -1.3188241005394659,
    0.5000597716667381,
    0.44864226199948415,
    0.10016578992325752,
];

fn arx(log: &FlightLog) -> Vec<f64> {
    let req = FitRequest {
        method: "arx".into(),
        params: RawParams::new().with("na", 2).with("nb", 2).with("nk", 1),
        spec: DatasetSpec::new(vec![channel(log, "u")], channel(log, "y")),
        validation: None,
        mode: None,
        trim_unsafe: false,
    };
    let r = fit(log, &req, &FitContext::default()).unwrap();
    r.parameters.iter().map(|p| p.value).collect()
}

#[test]
fn csv_and_mcap_with_epoch_times_give_the_datasets_of_times_near_zero() {
    for (format, near, epoch) in [
        ("csv", csv(0), csv(EPOCH_S)),
        ("mcap", mcap(0), mcap(EPOCH_S * 1_000_000_000)),
    ] {
        let (a, b) = (decode(&near, format), decode(&epoch, format));
        let (da, db) = (dataset(&a), dataset(&b));
        assert_eq!(da.sample_time, 0.01, "{format}");
        assert_eq!(da.len(), N, "{format}");
        assert_eq!(da, db, "{format}: the epoch dataset differs");
        assert_eq!(
            b.metadata.origin.as_deref(),
            Some("2023-11-14T22:13:20.000000000Z"),
            "{format}"
        );
        assert_eq!(
            b.metadata.origin_ns,
            Some(EPOCH_S as i64 * 1_000_000_000),
            "{format}"
        );
        let (pa, pb) = (arx(&a), arx(&b));
        assert_eq!(pa, pb, "{format}");
        for (i, (v, r)) in pb.iter().zip(NUMPY).enumerate() {
            assert!(
                (v - r).abs() <= 1e-9 * r.abs(),
                "{format} {i}: {v} vs numpy {r}"
            );
        }
    }
}

#[test]
#[ignore = "writes the CSV numpy reads; run by hand"]
fn dump_the_epoch_csv() {
    std::fs::write("/tmp/epoch.csv", csv(EPOCH_S)).unwrap();
}
