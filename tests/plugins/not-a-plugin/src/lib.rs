//! A shared library with an ordinary C symbol and no trex root module.

#[unsafe(no_mangle)]
pub extern "C" fn not_a_trex_plugin() -> i32 {
    42
}
