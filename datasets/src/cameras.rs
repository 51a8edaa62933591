//! Camera frames for the LeRobot export: a chunk's frames from the `images` table, as RGB PNG
//! files LeRobot decodes to `3 × H × W`, and their per-channel statistics.
//!
//! - A PNG in 8-bit RGB is kept byte for byte; any other PNG (grey, alpha, 16-bit, palette) and
//!   the raw ROS encodings `rgb8`, `bgr8`, `mono8` (rows `step` bytes apart) become 8-bit RGB PNG.
//! - A colour JPEG is kept as recorded (LeRobot decodes it), and decoded only for the statistics;
//!   a grey (or CMYK) JPEG becomes an RGB PNG, as LeRobot would otherwise give it one channel.
//! - Other formats are an error naming the camera and the format.

use crate::segments::ExportError;
use deltalake::arrow::array::{Array, ArrayRef, AsArray, BinaryArray, Int64Array, StringArray};
use deltalake::arrow::compute::cast;
use deltalake::arrow::datatypes::{DataType, Int64Type};
use deltalake::arrow::error::ArrowError;
use deltalake::datafusion::prelude::{col, lit, SessionContext};
use schema::image::{JPEG, PNG};
use serde_json::{json, Value};
use std::collections::HashMap;

/// A camera exported as `observation.images.<name>`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CameraFeature {
    /// The `camera` of the `images` table.
    pub name: String,
    /// Width (px) of its first frame.
    pub width: u32,
    /// Height (px) of its first frame.
    pub height: u32,
}

/// A camera's feature name in the dataset.
pub(crate) fn image_key(camera: &str) -> String {
    format!("observation.images.{camera}")
}

fn qerr(what: String) -> impl Fn(deltalake::datafusion::error::DataFusionError) -> ExportError {
    move |e| ExportError::Query(query::QueryError::Sql(format!("{what}: {e}")))
}

/// The cameras' sizes, from each one's first frame in the lake; an error names a camera without
/// frames and lists the cameras there are.
pub(crate) async fn camera_features(ctx: &SessionContext, names: &[String]) -> Result<Vec<CameraFeature>, ExportError> {
    if names.is_empty() {
        return Ok(vec![]);
    }
    let sql = "SELECT camera, first_value(width ORDER BY log_ns) AS w, first_value(height ORDER BY log_ns) AS h \
               FROM images GROUP BY camera ORDER BY camera";
    let batches = query::run_sql(ctx, sql, false).await?;
    let mut found: HashMap<String, (Option<i64>, Option<i64>)> = HashMap::new();
    let bad = arrow_err("images");
    for b in &batches {
        let (c, w, h) =
            (strings(b.column(0)).map_err(&bad)?, ints(b.column(1)).map_err(&bad)?, ints(b.column(2)).map_err(&bad)?);
        for i in 0..b.num_rows() {
            let get = |a: &Int64Array| (!a.is_null(i)).then(|| a.value(i));
            found.insert(c.value(i).to_string(), (get(&w), get(&h)));
        }
    }
    names
        .iter()
        .map(|n| match found.get(n) {
            Some((Some(w), Some(h))) if (1..=65535).contains(w) && (1..=65535).contains(h) => {
                Ok(CameraFeature { name: n.clone(), width: *w as u32, height: *h as u32 })
            }
            Some(_) => {
                Err(option(format!("camera {n:?}: its first frame has no width and height (an unknown image format?)")))
            }
            None => {
                let mut have: Vec<&str> = found.keys().map(String::as_str).collect();
                have.sort();
                let list = if have.is_empty() {
                    "none: were the runs simulated with --no-cameras?".to_string()
                } else {
                    have.join(", ")
                };
                Err(option(format!("camera {n:?}: no frames in the lake (cameras: {list})")))
            }
        })
        .collect()
}

/// A column as strings, integers or bytes, whatever view type the session read it as.
fn strings(a: &ArrayRef) -> Result<StringArray, ArrowError> {
    Ok(cast(a, &DataType::Utf8)?.as_string::<i32>().clone())
}

