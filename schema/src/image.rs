//! Image headers: the width and height of a PNG or JPEG file, read without decoding it.
//!
//! ```
//! // the first 24 bytes of a PNG file of 3 × 2 pixels
//! let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\x0dIHDR".to_vec();
//! png.extend_from_slice(&3u32.to_be_bytes());
//! png.extend_from_slice(&2u32.to_be_bytes());
//! assert_eq!(schema::image::dimensions(&png), Some((3, 2)));
//! ```

/// The PNG file signature.
const PNG_SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";

/// The `format` of a PNG frame (`images.format`, `CompressedImage.format`).
pub const PNG: &str = "png";
/// The `format` of a JPEG frame.
pub const JPEG: &str = "jpeg";

/// Width and height (px) of a PNG or JPEG file, from its header; `None` for anything else or a
/// header cut short.
pub fn dimensions(data: &[u8]) -> Option<(u32, u32)> {
    if data.starts_with(PNG_SIGNATURE) {
        png(data)
    } else if data.starts_with(&[0xff, 0xd8]) {
        jpeg(data)
    } else {
        None
    }
}

/// The format of an encoded image by its signature: `png`, `jpeg`, or `None`.
pub fn format_of(data: &[u8]) -> Option<&'static str> {
    if data.starts_with(PNG_SIGNATURE) {
        Some(PNG)
    } else if data.starts_with(&[0xff, 0xd8]) {
        Some(JPEG)
    } else {
        None
    }
}

/// Whether a PNG file's header says 8-bit RGB (bit depth at byte 24, colour type 2 at byte 25).
pub fn is_rgb8_png(data: &[u8]) -> bool {
    png(data).is_some() && data.get(24) == Some(&8) && data.get(25) == Some(&2)
}

/// 8-bit RGB pixels, row by row, as a PNG file (fast deflate: the same pixels give the same
/// bytes).
pub fn encode_rgb_png(width: u32, height: u32, rgb: &[u8]) -> Result<Vec<u8>, ::png::EncodingError> {
    let mut out = Vec::with_capacity(rgb.len() / 4);
    let mut enc = ::png::Encoder::new(&mut out, width, height);
    enc.set_color(::png::ColorType::Rgb);
    enc.set_depth(::png::BitDepth::Eight);
    enc.set_compression(::png::Compression::Fast);
    let mut w = enc.write_header()?;
    w.write_image_data(rgb)?;
    w.finish()?;
    Ok(out)
}

fn be32(b: &[u8]) -> Option<u32> {
    Some(u32::from_be_bytes(b.get(..4)?.try_into().ok()?))
}

fn png(data: &[u8]) -> Option<(u32, u32)> {
    // signature, then the IHDR chunk: length, "IHDR", width, height
    (data.get(12..16)? == b"IHDR").then_some(())?;
    Some((be32(data.get(16..)?)?, be32(data.get(20..)?)?))
}

fn jpeg(data: &[u8]) -> Option<(u32, u32)> {
    let mut i = 2;
    loop {
        // a marker: 0xFF (fill bytes allowed), then its code
        while *data.get(i)? == 0xff && *data.get(i + 1)? == 0xff {
            i += 1;
        }
        (*data.get(i)? == 0xff).then_some(())?;
        let code = *data.get(i + 1)?;
        let len = usize::from(u16::from_be_bytes([*data.get(i + 2)?, *data.get(i + 3)?]));
        // start of frame (baseline, progressive, …; not DHT 0xC4, JPG 0xC8, DAC 0xCC)
        if (0xc0..=0xcf).contains(&code) && ![0xc4, 0xc8, 0xcc].contains(&code) {
            let h = u16::from_be_bytes([*data.get(i + 5)?, *data.get(i + 6)?]);
            let w = u16::from_be_bytes([*data.get(i + 7)?, *data.get(i + 8)?]);
            return Some((u32::from(w), u32::from(h)));
        }
        if len < 2 {
            return None;
        }
        i = i.checked_add(2 + len)?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jpeg_start_of_frame_gives_its_size_and_garbage_gives_none() {
        // SOI, an APP0 segment of 4 bytes, SOF0 with height 5 and width 7
        let jpg = [0xff, 0xd8, 0xff, 0xe0, 0, 4, 1, 2, 0xff, 0xc0, 0, 11, 8, 0, 5, 0, 7, 3];
        assert_eq!(dimensions(&jpg), Some((7, 5)));
        assert_eq!(format_of(&jpg), Some("jpeg"));
        assert_eq!(dimensions(&jpg[..9]), None);
        assert_eq!(dimensions(b"\xff\xd8\xff\xe0\x00\x00"), None);
        assert_eq!(dimensions(b"GIF89a"), None);
    }

    #[test]
    fn an_encoded_frame_reads_back_as_8_bit_rgb_of_its_size() {
        let png = encode_rgb_png(3, 2, &[7; 18]).unwrap();
        assert_eq!((dimensions(&png), format_of(&png), is_rgb8_png(&png)), (Some((3, 2)), Some(PNG), true));
    }
}
