//! Prometheus metrics served at `/metrics` (text exposition format).
//!
//! | Family | Type | Labels | Meaning |
//! |---|---|---|---|
//! | `sysid_requests_total` | counter | `api` (`grpc`, `http`), `method`, `status` | finished requests |
//! | `sysid_request_duration_seconds` | histogram | `api`, `method` | time to the end of the response |
//! | `sysid_fit_duration_seconds` | histogram | `estimator`, `state` | wall time of one fit |
//! | `sysid_jobs` | gauge | `state` | jobs in the queue by state, read from the database at scrape time |
//!
//! Labelled families appear in the exposition once they have a sample; `sysid_jobs` always
//! lists every state. `method` is the gRPC method path (`sysid.v1.LogService/UploadLog`) or the HTTP route
//! template (`GET /api/v1/logs/{log_id}`), never a raw URI, so a client cannot grow the label
//! set: unknown gRPC methods and unmatched HTTP paths count as `unknown`.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{Histogram, exponential_buckets};
use prometheus_client::registry::Registry;

/// The job states reported by `sysid_jobs` (each appears, with 0 when no job has it).
pub const JOB_STATES: [&str; 5] = ["queued", "running", "succeeded", "failed", "cancelled"];

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RequestLabels {
    api: &'static str,
    method: String,
    status: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RouteLabels {
    api: &'static str,
    method: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct FitLabels {
    estimator: String,
    state: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct StateLabels {
    state: String,
}

type HistogramFamily<L> = Family<L, Histogram, fn() -> Histogram>;

/// The server's metric families and their registry.
pub struct Metrics {
    registry: Registry,
    requests: Family<RequestLabels, Counter>,
    request_seconds: HistogramFamily<RouteLabels>,
    fit_seconds: HistogramFamily<FitLabels>,
    jobs: Family<StateLabels, Gauge>,
}

fn request_histogram() -> Histogram {
    // 100 µs .. ~6.5 s: GetLatestModel answers in well under a millisecond, uploads take seconds.
    Histogram::new(exponential_buckets(0.0001, 2.0, 17))
}

fn fit_histogram() -> Histogram {
    // 10 ms .. ~20 min: small ARX fits to long frequency sweeps.
    Histogram::new(exponential_buckets(0.01, 2.0, 18))
}

impl Default for Metrics {
    fn default() -> Self {
        let mut registry = Registry::with_prefix("sysid");
        let requests = Family::<RequestLabels, Counter>::default();
        let request_seconds: HistogramFamily<RouteLabels> =
            Family::new_with_constructor(request_histogram);
        let fit_seconds: HistogramFamily<FitLabels> = Family::new_with_constructor(fit_histogram);
        let jobs = Family::<StateLabels, Gauge>::default();
        registry.register(
            "requests",
            "Finished API requests by API, method and status",
            requests.clone(),
        );
        registry.register(
            "request_duration_seconds",
            "Time from request to the end of the response, by API and method",
            request_seconds.clone(),
        );
        registry.register(
            "fit_duration_seconds",
            "Wall time of one fit, by estimator and final job state",
            fit_seconds.clone(),
        );
        registry.register("jobs", "Jobs by state", jobs.clone());
        for state in JOB_STATES {
            jobs.get_or_create(&StateLabels {
                state: state.into(),
            })
            .set(0);
        }
        Metrics {
            registry,
            requests,
            request_seconds,
            fit_seconds,
            jobs,
        }
    }
}

impl Metrics {
    /// Records one finished fit of `estimator` taking `seconds`, ending in `state`.
    pub fn fit_finished(&self, estimator: &str, state: &str, seconds: f64) {
        self.fit_seconds
            .get_or_create(&FitLabels {
                estimator: estimator.into(),
                state: state.into(),
            })
            .observe(seconds);
    }

    /// Records one finished request: `api` is `grpc` or `http`, `method` a bounded name (see
    /// the module docs), `status` the gRPC code name or the HTTP status number.
    pub fn request_finished(&self, api: &'static str, method: &str, status: &str, seconds: f64) {
        self.requests
            .get_or_create(&RequestLabels {
                api,
                method: method.into(),
                status: status.into(),
            })
            .inc();
        self.request_seconds
            .get_or_create(&RouteLabels {
                api,
                method: method.into(),
            })
            .observe(seconds);
    }

    /// Sets `sysid_jobs` from `(state, count)` pairs; states not listed read 0.
    pub fn set_job_counts(&self, counts: &[(String, i64)]) {
        for state in JOB_STATES {
            let n = counts
                .iter()
                .filter(|(s, _)| s == state)
                .map(|(_, n)| *n)
                .sum();
            self.jobs
                .get_or_create(&StateLabels {
                    state: state.into(),
                })
                .set(n);
        }
    }

    /// The text exposition of every family.
    pub fn encode(&self) -> String {
        let mut out = String::new();
        // Writing into a String cannot fail; an error would only mean a bug in the encoder.
        if let Err(e) = prometheus_client::encoding::text::encode(&mut out, &self.registry) {
            tracing::error!(error = %e, "cannot encode metrics");
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_family_appears_in_the_exposition_with_its_labels() {
        let m = Metrics::default();
        m.fit_finished("arx", "succeeded", 0.25);
        m.request_finished("grpc", "sysid.v1.LogService/GetLog", "OK", 0.001);
        m.set_job_counts(&[("queued".into(), 3), ("failed".into(), 1)]);
        let text = m.encode();
        assert!(
            text.contains(
                "sysid_fit_duration_seconds_count{estimator=\"arx\",state=\"succeeded\"} 1"
            ),
            "{text}"
        );
        assert!(
            text.contains(
                "sysid_requests_total{api=\"grpc\",method=\"sysid.v1.LogService/GetLog\",status=\"OK\"} 1"
            ),
            "{text}"
        );
        assert!(text.contains("sysid_jobs{state=\"queued\"} 3"), "{text}");
        assert!(text.contains("sysid_jobs{state=\"running\"} 0"), "{text}");
        assert!(
            text.contains("sysid_request_duration_seconds_bucket"),
            "{text}"
        );
        assert!(text.ends_with("# EOF\n"), "{text}");
    }
}
