//! Helpers that the test suites of every crate share (no test code of its own).

/// Cases per fuzz harness: `DME_FUZZ_CASES` if set (the long run documented in
/// `docs/RESULTS.md`, at least 10^6), else `default` (the short run in CI).
pub fn fuzz_cases(default: u32) -> u32 {
    std::env::var("DME_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
