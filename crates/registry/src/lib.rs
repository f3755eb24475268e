//! RGS policy plugins in OCI registries (issue 22 §3).
//!
//! - [`reference`]: `oci://REGISTRY/REPO:TAG` and `oci://REGISTRY/REPO@sha256:DIGEST`;
//! - [`client`]: push and pull over the distribution API (oras-project's `oci-client`);
//! - [`cache`]: the content-addressed cache a boat runs from with no network;
//! - [`cosign`]: cosign's signature format (simple signing payloads at `sha256-HEX.sig`);
//! - [`keys`]: the keys that sign and verify (ECDSA P-256, PEM);
//! - [`trust`]: a plugin's signature against a programme's keys, for a pinned reference
//!   (from the registry, once, then the cache) or a local file (`FILE.sig` beside it).
//!
//! [`Resolver`] is what the engine's admission calls: a pinned reference to verified bytes.

pub mod cache;
pub mod client;
pub mod cosign;
pub mod error;
pub mod keys;
pub mod reference;
pub mod trust;

pub use cache::{CACHE_VAR, Cache, CachedPlugin};
pub use client::Client;
pub use error::RegistryError;
pub use keys::{PrivateKey, PublicKey, TrustedKeys};
pub use reference::Reference;
pub use trust::{Resolver, signature_file, verify_file};
