//! Serialized FMU states: a versioned, checksummed blob that names the model it belongs to.
//!
//! Layout (little endian): magic `FMI2` | format version u16 | model state version u16 |
//! GUID length u16 | GUID bytes | payload length u32 | payload (postcard) | CRC-32 of all before.

use serde::{de::DeserializeOwned, Serialize};

const MAGIC: &[u8; 4] = b"FMI2";
const FORMAT_VERSION: u16 = 1;

/// Why a blob was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BlobError {
    #[error("blob of {0} bytes is too short to be an FMU state")]
    TooShort(usize),
    #[error("blob is not a serialized FMU state of this glue (bad magic)")]
    BadMagic,
    #[error("blob format version {0} is not {FORMAT_VERSION}")]
    FormatVersion(u16),
    #[error("model state version {found} does not match this FMU's {expected}")]
    StateVersion { found: u16, expected: u16 },
    #[error("blob belongs to another model (GUID {0})")]
    ForeignModel(String),
    #[error("blob declares {declared} bytes of payload but has {actual}")]
    Length { declared: usize, actual: usize },
    #[error("blob checksum mismatch (corrupted state)")]
    Checksum,
    #[error("blob payload does not decode: {0}")]
    Payload(#[source] postcard::Error),
    #[error("blob payload does not decode: {0} trailing bytes")]
    TrailingBytes(usize),
}

/// Writes `value` as a blob of the model with `guid` and `state_version`.
pub fn serialize<T: Serialize>(value: &T, guid: &str, state_version: u16) -> Vec<u8> {
    let payload =
        postcard::to_allocvec(value).expect("serializing plain data into a Vec cannot fail");
    let mut out = Vec::with_capacity(payload.len() + guid.len() + 20);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&state_version.to_le_bytes());
    out.extend_from_slice(&(guid.len() as u16).to_le_bytes());
    out.extend_from_slice(guid.as_bytes());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&payload);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Reads a blob written by [`serialize`] for the same model, refusing anything else.
pub fn deserialize<T: DeserializeOwned>(
    blob: &[u8],
    guid: &str,
    state_version: u16,
) -> Result<T, BlobError> {
    let mut r = Reader {
        rest: blob,
        total: blob.len(),
    };
    if r.take(4)? != MAGIC {
        return Err(BlobError::BadMagic);
    }
    let format = r.u16()?;
    if format != FORMAT_VERSION {
        return Err(BlobError::FormatVersion(format));
    }
    let found = r.u16()?;
    let guid_len = r.u16()? as usize;
    let blob_guid = r.take(guid_len)?;
    let payload_len = r.u32()? as usize;
    if r.rest.len() != payload_len + 4 {
        return Err(BlobError::Length {
            declared: payload_len,
            actual: r.rest.len().saturating_sub(4),
        });
    }
    let (body, crc) = blob.split_at(blob.len() - 4);
    if crc32fast::hash(body).to_le_bytes() != crc {
        return Err(BlobError::Checksum);
    }
    if blob_guid != guid.as_bytes() {
        return Err(BlobError::ForeignModel(
            String::from_utf8_lossy(blob_guid).into_owned(),
        ));
    }
    if found != state_version {
        return Err(BlobError::StateVersion {
            found,
            expected: state_version,
        });
    }
    let payload = r.take(payload_len)?;
    match postcard::take_from_bytes::<T>(payload) {
        Ok((value, [])) => Ok(value),
        Ok((_, extra)) => Err(BlobError::TrailingBytes(extra.len())),
        Err(e) => Err(BlobError::Payload(e)),
    }
}

struct Reader<'a> {
    rest: &'a [u8],
    total: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], BlobError> {
        if self.rest.len() < n {
            return Err(BlobError::TooShort(self.total));
        }
        let (head, tail) = self.rest.split_at(n);
        self.rest = tail;
        Ok(head)
    }
    fn u16(&mut self) -> Result<u16, BlobError> {
        Ok(u16::from_le_bytes(
            self.take(2)?.try_into().expect("two bytes"),
        ))
    }
    fn u32(&mut self) -> Result<u32, BlobError> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("four bytes"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GUID: &str = "{guid}";

    #[test]
    fn round_trip_is_bit_exact() {
        let v = (0.1f64, -0.0f64, f64::MIN_POSITIVE, 7u64);
        let blob = serialize(&v, GUID, 3);
        let back: (f64, f64, f64, u64) = deserialize(&blob, GUID, 3).unwrap();
        assert_eq!(back.0.to_bits(), v.0.to_bits());
        assert_eq!(back.1.to_bits(), v.1.to_bits());
        assert_eq!(back, v);
    }

    #[test]
    fn every_truncation_and_every_bit_flip_is_refused() {
        let blob = serialize(&(1.5f64, 2u32), GUID, 1);
        for n in 0..blob.len() {
            assert!(
                deserialize::<(f64, u32)>(&blob[..n], GUID, 1).is_err(),
                "truncated to {n}"
            );
        }
        for i in 0..blob.len() * 8 {
            let mut bad = blob.clone();
            bad[i / 8] ^= 1 << (i % 8);
            assert!(
                deserialize::<(f64, u32)>(&bad, GUID, 1).is_err(),
                "bit {i} flipped"
            );
        }
    }

    #[test]
    fn foreign_and_old_blobs_are_named() {
        let blob = serialize(&1u8, "{other}", 1);
        assert_eq!(
            deserialize::<u8>(&blob, GUID, 1),
            Err(BlobError::ForeignModel("{other}".into()))
        );
        let blob = serialize(&1u8, GUID, 1);
        assert_eq!(
            deserialize::<u8>(&blob, GUID, 2),
            Err(BlobError::StateVersion {
                found: 1,
                expected: 2
            })
        );
    }
}
