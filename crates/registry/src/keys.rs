//! Keys in the formats cosign reads and writes unencrypted: a PEM `PUBLIC KEY` (PKIX,
//! `cosign public-key`, `openssl pkey -pubout`) to verify; a PEM `PRIVATE KEY` (PKCS#8,
//! `openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256`) or `EC PRIVATE KEY`
//! (SEC1) to sign. ECDSA P-256 with SHA-256, signatures ASN.1 DER, base64 in text.
//! cosign's own encrypted key (`ENCRYPTED SIGSTORE PRIVATE KEY`, scrypt + secretbox) is
//! not read.

use crate::error::RegistryError;
use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as B64;
use p256::ecdsa::signature::{Signer, Verifier};
use p256::ecdsa::{DerSignature, Signature, SigningKey, VerifyingKey};
use p256::pkcs8::{
    DecodePrivateKey, DecodePublicKey, EncodePrivateKey, EncodePublicKey, LineEnding,
};
use std::io::Read;
use std::path::{Path, PathBuf};

/// A public key to verify with, and the name it is known by in messages (its path).
#[derive(Debug, Clone)]
pub struct PublicKey {
    name: String,
    key: VerifyingKey,
}

impl PublicKey {
    /// Reads a PEM `PUBLIC KEY` (an EC P-256 key) from a file.
    pub fn load(path: &Path) -> Result<PublicKey, RegistryError> {
        let text = read_text(path)?;
        let why = |why: String| RegistryError::Key {
            path: path.to_path_buf(),
            why,
        };
        if text.contains("PRIVATE KEY-----") {
            return Err(why(
                "is a private key: trust names public keys (`openssl pkey -in KEY -pubout`)".into(),
            ));
        }
        let key = VerifyingKey::from_public_key_pem(text.trim()).map_err(|e| {
            why(format!(
                "is not a PEM `PUBLIC KEY` of an ECDSA P-256 key ({e})"
            ))
        })?;
        Ok(PublicKey {
            name: path.display().to_string(),
            key,
        })
    }

    /// The name in messages (the file it was read from).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The key as PEM `PUBLIC KEY`.
    pub fn to_pem(&self) -> String {
        self.key
            .to_public_key_pem(LineEnding::LF)
            .unwrap_or_default()
    }

    /// True when `signature_b64` (base64 of an ASN.1 DER ECDSA signature) signs `message`.
    pub fn verifies(&self, message: &[u8], signature_b64: &str) -> bool {
        let Ok(der) = B64.decode(signature_b64.trim()) else {
            return false;
        };
        let Ok(sig) = Signature::from_der(&der) else {
            return false;
        };
        self.key.verify(message, &sig).is_ok()
    }
}

/// A private key to sign with.
#[derive(Debug, Clone)]
pub struct PrivateKey {
    key: SigningKey,
}

impl PrivateKey {
    /// Reads an unencrypted PEM private key (PKCS#8 `PRIVATE KEY` or SEC1 `EC PRIVATE KEY`,
    /// curve P-256).
    pub fn load(path: &Path) -> Result<PrivateKey, RegistryError> {
        let text = read_text(path)?;
        let why = |why: String| RegistryError::Key {
            path: path.to_path_buf(),
            why,
        };
        if text.contains("-----BEGIN ENCRYPTED") {
            return Err(why(
                "is an encrypted private key (cosign's `ENCRYPTED SIGSTORE PRIVATE KEY` or an encrypted PKCS#8), which rgs does not read: sign with an unencrypted PKCS#8 P-256 key (`openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out KEY`), which `cosign import-key-pair --key KEY` also takes".into(),
            ));
        }
        let key = if text.contains("-----BEGIN EC PRIVATE KEY") {
            p256::SecretKey::from_sec1_pem(text.trim())
                .map(SigningKey::from)
                .map_err(|e| why(format!("is not a SEC1 P-256 private key ({e})")))?
        } else {
            SigningKey::from_pkcs8_pem(text.trim()).map_err(|e| {
                why(format!(
                    "is not a PKCS#8 PEM `PRIVATE KEY` of an ECDSA P-256 key ({e})"
                ))
            })?
        };
        Ok(PrivateKey { key })
    }

