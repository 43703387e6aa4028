//! `ModelConfig::with_toml`: emo-train's config layering and validation on arbitrary TOML text,
//! over the `default` preset. Inputs that are not UTF-8 are skipped.
//!
//! Errors are fine; panics are findings, and so is a config that validates but does not survive
//! the trip through `to_toml` (what a run saves beside its outputs) back into an equal config.
#![no_main]

use std::sync::OnceLock;

use emo_train::ModelConfig;
use libfuzzer_sys::fuzz_target;

fn base() -> ModelConfig {
    static BASE: OnceLock<ModelConfig> = OnceLock::new();
    BASE.get_or_init(ModelConfig::default_preset).clone()
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(config) = base().with_toml("fuzz", text) else { return };
    let saved = config.to_toml();
    match base().with_toml("saved", &saved) {
        Ok(again) => assert!(again == config, "to_toml round trip changed the config:\n{saved}"),
        Err(e) => panic!("a valid config's to_toml does not load back: {e}\n{saved}"),
    }
});
