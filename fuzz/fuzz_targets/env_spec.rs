//! Any text as a variant spec: parsed or refused, never a panic; a parsed spec builds, resets,
//! steps and solves.
#![no_main]

use libfuzzer_sys::fuzz_target;
use metaprl::env::{Env, parse_variants};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(specs) = parse_variants(text) else { return };
    for spec in specs.iter().take(4) {
        let _ = spec.to_string();
        let mut env = spec.make();
        let mut obs = vec![0.0; env.obs_dim()];
        env.reset(data.len() as u64, &mut obs);
        for (i, &b) in data.iter().enumerate().take(64) {
            if env.step(usize::from(b) % env.n_actions(), &mut obs).done() {
                env.reset(i as u64, &mut obs);
            }
        }
        if spec.size <= 8 {
            let _ = env.solve();
        }
    }
});