    /// A fresh key from the operating system's randomness (`/dev/urandom`).
    pub fn generate() -> Result<PrivateKey, RegistryError> {
        let path = PathBuf::from("/dev/urandom");
        let io = |source| RegistryError::Io {
            path: path.clone(),
            source,
        };
        let mut f = std::fs::File::open(&path).map_err(io)?;
        loop {
            let mut bytes = [0u8; 32];
            f.read_exact(&mut bytes).map_err(io)?;
            // A value outside the curve's scalar range (about 2^-32 of them) is drawn again.
            if let Ok(key) = SigningKey::from_slice(&bytes) {
                return Ok(PrivateKey { key });
            }
        }
    }

    /// The key as an unencrypted PKCS#8 PEM `PRIVATE KEY`.
    pub fn to_pem(&self) -> String {
        self.key
            .to_pkcs8_pem(LineEnding::LF)
            .map(|s| s.to_string())
            .unwrap_or_default()
    }

    /// Its public half, named `name`.
    pub fn public(&self, name: &str) -> PublicKey {
        PublicKey {
            name: name.to_string(),
            key: *self.key.verifying_key(),
        }
    }

    /// Base64 of the ASN.1 DER ECDSA P-256 / SHA-256 signature of `message` (RFC 6979,
    /// deterministic): what cosign writes in `dev.cosignproject.cosign/signature` and in a
    /// `sign-blob` signature file.
    pub fn sign(&self, message: &[u8]) -> String {
        let sig: Signature = self.key.sign(message);
        let der: DerSignature = sig.to_der();
        B64.encode(der.as_bytes())
    }
}

/// The public keys a programme trusts.
#[derive(Debug, Clone, Default)]
pub struct TrustedKeys {
    keys: Vec<PublicKey>,
}

impl TrustedKeys {
    /// The keys, in order.
    pub fn new(keys: Vec<PublicKey>) -> TrustedKeys {
        TrustedKeys { keys }
    }

    /// Their names (paths), for messages.
    pub fn names(&self) -> Vec<String> {
        self.keys.iter().map(|k| k.name.clone()).collect()
    }

    /// True when there is no key (nothing is required).
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// The first key that verifies `signature_b64` over `message`.
    pub fn verifier(&self, message: &[u8], signature_b64: &str) -> Option<&PublicKey> {
        self.keys
            .iter()
            .find(|k| k.verifies(message, signature_b64))
    }
}

fn read_text(path: &Path) -> Result<String, RegistryError> {
    let meta = std::fs::metadata(path).map_err(|source| RegistryError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if !meta.is_file() || meta.len() > 64 * 1024 {
        return Err(RegistryError::Key {
            path: path.to_path_buf(),
            why: "is not a key file (a regular file of at most 64 KiB)".into(),
        });
    }
    std::fs::read_to_string(path).map_err(|source| RegistryError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signs_and_verifies_round_trip() {
        let k = PrivateKey::generate().unwrap();
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("k.pem"), k.to_pem()).unwrap();
        std::fs::write(dir.path().join("k.pub"), k.public("k").to_pem()).unwrap();
        let k2 = PrivateKey::load(&dir.path().join("k.pem")).unwrap();
        let p = PublicKey::load(&dir.path().join("k.pub")).unwrap();
        let sig = k2.sign(b"payload");
        assert!(p.verifies(b"payload", &sig));
        assert!(!p.verifies(b"payloaD", &sig));
        let other = PrivateKey::generate().unwrap().public("other");
        assert!(!other.verifies(b"payload", &sig));
        // DER: a SEQUENCE of two INTEGERs.
        let der = B64.decode(&sig).unwrap();
        assert_eq!(der[0], 0x30);
        assert!(PublicKey::load(&dir.path().join("k.pem")).is_err());
    }

    #[test]
    fn refuses_encrypted_keys() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cosign.key");
        std::fs::write(
            &p,
            "-----BEGIN ENCRYPTED SIGSTORE PRIVATE KEY-----\nAAAA\n-----END ENCRYPTED SIGSTORE PRIVATE KEY-----\n",
        )
        .unwrap();
        let e = PrivateKey::load(&p).unwrap_err().to_string();
        assert!(e.contains("encrypted"), "{e}");
    }
}
