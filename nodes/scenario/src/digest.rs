//! FNV-1a 64: the one digest of railcosim (scenarios, per-step log digests),
//! with a fixed definition: no hasher seeds, the same on every machine.

pub const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// Continue the digest `h` over `bytes` (start from [`FNV_OFFSET`]).
pub fn fnv1a(bytes: &[u8], mut h: u64) -> u64 {
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(FNV_PRIME);
    }
    h
}

#[cfg(test)]
mod tests {
    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        // draft-eastlake-fnv: FNV-1a 64 of "" and of "a".
        assert_eq!(super::fnv1a(b"", super::FNV_OFFSET), 0xcbf29ce484222325);
        assert_eq!(super::fnv1a(b"a", super::FNV_OFFSET), 0xaf63dc4c8601ec8c);
    }
}
