//! The trainer process (thin binary; the run loop lives in the library).
fn main() {}
