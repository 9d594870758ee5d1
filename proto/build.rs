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
        .build_server(true)
        .build_client(true)
        .compile_fds(fds)?;
    Ok(())
}
