#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| octex_fuzz::targets::mesh(data, "off"));
