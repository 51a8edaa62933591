//! SHA-256, the one implementation in the tree: file identities in the lake, content hashes of
//! skill graphs and plans, deterministic dataset splits.
//!
//! aws-lc's assembly SHA-256 instead of the `sha2` crate: hashing every ingested file is a full
//! pass over its bytes, and on CPUs without SHA-NI it is much faster than portable code
//! (`skillbase bench ingest` measures the hash pass alone).
//!
//! ```
//! assert_eq!(
//!     schema::sha256::hex(b"abc"),
//!     "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
//! );
//! ```

use aws_lc_rs::digest::{self, SHA256};

/// An incremental SHA-256.
pub struct Sha256(digest::Context);

impl Default for Sha256 {
    fn default() -> Self {
        Sha256::new()
    }
}

impl Sha256 {
    /// An empty hash.
    pub fn new() -> Sha256 {
        Sha256(digest::Context::new(&SHA256))
    }

    /// Adds `bytes`.
    pub fn update(&mut self, bytes: &[u8]) {
        self.0.update(bytes);
    }

    /// The digest.
    pub fn finish(self) -> [u8; 32] {
        let d = self.0.finish();
        let mut out = [0u8; 32];
        out.copy_from_slice(d.as_ref());
        out
    }

    /// The digest in lower-case hex.
    pub fn finish_hex(self) -> String {
        hex::encode(self.finish())
    }
}

/// The digest of `bytes`.
pub fn digest(bytes: &[u8]) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(bytes);
    h.finish()
}

/// The digest of `bytes` in lower-case hex.
pub fn hex(bytes: &[u8]) -> String {
    hex::encode(digest(bytes))
}
