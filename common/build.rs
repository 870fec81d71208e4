//! Compiles proto/ltlzero.proto into prost types with a pure-Rust protobuf compiler
//! (protox): no system `protoc` is needed.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=../proto/ltlzero.proto");
    let descriptors = protox::compile(["ltlzero.proto"], ["../proto"])?;
    prost_build::Config::new().compile_fds(descriptors)?;
    Ok(())
}
