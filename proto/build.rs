//! Compiles `sysid/v1/*.proto` with protox (pure Rust, so no system `protoc` is needed) and
//! writes the encoded descriptor set next to the generated code for server reflection.

use std::path::PathBuf;

const PROTOS: &[&str] = &[
    "sysid/v1/common.proto",
    "sysid/v1/estimators.proto",
    "sysid/v1/fleet.proto",
    "sysid/v1/jobs.proto",
    "sysid/v1/logs.proto",
    "sysid/v1/models.proto",
    "sysid/v1/tokens.proto",
];

/// OpenAPI schemas for the HTTP API's document, only when the `openapi` feature is on.
const OPENAPI_DERIVE: &str = "#[cfg_attr(feature = \"openapi\", derive(utoipa::ToSchema))]";

/// A `JobState` field (an i32 in prost) as its lowercase name in JSON and in the schema.
const JOB_STATE_FIELD: &str = "#[serde(with = \"crate::json::job_state\")] \
     #[cfg_attr(feature = \"openapi\", schema(value_type = JobState, default = \"unspecified\"))]";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    for proto in PROTOS {
        println!("cargo:rerun-if-changed={proto}");
    }
    println!("cargo:rerun-if-changed=build.rs");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR")?);
    let fds = protox::compile(PROTOS, ["."])?;
    std::fs::write(
        out_dir.join("sysid_descriptor.bin"),
        prost::Message::encode_to_vec(&fds),
    )?;
    tonic_prost_build::configure()
        // JSON for the HTTP API and `--json` output: snake_case field names (the proto names),
        // absent fields take their defaults, enums as lowercase strings.
        .message_attribute(
            ".sysid.v1",
            "#[derive(serde::Serialize, serde::Deserialize)] #[serde(default)]",
        )
        .enum_attribute(
            ".sysid.v1",
            "#[derive(serde::Serialize, serde::Deserialize)] #[serde(rename_all = \"lowercase\")]",
        )
        .message_attribute(".sysid.v1", OPENAPI_DERIVE)
        .enum_attribute(".sysid.v1", OPENAPI_DERIVE)
        // prost stores enum fields as i32; every enum field needs its string form here.
        .field_attribute(".sysid.v1.Job.state", JOB_STATE_FIELD)
        .field_attribute(".sysid.v1.ListJobsRequest.state", JOB_STATE_FIELD)
        .build_server(true)
        .build_client(true)
        .compile_fds(fds)?;
    Ok(())
}
