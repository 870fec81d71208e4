//! Transports between actors and learners. Only this module knows about the wire format.
//!
//! - [`wire`]: episodes and weights to and from the protobuf messages of
//!   proto/ltlzero.proto, with every check a receiver must make before trusting them.
//!
//! The gRPC and shared-memory transports that carry these bytes are the next step.

pub mod wire;
