//! Build script: generates the C header from this crate's sources into `OUT_DIR/emo.h` with
//! cbindgen (configured by `cbindgen.toml`). The committed `include/emo.h` is compared with it by
//! `tests/header.rs`, which rewrites the committed copy when run with `EMO_BLESS=1`. Generating
//! into OUT_DIR rather than into the source tree keeps `cargo build` from touching tracked files.

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=src");
    println!("cargo:rerun-if-changed=cbindgen.toml");
    println!("cargo:rerun-if-changed=build.rs");
    let crate_dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap_or_default()).join("emo.h");
    let config = match cbindgen::Config::from_file(crate_dir.join("cbindgen.toml")) {
        Ok(config) => config,
        Err(e) => fail(&format!("cannot read cbindgen.toml: {e}")),
    };
    match cbindgen::Builder::new().with_crate(&crate_dir).with_config(config).generate() {
        Ok(bindings) => {
            bindings.write_to_file(&out);
        }
        Err(e) => fail(&format!("cbindgen could not generate emo.h: {e}")),
    }
}

fn fail(message: &str) -> ! {
    eprintln!("\nerror: {message}\n");
    std::process::exit(1);
}
