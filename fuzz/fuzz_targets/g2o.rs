#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| graphslam_fuzz::run("g2o", data));
