//! The committed `include/emo.h` is the header cbindgen generates from this crate now (build.rs
//! writes it to OUT_DIR). Run with `EMO_BLESS=1` to rewrite the committed copy after a change.

use std::path::PathBuf;

const GENERATED: &str = include_str!(concat!(env!("OUT_DIR"), "/emo.h"));

#[test]
fn committed_header_is_the_generated_one() {
    let committed_path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../include/emo.h");
    if std::env::var_os("EMO_BLESS").is_some_and(|v| v == "1") {
        std::fs::write(&committed_path, GENERATED).expect("write include/emo.h");
        return;
    }
    let committed = std::fs::read_to_string(&committed_path).unwrap_or_default();
    assert!(
        committed == GENERATED,
        "include/emo.h differs from the header generated from emo-ffi/src; review the change and \
         regenerate it with `EMO_BLESS=1 cargo test -p emo-ffi --test header`"
    );
}

#[test]
fn header_declares_the_abi_version_and_every_call() {
    let abi = format!("#define EMO_ABI_VERSION {}", emo_ffi::EMO_ABI_VERSION);
    assert!(GENERATED.contains(&abi), "missing `{abi}`");
    let max = format!("#define EMO_MAX_FILE_LEN {}", emo_ffi::EMO_MAX_FILE_LEN);
    assert!(GENERATED.contains(&max), "missing `{max}`");
    for call in [
        "emo_version(void)",
        "emo_abi_version(void)",
        "emo_status_message(int32_t status)",
        "emo_last_error(void)",
        "emo_model_load(",
        "emo_model_load_file(",
        "emo_model_free(emo_model *model)",
        "emo_model_get_info(const emo_model *model",
        "emo_model_predict(const emo_model *model",
        "emo_model_predict_batch(const emo_model *model",
        "emo_model_act(const emo_model *model",
        "typedef struct emo_model emo_model;",
    ] {
        assert!(GENERATED.contains(call), "emo.h lacks `{call}`");
    }
}
