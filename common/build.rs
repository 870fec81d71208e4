//! Compiles proto/ltlzero.proto into prost types and tonic services with a pure-Rust
//! protobuf compiler (protox): no system `protoc` is needed. The file descriptor set is
//! kept too, for gRPC server reflection.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=../proto/ltlzero.proto");
    let descriptors = protox::compile(["ltlzero.proto"], ["../proto"])?;
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("ltlzero_descriptor.bin"), prost::Message::encode_to_vec(&descriptors))?;
    // An episode's step columns as `Bytes`: decoded as a view of the received buffer, not
    // copied out of it (10 KB a message on the gRPC data plane).
    tonic_prost_build::configure()
        .bytes(".ltlzero.v1.Episode.step_states")
        .bytes(".ltlzero.v1.Episode.step_policy")
        .compile_fds(descriptors)?;
    Ok(())
}
