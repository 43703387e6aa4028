//! Build script: with the `mujoco` feature, finds MuJoCo 3.17.0 in the checkout's
//! `third_party/mujoco` (put there by `scripts/setup-mujoco.sh`; `MUJOCO_DIR` overrides), compiles
//! the small C shim against its headers, links libmujoco and records its folder as an rpath, so
//! the tests, examples and benches of this crate run without `LD_LIBRARY_PATH`. Without the
//! feature it does nothing: the crate then needs no C library at all.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    #[cfg(feature = "mujoco")]
    mujoco::build();
}

#[cfg(feature = "mujoco")]
mod mujoco {
    use std::path::{Path, PathBuf};

    /// The MuJoCo release the bindings and the parity fixtures are for.
    const MUJOCO_VERSION: &str = "3.17.0";

    /// The MuJoCo folder: `MUJOCO_DIR` (absolute, or relative to the workspace root) or the
    /// workspace's `third_party/mujoco`.
    fn mujoco_dir() -> PathBuf {
        println!("cargo:rerun-if-env-changed=MUJOCO_DIR");
        let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
        // This crate sits one level below the workspace root.
        let root = manifest.parent().map(Path::to_path_buf).unwrap_or(manifest);
        match std::env::var_os("MUJOCO_DIR") {
            Some(dir) if Path::new(&dir).is_absolute() => PathBuf::from(dir),
            Some(dir) => root.join(dir),
            None => root.join("third_party").join("mujoco"),
        }
    }

    pub fn build() {
        let dir = mujoco_dir();
        let lib = dir.join("lib");
        let include = dir.join("include");
        let versioned = lib.join(format!("libmujoco.so.{MUJOCO_VERSION}"));
        let header = include.join("mujoco").join("mujoco.h");
        for needed in [&versioned, &lib.join("libmujoco.so"), &header] {
            if !needed.exists() {
                eprintln!(
                    "\nerror: emo-env's `mujoco` feature needs MuJoCo {MUJOCO_VERSION}, and {} is missing.\n\
                     Run `scripts/setup-mujoco.sh` from the workspace root (it fetches MuJoCo and the task \
                     files into third_party/mujoco), or set MUJOCO_DIR to a folder with the same layout.\n",
                    needed.display()
                );
                std::process::exit(1);
            }
        }
        for watched in [&versioned, &header] {
            println!("cargo:rerun-if-changed={}", watched.display());
        }
        println!("cargo:rerun-if-changed=csrc/shim.c");

        // The shim reads mjModel/mjData fields; compiling it against the very headers that came
        // with the library is what makes the field offsets right.
        cc::Build::new()
            .file("csrc/shim.c")
            .include(&include)
            .warnings(true)
            .extra_warnings(true)
            .compile("emo_mujoco_shim");

        println!("cargo:rustc-link-search=native={}", lib.display());
        println!("cargo:rustc-link-lib=dylib=mujoco");
        // An absolute rpath: test binaries live in target/*/deps, so $ORIGIN would not help.
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
        // Read by dependents' build scripts as DEP_MUJOCO_LIB_DIR (see Cargo.toml `links`).
        println!("cargo:lib_dir={}", lib.display());
        println!("cargo:rustc-env=EMO_MUJOCO_ASSETS={}", dir.join("assets").display());
    }
}
