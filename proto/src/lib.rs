//! `sysid-proto`: the gRPC API of sysid (package `sysid.v1`), generated from
//! `proto/sysid/v1/*.proto` by protox and tonic-prost-build at build time.
//!
//! This crate knows no domain types: the server and the client convert between these messages
//! and `sysid-core` types at their edges. It is also not a client: the typed client lives in
//! `sysid-client`.

/// Messages, clients and servers of package `sysid.v1`.
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod v1 {
    tonic::include_proto!("sysid.v1");
}

/// The encoded `FileDescriptorSet` of every sysid `.proto`, for gRPC server reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/sysid_descriptor.bin"));

/// JSON forms of the fields prost stores as plain integers (used by the generated serde derives).
pub mod json {
    /// A `JobState` field as its lowercase name (`"queued"`); reading also accepts the number.
    pub mod job_state {
        use serde::de::{self, Visitor};
        use serde::{Deserializer, Serializer};

        use crate::v1::JobState;

        /// The lowercase name of the state stored in `value` (`"unspecified"` for unknown numbers).
        pub fn name(value: i32) -> &'static str {
            match JobState::try_from(value).unwrap_or(JobState::Unspecified) {
                JobState::Unspecified => "unspecified",
                JobState::Queued => "queued",
                JobState::Running => "running",
                JobState::Succeeded => "succeeded",
                JobState::Failed => "failed",
                JobState::Cancelled => "cancelled",
            }
        }

        /// The state named `name` (`queued`, also `JOB_STATE_QUEUED`); `None` for unknown names.
        pub fn parse(name: &str) -> Option<JobState> {
            match name {
                "" | "unspecified" => Some(JobState::Unspecified),
                "queued" => Some(JobState::Queued),
                "running" => Some(JobState::Running),
                "succeeded" => Some(JobState::Succeeded),
                "failed" => Some(JobState::Failed),
                "cancelled" => Some(JobState::Cancelled),
                other => JobState::from_str_name(other),
            }
        }

        /// Serde `serialize_with`.
        pub fn serialize<S: Serializer>(value: &i32, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_str(name(*value))
        }

        /// Serde `deserialize_with`.
        pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<i32, D::Error> {
            struct StateVisitor;
            impl Visitor<'_> for StateVisitor {
                type Value = i32;
                fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                    f.write_str("a job state: queued, running, succeeded, failed or cancelled")
                }
                fn visit_str<E: de::Error>(self, v: &str) -> Result<i32, E> {
                    parse(v).map(|s| s as i32).ok_or_else(|| {
                        E::custom(format!(
                            "unknown job state `{v}`; use queued, running, succeeded, failed or cancelled"
                        ))
                    })
                }
                fn visit_i64<E: de::Error>(self, v: i64) -> Result<i32, E> {
                    i32::try_from(v)
                        .ok()
                        .filter(|v| JobState::try_from(*v).is_ok())
                        .ok_or_else(|| E::custom(format!("unknown job state number {v}")))
                }
                fn visit_u64<E: de::Error>(self, v: u64) -> Result<i32, E> {
                    self.visit_i64(i64::try_from(v).unwrap_or(i64::MAX))
                }
            }
            d.deserialize_any(StateVisitor)
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use crate::v1;

    #[test]
    fn json_uses_proto_field_names_and_lowercase_job_states() {
        let job = v1::Job {
            job_id: "j1".into(),
            state: v1::JobState::Queued as i32,
            ..Default::default()
        };
        let json = serde_json::to_value(&job).unwrap();
        assert_eq!(json["job_id"], "j1");
        assert_eq!(json["state"], "queued");
        let back: v1::Job = serde_json::from_value(json).unwrap();
        assert_eq!(back, job);
    }

    #[test]
    fn absent_json_fields_take_their_defaults_and_unknown_states_are_refused() {
        let req: v1::SubmitJobRequest =
            serde_json::from_str(r#"{"log_id": "l", "window": {"start": 1.5}}"#).unwrap();
        assert_eq!(req.log_id, "l");
        assert_eq!(req.window.unwrap().start, Some(1.5));
        assert!(req.params.is_empty());
        let err = serde_json::from_str::<v1::Job>(r#"{"state": "done"}"#).unwrap_err();
        assert!(
            err.to_string().contains("unknown job state `done`"),
            "{err}"
        );
    }
}
