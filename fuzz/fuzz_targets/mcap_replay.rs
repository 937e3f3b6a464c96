//! The MCAP log reader and the replay that rebuilds the map from it
//! (`cartomatic_server::fuzz::mcap_replay`).
#![no_main]

use std::sync::Once;

static HOOK: Once = Once::new();

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // libFuzzer's panic hook aborts on every panic, caught or not. The one panic the server
    // catches on purpose, the mcap reader's overflow on a corrupt chunk (see `read_mcap` in
    // server/src/log.rs), is let through to its `catch_unwind`; any other panic still aborts.
    HOOK.call_once(|| {
        let fuzzer_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let in_mcap_reader = info.location().is_some_and(|l| {
                l.file().contains("/mcap-") && l.file().ends_with("sans_io/linear_reader.rs")
            });
            if !in_mcap_reader {
                fuzzer_hook(info);
            }
        }));
    });
    cartomatic_server::fuzz::mcap_replay(data);
});