fn ints(a: &ArrayRef) -> Result<Int64Array, ArrowError> {
    Ok(cast(a, &DataType::Int64)?.as_primitive::<Int64Type>().clone())
}

fn binary(a: &ArrayRef) -> Result<BinaryArray, ArrowError> {
    Ok(cast(a, &DataType::Binary)?.as_binary::<i32>().clone())
}

fn arrow_err(what: &str) -> impl Fn(ArrowError) -> ExportError + '_ {
    move |e| ExportError::Query(query::QueryError::Sql(format!("{what}: {e}")))
}

/// An export option that cannot be met, in its own words.
pub(crate) fn option(message: String) -> ExportError {
    ExportError::Query(query::QueryError::Option(message))
}

/// One camera's frames of a chunk of runs, sorted by (run index, log time).
#[derive(Default)]
pub(crate) struct ImageStream {
    /// (run index, log time) per frame.
    pub keys: Vec<(i64, i64)>,
    formats: Vec<String>,
    sizes: Vec<(u32, u32)>,
    data: Vec<Vec<u8>>,
}

impl ImageStream {
    /// Frame `i` as an 8-bit RGB PNG (or the JPEG as recorded), with its RGB pixels if
    /// `pixels` (none for a JPEG). An 8-bit RGB PNG is passed through without decoding unless
    /// its pixels are asked for.
    pub fn frame(&self, camera: &str, i: u32, pixels: bool) -> Result<(Vec<u8>, Option<Vec<u8>>), ExportError> {
        let i = i as usize;
        let (w, h) = self.sizes[i];
        let data = &self.data[i];
        if !pixels && self.formats[i] == PNG && schema::image::is_rgb8_png(data) {
            return Ok((data.clone(), None));
        }
        to_png(&self.formats[i], w, h, data, pixels).map_err(|m| option(format!("camera {camera:?}: {m}")))
    }
}

impl ImageStream {
    /// Frame `i`'s size (px).
    pub fn size(&self, i: u32) -> (u32, u32) {
        self.sizes[i as usize]
    }
}

/// A frame whose size differs from the camera's first: a dataset's image feature has one shape.
pub(crate) fn size_changed(cam: &CameraFeature, got: (u32, u32)) -> ExportError {
    option(format!(
        "camera {:?}: a frame of {}×{} px in a camera whose first frame is {}×{} px (one image feature has one shape)",
        cam.name, got.0, got.1, cam.width, cam.height
    ))
}

/// One frame as loaded: (run index, log time), format, size, bytes.
type Loaded = ((i64, i64), String, (u32, u32), Vec<u8>);

/// Loads `camera`'s frames of `runs` (run id → index in the chunk).
pub(crate) async fn load_images(
    ctx: &SessionContext,
    camera: &str,
    runs: &HashMap<String, i64>,
) -> Result<ImageStream, ExportError> {
    let what = format!("images of camera {camera:?}");
    let df = ctx
        .table("images")
        .await
        .map_err(qerr(what.clone()))?
        .filter(col("camera").eq(lit(camera)))
        .map_err(qerr(what.clone()))?
        .filter(col("run_id").in_list(runs.keys().map(|r| lit(r.as_str())).collect(), false))
        .map_err(qerr(what.clone()))?
        .select_columns(&["run_id", "log_ns", "format", "width", "height", "data"])
        .map_err(qerr(what.clone()))?;
    let batches = df.collect().await.map_err(qerr(what.clone()))?;
    let mut rows: Vec<Loaded> = vec![];
    let bad = arrow_err(&what);
    for b in &batches {
        let (run, t, f) = (
            strings(b.column(0)).map_err(&bad)?,
            ints(b.column(1)).map_err(&bad)?,
            strings(b.column(2)).map_err(&bad)?,
        );
        let (w, h, d) =
            (ints(b.column(3)).map_err(&bad)?, ints(b.column(4)).map_err(&bad)?, binary(b.column(5)).map_err(&bad)?);
        for i in 0..b.num_rows() {
            let dim = |a: &Int64Array| if a.is_null(i) { 0 } else { a.value(i).clamp(0, i64::from(u32::MAX)) as u32 };
            let g = runs.get(run.value(i)).copied().unwrap_or(-1);
            rows.push(((g, t.value(i)), f.value(i).to_string(), (dim(&w), dim(&h)), d.value(i).to_vec()));
        }
    }
    rows.sort_by_key(|r| r.0);
    let mut s = ImageStream::default();
    for (k, f, wh, d) in rows {
        s.keys.push(k);
        s.formats.push(f);
        s.sizes.push(wh);
        s.data.push(d);
    }
    Ok(s)
}

