#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    firefield_fuzz_harness::enforce(firefield_fuzz_harness::proto_grid_update(data));
});
