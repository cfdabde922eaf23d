//! Generates the Rust bindings from `trompe.proto` and `scene.proto` (needs `protoc`:
//! Debian's `protobuf-compiler`, or set `PROTOC`).
fn main() -> std::io::Result<()> {
    println!("cargo:rerun-if-changed=trompe.proto");
    println!("cargo:rerun-if-changed=scene.proto");
    prost_build::Config::new().compile_protos(&["trompe.proto", "scene.proto"], &["."])
}
