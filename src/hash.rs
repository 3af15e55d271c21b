//! Content hashes that runs record to recognise their inputs when they resume or merge
//! (FNV-1a 64: stable, dependency-free, not cryptographic).

/// FNV-1a 64 of a sequence of bytes.
pub fn fnv1a64(bytes: impl IntoIterator<Item = u8>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// FNV-1a 64 of the bits of `values`, as 16 hex digits.
pub fn hash_f64(values: &[f64]) -> String {
    format!(
        "{:016x}",
        fnv1a64(values.iter().flat_map(|v| v.to_bits().to_le_bytes()))
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a64_matches_the_published_test_vectors() {
        // Fowler, Noll & Vo's test vectors for FNV-1a 64.
        assert_eq!(fnv1a64(*b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(*b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a64(*b"foobar"), 0x8594_4171_f739_67e8);
    }
}