/// One frame as an 8-bit RGB PNG (or a colour JPEG as recorded) and its pixels (a colour JPEG's
/// only if `pixels`).
fn to_png(format: &str, w: u32, h: u32, data: &[u8], pixels: bool) -> Result<(Vec<u8>, Option<Vec<u8>>), String> {
    match format {
        JPEG | "jpg" => {
            let colour = jpeg_is_rgb(data)?;
            if colour && !pixels {
                return Ok((data.to_vec(), None));
            }
            let (rgb, w, h) = decode_jpeg(data)?;
            let out = if colour { data.to_vec() } else { encode_png(w, h, &rgb)? };
            Ok((out, Some(rgb)))
        }
        PNG => {
            let (rgb, w, h, already) = decode_png(data)?;
            let png = if already { data.to_vec() } else { encode_png(w, h, &rgb)? };
            Ok((png, Some(rgb)))
        }
        "rgb8" | "bgr8" | "mono8" => {
            let rgb = raw_to_rgb(format, w, h, data)?;
            Ok((encode_png(w, h, &rgb)?, Some(rgb)))
        }
        other => Err(format!("frames in format {other:?} cannot be exported (png, jpeg, rgb8, bgr8 and mono8 can)")),
    }
}

/// A raw ROS image's pixels as RGB, rows `data.len() / h` bytes apart (the message's `step`).
fn raw_to_rgb(format: &str, w: u32, h: u32, data: &[u8]) -> Result<Vec<u8>, String> {
    let ch = if format == "mono8" { 1 } else { 3 };
    let (w, h) = (w as usize, h as usize);
    let step = data.len().checked_div(h).unwrap_or(0);
    if w == 0 || h == 0 || step < w * ch {
        return Err(format!("a {format} frame of {w}×{h} px has {} bytes", data.len()));
    }
    let mut out = Vec::with_capacity(w * h * 3);
    for row in data.chunks(step).take(h) {
        for px in row[..w * ch].chunks(ch) {
            match format {
                "mono8" => out.extend([px[0]; 3]),
                "bgr8" => out.extend([px[2], px[1], px[0]]),
                _ => out.extend_from_slice(px),
            }
        }
    }
    Ok(out)
}

/// Whether a JPEG decodes to three channels (its header, without decoding the image).
fn jpeg_is_rgb(data: &[u8]) -> Result<bool, String> {
    let mut dec = jpeg_decoder::Decoder::new(data);
    dec.read_info().map_err(|e| format!("a JPEG frame does not decode: {e}"))?;
    Ok(dec.info().is_some_and(|i| i.pixel_format == jpeg_decoder::PixelFormat::RGB24))
}

/// A JPEG's pixels as 8-bit RGB and its size.
fn decode_jpeg(data: &[u8]) -> Result<(Vec<u8>, u32, u32), String> {
    let mut dec = jpeg_decoder::Decoder::new(data);
    let px = dec.decode().map_err(|e| format!("a JPEG frame does not decode: {e}"))?;
    let info = dec.info().ok_or("a JPEG frame has no header")?;
    let rgb = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => px,
        jpeg_decoder::PixelFormat::L8 => px.iter().flat_map(|g| [*g; 3]).collect(),
        jpeg_decoder::PixelFormat::L16 => px.chunks(2).flat_map(|g| [g[0]; 3]).collect(),
        jpeg_decoder::PixelFormat::CMYK32 => px
            .chunks(4)
            .flat_map(|p| {
                let k = 255 - u16::from(p[3]);
                [p[0], p[1], p[2]].map(|c| ((255 - u16::from(c)) * k / 255) as u8)
            })
            .collect(),
    };
    Ok((rgb, u32::from(info.width), u32::from(info.height)))
}

