//! Compiles proto/ltlzero.proto into prost types and tonic services with a pure-Rust
//! protobuf compiler (protox): no system `protoc` is needed. The file descriptor set is
//! kept too, for gRPC server reflection.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=../proto/ltlzero.proto");
    let descriptors = protox::compile(["ltlzero.proto"], ["../proto"])?;
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("ltlzero_descriptor.bin"), prost::Message::encode_to_vec(&descriptors))?;
    tonic_prost_build::configure().compile_fds(descriptors)?;
    Ok(())
}
