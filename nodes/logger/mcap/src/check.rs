//! A log is input from outside: before the MCAP reader sees a byte, every
//! record's length is checked against the file, every chunk's size against
//! a bound and its CRC against its records, and every record inside a chunk
//! against the chunk. The reader then gets only the prefix that passed: a
//! damaged log reads like a truncated one, with the offset and what is
//! wrong, instead of aborting on a length field that asks for exabytes
//! (a single flipped bit did, in every log command: issue 14).

/// Largest chunk we decompress (bytes). Our writer cuts chunks at 4 MiB; a
/// single record may exceed that (a journal batch is at most the protocol's
/// 16 MiB payload), so 64 MiB leaves room without letting a forged size
/// allocate without bound.
pub const MAX_CHUNK_BYTES: u64 = 64 << 20;

const OP_CHUNK: u8 = 0x06;

/// Where the first damage is: (offset of the record, what is wrong).
#[derive(Debug, Clone, PartialEq)]
pub struct Damage {
    pub offset: usize,
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "damaged record at byte {}: {}", self.offset, self.what)
    }
}

fn u64_at(b: &[u8], i: usize) -> Option<u64> {
    b.get(i..i + 8)
        .map(|s| u64::from_le_bytes(s.try_into().expect("8 bytes")))
}

fn u32_at(b: &[u8], i: usize) -> Option<u32> {
    b.get(i..i + 4)
        .map(|s| u32::from_le_bytes(s.try_into().expect("4 bytes")))
}

/// Walk `records` ([opcode u8][length u64][body]…): every length within the
/// bytes. A cut-off last record is not damage here (the reader reports a
/// truncation); a length beyond the end with more data after it cannot be
/// told from a cut, so it ends the walk the same way.
fn walk(records: &[u8], base: usize, inside_chunk: bool) -> Result<usize, Damage> {
    let mut i = 0;
    while i < records.len() {
        let Some(len) = u64_at(records, i + 1) else {
            return if inside_chunk {
                Err(Damage {
                    offset: base + i,
                    what: "a record header cut off inside a chunk".into(),
                })
            } else {
                Ok(i)
            };
        };
        let end = (i as u64 + 9).checked_add(len);
        match end {
            Some(e) if e <= records.len() as u64 => {}
            _ if inside_chunk => {
                return Err(Damage {
                    offset: base + i,
                    what: format!(
                        "a record of {len} bytes in a chunk with {} left",
                        records.len() - i - 9
                    ),
                })
            }
            _ => return Ok(i),
        }
        if !inside_chunk && records[i] == OP_CHUNK {
            check_chunk(&records[i + 9..i + 9 + len as usize], base + i)?;
        }
        i += 9 + len as usize;
    }
    Ok(i)
}

/// A chunk's body: start u64, end u64, uncompressed size u64, CRC u32,
/// compression (u32 length + UTF-8), records length u64, records.
fn check_chunk(body: &[u8], offset: usize) -> Result<(), Damage> {
    let bad = |what: String| Damage { offset, what };
    let size = u64_at(body, 16).ok_or_else(|| bad("a chunk header cut off".into()))?;
    let crc = u32_at(body, 24).ok_or_else(|| bad("a chunk header cut off".into()))?;
    let clen = u32_at(body, 28).ok_or_else(|| bad("a chunk header cut off".into()))? as usize;
    let compression = body
        .get(32..32 + clen)
        .and_then(|s| std::str::from_utf8(s).ok())
        .ok_or_else(|| bad("a chunk's compression name is damaged".into()))?;
    let rlen = u64_at(body, 32 + clen).ok_or_else(|| bad("a chunk header cut off".into()))?;
    let start = 40 + clen;
    if rlen != (body.len() - start) as u64 {
        return Err(bad(format!(
            "a chunk says {rlen} bytes of records, it holds {}",
            body.len() - start
        )));
    }
    if size > MAX_CHUNK_BYTES {
        return Err(bad(format!(
            "a chunk of {size} bytes uncompressed (at most {MAX_CHUNK_BYTES})"
        )));
    }
    let packed = &body[start..];
    let plain = match compression {
        "" => packed.to_vec(),
        "zstd" => zstd::bulk::decompress(packed, size as usize)
            .map_err(|e| bad(format!("a chunk does not decompress: {e}")))?,
        other => return Err(bad(format!("a chunk compressed with `{other}`"))),
    };
    if plain.len() as u64 != size {
        return Err(bad(format!(
            "a chunk says {size} bytes uncompressed, it gives {}",
            plain.len()
        )));
    }
    if crc != 0 && crc32fast::hash(&plain) != crc {
        return Err(bad("a chunk's CRC does not match its records".into()));
    }
    walk(&plain, offset, true).map(|_| ())
}

/// The length of the prefix of `file` (an MCAP file, magic included) whose
/// records are sound, and the first damage after it, if any.
pub fn sound_prefix(file: &[u8]) -> (usize, Option<Damage>) {
    const MAGIC: usize = 8;
    if file.len() <= MAGIC {
        return (file.len(), None);
    }
    // Walk record by record, so the prefix ends before a damaged one.
    let mut i = MAGIC;
    while i < file.len() {
        match walk_one(file, i) {
            Ok(Some(next)) => i = next,
            // Cut off (or a length past the end): the reader sees the file
            // end there, and keeps the closing magic if that is what is left.
            Ok(None) if file.len() - i == MAGIC => return (file.len(), None),
            Ok(None) => return (i, None),
            Err(d) => return (i, Some(d)),
        }
    }
    (file.len(), None)
}

/// One top-level record at `i`: the offset after it, None when it is cut
/// off (or is the closing magic).
fn walk_one(file: &[u8], i: usize) -> Result<Option<usize>, Damage> {
    let rest = &file[i..];
    let Some(len) = u64_at(rest, 1) else {
        return Ok(None);
    };
    match (9u64).checked_add(len) {
        Some(e) if e <= rest.len() as u64 => {
            let n = walk(&rest[..e as usize], i, false)?;
            Ok(Some(i + n))
        }
        // No writer of ours makes a record this long (a chunk is cut at
        // 4 MiB): a length field, not a cut, is what is wrong.
        _ if len > MAX_RECORD_BYTES => Err(Damage {
            offset: i,
            what: format!(
                "a record of {len} bytes (at most {MAX_RECORD_BYTES}), {} left in the file: its length is damaged",
                rest.len()
            ),
        }),
        _ => Ok(None),
    }
}

/// Longest top-level record a log may hold (bytes): a chunk of at most
/// [`MAX_CHUNK_BYTES`] and its header, with room for incompressible data.
pub const MAX_RECORD_BYTES: u64 = 2 * MAX_CHUNK_BYTES;

/// Where the first chunk starts (after the header, metadata and
/// attachments a run's log begins with), every record before it within the
/// file: what [`crate::read_head`] reads without decompressing anything.
pub fn head_len(file: &[u8]) -> usize {
    let mut i = 8.min(file.len());
    while i < file.len() && file[i] != OP_CHUNK {
        match u64_at(&file[i..], 1).and_then(|l| (i as u64 + 9).checked_add(l)) {
            Some(e) if e <= file.len() as u64 => i = e as usize,
            _ => break,
        }
    }
    i
}
