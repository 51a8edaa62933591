//! Byte readers for the two wire formats.
//!
//! - ROS 1: little-endian, packed (no alignment), strings as u32 length + bytes.
//! - CDR: a 4-byte encapsulation header (representation id, big-endian u16; then 2 option bytes),
//!   then the body in the byte order the id names. XCDR1 aligns each primitive to its size,
//!   XCDR2 to at most 4 bytes, both relative to the end of the header. Strings are u32 length
//!   (terminating NUL included) + bytes + NUL. XCDR2 puts a u32 `DHEADER` (byte length) before
//!   sequences and arrays of non-primitive elements; delimited CDR2 also before every struct.
//!   Parameter-list CDR (mutable types) is not read. Up to 3 padding bytes may follow the body.

use crate::{DecodeError, Encoding};

/// What a CDR encapsulation header says about the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cdr {
    /// Big-endian body.
    pub big_endian: bool,
    /// XCDR2 (at most 4-byte alignment, DHEADERs).
    pub xcdr2: bool,
    /// Delimited CDR2: every struct carries a DHEADER (appendable types).
    pub delimited: bool,
}

impl Cdr {
    /// Reads the representation identifier of a CDR payload's header.
    pub fn of_header(data: &[u8]) -> Result<Cdr, DecodeError> {
        let Some(h) = data.get(..4) else {
            return Err(DecodeError::Short { field: "CDR header".into(), needed: 4, len: data.len() });
        };
        let id = u16::from_be_bytes([h[0], h[1]]);
        // the ids Cyclone DDS and Fast-CDR write, and the XTypes aliases (0x10…)
        let (xcdr2, delimited) = match id {
            0x0000 | 0x0001 => (false, false),
            0x0006 | 0x0007 | 0x0010 | 0x0011 => (true, false),
            0x0008 | 0x0009 | 0x0014 | 0x0015 => (true, true),
            _ => return Err(DecodeError::Representation { id }),
        };
        Ok(Cdr { big_endian: id & 1 == 0, xcdr2, delimited })
    }
}

/// A cursor over one message's bytes.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
    /// Where alignment counts from (the end of the CDR header).
    origin: usize,
    big_endian: bool,
    /// Largest alignment (1: packed ROS 1; 8: XCDR1; 4: XCDR2).
    max_align: usize,
    /// CDR strings carry a terminating NUL in their length.
    nul: bool,
    /// XCDR2 DHEADERs before non-primitive sequences.
    xcdr2: bool,
    /// DHEADERs before structs.
    delimited: bool,
}

impl<'a> Reader<'a> {
    /// A reader for a payload in `encoding` (for CDR, past its header).
    pub fn new(data: &'a [u8], encoding: Encoding) -> Result<Reader<'a>, DecodeError> {
        Ok(match encoding {
            Encoding::Ros1 => Reader {
                data,
                pos: 0,
                origin: 0,
                big_endian: false,
                max_align: 1,
                nul: false,
                xcdr2: false,
                delimited: false,
            },
            Encoding::Cdr => {
                let c = Cdr::of_header(data)?;
                Reader {
                    data,
                    pos: 4,
                    origin: 4,
                    big_endian: c.big_endian,
                    max_align: if c.xcdr2 { 4 } else { 8 },
                    nul: true,
                    xcdr2: c.xcdr2,
                    delimited: c.delimited,
                }
            }
        })
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.data.len() - self.pos
    }

    /// Current offset in the payload.
    pub fn pos(&self) -> usize {
        self.pos
    }

    /// Whether the payload is CDR (trailing padding allowed) rather than ROS 1.
    pub fn is_cdr(&self) -> bool {
        self.nul
    }

    /// Whether sequences of non-primitive elements carry a DHEADER.
    pub fn xcdr2(&self) -> bool {
        self.xcdr2
    }

    /// Whether structs carry a DHEADER.
    pub fn delimited(&self) -> bool {
        self.delimited
    }

    /// Skips padding up to a multiple of `size` (capped at the format's largest alignment).
    pub fn align(&mut self, size: usize, field: &dyn Fn() -> String) -> Result<(), DecodeError> {
        let a = size.min(self.max_align);
        if a > 1 {
            let rel = self.pos - self.origin;
            let pad = (a - rel % a) % a;
            self.take(pad, field)?;
        }
        Ok(())
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize, field: &dyn Fn() -> String) -> Result<&'a [u8], DecodeError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len()).ok_or_else(|| DecodeError::Short {
            field: field(),
            needed: self.pos.saturating_add(n),
            len: self.data.len(),
        })?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    /// An aligned fixed-size primitive's bytes, in little-endian order.
    pub fn prim<const N: usize>(&mut self, field: &dyn Fn() -> String) -> Result<[u8; N], DecodeError> {
        self.align(N, field)?;
        let mut b: [u8; N] = self.take(N, field)?.try_into().expect("took N bytes");
        if self.big_endian {
            b.reverse();
        }
        Ok(b)
    }

    /// A u32 (lengths, DHEADERs).
    pub fn u32(&mut self, field: &dyn Fn() -> String) -> Result<u32, DecodeError> {
        self.prim::<4>(field).map(u32::from_le_bytes)
    }

    /// A length prefix, checked against the bytes left (`min_size` bytes per element at least).
    pub fn len(&mut self, min_size: usize, field: &dyn Fn() -> String) -> Result<usize, DecodeError> {
        let at = self.pos;
        let n = self.u32(field)?;
        let fits = (n as usize).checked_mul(min_size.max(1)).is_some_and(|b| b <= self.remaining());
        if !fits {
            return Err(DecodeError::Length { field: field(), count: u64::from(n), at });
        }
        Ok(n as usize)
    }

    /// A string (lossy UTF-8: a bad byte becomes U+FFFD instead of losing the message).
    pub fn string(&mut self, field: &dyn Fn() -> String) -> Result<String, DecodeError> {
        let n = self.len(1, field)?;
        let bytes = self.take(n, field)?;
        let bytes = if self.nul { bytes.strip_suffix(&[0]).unwrap_or(bytes) } else { bytes };
        Ok(String::from_utf8_lossy(bytes).into_owned())
    }
}
