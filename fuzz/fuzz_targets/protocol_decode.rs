//! Every wire message decode: the first byte picks the type (`dnaas_fuzz::WIRE_TYPES`), the
//! rest is the message (format-version byte first). Never a panic; a decoded value re-encodes
//! and decodes to itself.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Some((&selector, msg)) = data.split_first() {
        dnaas_fuzz::decode_as(selector, msg);
    }
});
