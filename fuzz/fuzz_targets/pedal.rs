#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| unibidex_fuzz::pedal(data));