/// A PNG's pixels as 8-bit RGB, its size, and whether it already was 8-bit RGB.
fn decode_png(data: &[u8]) -> Result<(Vec<u8>, u32, u32, bool), String> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(data));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut r = dec.read_info().map_err(|e| format!("a PNG frame does not decode: {e}"))?;
    let mut buf = vec![0; r.output_buffer_size().ok_or("a PNG frame is too large")?];
    let info = r.next_frame(&mut buf).map_err(|e| format!("a PNG frame does not decode: {e}"))?;
    buf.truncate(info.buffer_size());
    let already = r.info().color_type == png::ColorType::Rgb && r.info().bit_depth == png::BitDepth::Eight;
    let rgb = match info.color_type {
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        png::ColorType::Grayscale => buf.iter().flat_map(|g| [*g; 3]).collect(),
        png::ColorType::GrayscaleAlpha => buf.chunks(2).flat_map(|p| [p[0]; 3]).collect(),
        png::ColorType::Indexed => return Err("a palette PNG frame did not expand".into()),
    };
    Ok((rgb, info.width, info.height, already))
}

/// 8-bit RGB pixels as a PNG file.
pub(crate) fn encode_png(w: u32, h: u32, rgb: &[u8]) -> Result<Vec<u8>, String> {
    schema::image::encode_rgb_png(w, h, rgb).map_err(|e| e.to_string())
}

/// Per-channel statistics of sampled frames, from 256-bin histograms (exact for 8-bit pixels),
/// in LeRobot's layout: values in 0..1, each stat shaped `[3, 1, 1]`.
#[derive(Debug, Clone)]
pub(crate) struct ImageStats {
    hist: [[u64; 256]; 3],
    /// Frames exported (LeRobot's `count`).
    pub frames: u64,
}

impl Default for ImageStats {
    fn default() -> Self {
        ImageStats { hist: [[0; 256]; 3], frames: 0 }
    }
}

impl ImageStats {
    /// Adds one sampled frame's RGB pixels.
    pub fn add_pixels(&mut self, rgb: &[u8]) {
        for px in rgb.chunks_exact(3) {
            for (hist, v) in self.hist.iter_mut().zip(px) {
                hist[*v as usize] += 1;
            }
        }
    }

    /// Adds another's frames and pixels (histograms add: the merged statistics are exact).
    pub fn merge(&mut self, o: &ImageStats) {
        for (h, oh) in self.hist.iter_mut().zip(&o.hist) {
            for (a, b) in h.iter_mut().zip(oh) {
                *a += b;
            }
        }
        self.frames += o.frames;
    }

    /// Per stat (in [`IMAGE_STATS`] order), each channel's value in 0..1.
    pub fn values(&self) -> [[f64; 3]; 9] {
        let mut out = [[0.0; 3]; 9];
        for (c, h) in self.hist.iter().enumerate() {
            for (k, v) in channel_stats(h).into_iter().enumerate() {
                out[k][c] = v;
            }
        }
        out
    }

    /// The `stats.json` entry.
    pub fn to_json(&self) -> Value {
        let mut o = serde_json::Map::new();
        for (name, per_channel) in IMAGE_STATS.iter().zip(self.values()) {
            o.insert((*name).into(), json!(per_channel.map(|v| [[v]])));
        }
        o.insert("count".into(), json!([self.frames]));
        Value::Object(o)
    }
}

/// The statistics of an image feature, in the order [`ImageStats::values`] gives them.
const IMAGE_STATS: [&str; 9] = ["min", "max", "mean", "std", "q01", "q10", "q50", "q90", "q99"];

