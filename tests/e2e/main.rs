//! End-to-end tests: they start the real `dme` binary, which starts one world-server
//! process and one process per robot talking over iceoryx2. Each test has its own run id
//! (so its own iceoryx2 prefix) and checks that no shared memory is left behind. No test
//! asserts a duration.

mod comm;
mod explore;
mod faults;
#[cfg(feature = "rerun")]
mod rerun;
mod smoke;
mod train;
mod util;
mod zenoh;
