//! ROS 1 bags (format 2.0) and the ROS 1 serialization: the bag's records,
//! sans-io ([`records`]); its chunks, decompressed and indexed, sans-io
//! ([`chunk`]); the file reader over them ([`read`], [`stream`]); and
//! messages decoded from their `ros1msg` definitions into value trees
//! ([`decode`]).
//!
//! Format 1.2 bags are not read ([`crate::detect`] refuses them). ROS 1
//! bags are read, never written.

mod chunk;
mod decode;
mod read;
mod records;
mod stream;
#[cfg(test)]
mod tests;

pub use decode::decode_ros1_value;
pub(crate) use read::Ros1BagReader;