/// One channel's statistics from its 8-bit histogram, scaled to 0..1.
fn channel_stats(h: &[u64; 256]) -> [f64; 9] {
    let n = h.iter().sum::<u64>().max(1) as f64;
    let mean = h.iter().enumerate().map(|(v, c)| v as f64 * *c as f64).sum::<f64>() / n / 255.0;
    let var = h.iter().enumerate().map(|(v, c)| (v as f64 / 255.0 - mean).powi(2) * *c as f64).sum::<f64>() / n;
    let quant = |p: f64| {
        let target = p * (n - 1.0);
        let mut seen = 0u64;
        for (v, c) in h.iter().enumerate() {
            seen += c;
            if seen as f64 > target {
                return v as f64 / 255.0;
            }
        }
        1.0
    };
    let min = h.iter().position(|c| *c > 0).unwrap_or(0) as f64 / 255.0;
    let max = h.iter().rposition(|c| *c > 0).unwrap_or(0) as f64 / 255.0;
    [min, max, mean, var.sqrt(), quant(0.01), quant(0.10), quant(0.50), quant(0.90), quant(0.99)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_frames_become_rgb_png_with_their_row_padding_dropped() {
        // 2 × 2 bgr8 with 2 padding bytes per row
        let bgr = [1, 2, 3, 4, 5, 6, 0, 0, 7, 8, 9, 10, 11, 12, 0, 0];
        let (png, rgb) = to_png("bgr8", 2, 2, &bgr, true).unwrap();
        assert_eq!(rgb.unwrap(), vec![3, 2, 1, 6, 5, 4, 9, 8, 7, 12, 11, 10]);
        let (back, w, h, already) = decode_png(&png).unwrap();
        assert_eq!((back, w, h, already), (vec![3, 2, 1, 6, 5, 4, 9, 8, 7, 12, 11, 10], 2, 2, true));
        let (_, mono) = to_png("mono8", 2, 1, &[9, 200], true).unwrap();
        assert_eq!(mono.unwrap(), vec![9, 9, 9, 200, 200, 200]);
        assert!(to_png("rgb8", 4, 4, &[0; 10], true).unwrap_err().contains("4×4"));
        assert!(to_png("yuv422", 2, 2, &[0; 8], true).unwrap_err().contains("yuv422"));
    }

    /// JPEG frames written by Pillow: a colour one stays as recorded and decodes to (nearly)
    /// Pillow's pixels; a grey one becomes an RGB PNG of its pixels; garbage is an error.
    #[test]
    fn jpeg_frames_decode_for_the_stats_and_grey_ones_become_rgb_png() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let want: Value = serde_json::from_slice(&std::fs::read(dir.join("frames-jpeg-pillow.json")).unwrap()).unwrap();
        let near = |got: &[u8], key: &str| {
            let w: Vec<u8> = want[key].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as u8).collect();
            assert_eq!(got.len(), w.len(), "{key}");
            // two IDCTs may round differently by a step or two
            assert!(got.iter().zip(&w).all(|(a, b)| a.abs_diff(*b) <= 3), "{key}: {got:?} vs {w:?}");
        };
        let colour = std::fs::read(dir.join("frame-rgb-8x6.jpg")).unwrap();
        assert_eq!(schema::image::dimensions(&colour), Some((8, 6)));
        let (bytes, px) = to_png("jpeg", 8, 6, &colour, false).unwrap();
        assert_eq!((bytes == colour, px), (true, None), "kept as recorded, not decoded");
        let (bytes, px) = to_png("jpeg", 8, 6, &colour, true).unwrap();
        assert!(bytes == colour);
        near(&px.unwrap(), "rgb_pillow");
        let grey = std::fs::read(dir.join("frame-grey-8x6.jpg")).unwrap();
        let (bytes, px) = to_png("jpeg", 8, 6, &grey, false).unwrap();
        let (back, w, h, rgb8) = decode_png(&bytes).unwrap();
        assert_eq!((w, h, rgb8), (8, 6, true));
        assert_eq!(Some(back), px);
        near(&decode_png(&bytes).unwrap().0, "grey_pillow");
        assert!(to_png("jpeg", 8, 6, &grey[..20], true).is_err());
    }

    #[test]
    fn image_stats_are_per_channel_and_scaled_to_one() {
        let mut s = ImageStats::default();
        s.add_pixels(&[0, 255, 51, 0, 255, 51]);
        let j = s.to_json();
        assert_eq!(j["max"], json!([[[0.0]], [[1.0]], [[0.2]]]));
        assert_eq!(j["std"][0], json!([[0.0]]));
    }
}
