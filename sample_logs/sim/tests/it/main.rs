//! The simulator's integration tests, in one binary: the fleet conventions
//! it can produce (`fleet`), and each of them analysed the way
//! `meshwatch analyze` does, the timing rule found from the log
//! (`conventions`); a man-in-the-middle on some links only (`links`).

mod conventions;
mod fleet;
mod links;
