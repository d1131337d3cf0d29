//! # nudge-proto: the `nudge.v1` wire protocol
//!
//! Generated from `proto/nudge/v1/nudge.proto` at build time by protox and
//! tonic-prost-build (no system `protoc`). [`FILE_DESCRIPTOR_SET`] is the
//! encoded descriptor set the servers publish through gRPC reflection.

#![allow(missing_docs, clippy::all)]

/// The `nudge.v1` package.
pub mod v1 {
    tonic::include_proto!("nudge.v1");
}

/// Encoded `FileDescriptorSet` of `nudge.v1`, for server reflection.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/nudge_v1_descriptor.bin"));
