//! The simulator's integration tests, in one binary: the fleet conventions
//! it can produce (`fleet`), and each of them analysed the way
//! `meshwatch analyze` does, the timing rule found from the log
//! (`conventions`).

mod conventions;
mod fleet;
