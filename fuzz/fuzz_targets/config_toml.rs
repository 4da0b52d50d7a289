//! Any text as a `--config` file: a configuration or a clear error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(cfg) = metaprl::experiment::resolve::from_toml_text(text, "fuzz.toml") {
        // What `train` writes back must read again as the same configuration.
        let again = toml::to_string(&cfg).expect("a config serialises");
        let back = metaprl::experiment::resolve::from_toml_text(&again, "again.toml").expect("round trip");
        assert_eq!(back, cfg);
    }
});
