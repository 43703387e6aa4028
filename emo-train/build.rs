//! With the `mujoco` feature, puts libmujoco's folder into this package's binaries' rpath
//! (emo-env's build script can only do that for its own), so `emo-train eval` runs without
//! `LD_LIBRARY_PATH`.
fn main() {
    if let Ok(dir) = std::env::var("DEP_MUJOCO_LIB_DIR") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
