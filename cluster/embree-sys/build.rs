//! Links the system Embree 3 (Debian: `libembree-dev`).
fn main() {
    if let Ok(dir) = std::env::var("EMBREE_LIB_DIR") {
        println!("cargo:rustc-link-search=native={dir}");
    }
    println!("cargo:rerun-if-env-changed=EMBREE_LIB_DIR");
    println!("cargo:rustc-link-lib=dylib=embree3");
}
