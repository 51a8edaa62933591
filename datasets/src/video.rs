//! Camera frames as video files for the LeRobot export (`video: true`): each camera's frames of
//! a data file are piped, as raw RGB, into one `ffmpeg` process that writes an MP4.
//!
//! - The codec is H.264 (`libx264`), `yuv420p`, a key frame every 2 frames (LeRobot's GOP, so
//!   a frame decodes from at most one other), `crf` 18 (near lossless for rendered frames).
//! - `ffmpeg` is found as `$SKILLBASE_FFMPEG`, else `ffmpeg` on `PATH`.
//! - Frame `k` of a file plays at `k / fps`; an episode's `from_timestamp` is its first frame's.

use crate::segments::ExportError;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::thread::JoinHandle;

/// The codec in LeRobot's `video.codec` words, and the ffmpeg encoder that writes it.
pub(crate) const CODEC: (&str, &str) = ("h264", "libx264");
/// The pixel format of the encoded frames.
pub(crate) const PIX_FMT: &str = "yuv420p";

/// The ffmpeg to run: `$SKILLBASE_FFMPEG` or `ffmpeg` on `PATH`, checked.
pub(crate) fn find_ffmpeg() -> Result<PathBuf, ExportError> {
    let exe = std::env::var_os("SKILLBASE_FFMPEG").map(PathBuf::from).unwrap_or_else(|| "ffmpeg".into());
    check_ffmpeg(&exe)?;
    Ok(exe)
}

/// Runs `exe` once and asks it for the H.264 encoder.
fn check_ffmpeg(exe: &Path) -> Result<(), ExportError> {
    let out = Command::new(exe).args(["-hide_banner", "-encoders"]).stdin(Stdio::null()).output().map_err(|e| {
        ExportError::Ffmpeg(format!(
            "{} could not be run ({e}): video export needs ffmpeg (Debian: apt install ffmpeg; or set SKILLBASE_FFMPEG)",
            exe.display()
        ))
    })?;
    let listed = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() || !listed.lines().any(|l| l.split_whitespace().nth(1) == Some(CODEC.1)) {
        return Err(ExportError::Ffmpeg(format!(
            "{} has no {} encoder (an ffmpeg built without it)",
            exe.display(),
            CODEC.1
        )));
    }
    Ok(())
}

/// One MP4 being written by an ffmpeg child process.
pub(crate) struct VideoFile {
    path: PathBuf,
    child: Child,
    stdin: Option<ChildStdin>,
    stderr: Option<JoinHandle<String>>,
    frame_bytes: usize,
    /// Frames written so far.
    pub frames: u64,
}

/// What a video file is: its size (px) and frame rate.
#[derive(Debug, Clone, Copy)]
pub(crate) struct VideoShape {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Frames per second.
    pub fps: u32,
}

fn verr(path: &Path, message: String) -> ExportError {
    ExportError::Write { path: path.display().to_string(), message }
}

impl VideoFile {
    /// Starts ffmpeg writing `path` (its directory is created); an odd width or height is an
    /// error, as `yuv420p` halves both.
    pub fn start(ffmpeg: &Path, path: &Path, shape: VideoShape) -> Result<VideoFile, ExportError> {
        let VideoShape { width, height, fps } = shape;
        if width % 2 == 1 || height % 2 == 1 {
            return Err(verr(
                path,
                format!("a {width}×{height} px camera: {PIX_FMT} video needs an even width and height"),
            ));
        }
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(|e| verr(d, e.to_string()))?;
        }
        let mut child = Command::new(ffmpeg)
            .args(["-hide_banner", "-loglevel", "error", "-nostats", "-y"])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-s", &format!("{width}x{height}")])
            .args(["-framerate", &fps.to_string(), "-i", "pipe:0"])
            .args(["-c:v", CODEC.1, "-pix_fmt", PIX_FMT, "-g", "2", "-crf", "18", "-preset", "veryfast"])
            .args(["-movflags", "+faststart", "-f", "mp4"])
            .arg(path)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| verr(path, format!("starting {}: {e}", ffmpeg.display())))?;
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(|mut s| {
            std::thread::spawn(move || {
                let mut text = String::new();
                let _ = s.read_to_string(&mut text);
                text
            })
        });
        let frame_bytes = width as usize * height as usize * 3;
        Ok(VideoFile { path: path.to_path_buf(), child, stdin, stderr, frame_bytes, frames: 0 })
    }

    /// Appends one frame of RGB pixels (`width × height × 3` bytes).
    pub fn push(&mut self, rgb: &[u8]) -> Result<(), ExportError> {
        if rgb.len() != self.frame_bytes {
            let m = format!("a frame of {} bytes where the video's frames have {}", rgb.len(), self.frame_bytes);
            return Err(verr(&self.path, m));
        }
        let written = self.stdin.as_mut().map(|s| s.write_all(rgb));
        match written {
            Some(Ok(())) => {
                self.frames += 1;
                Ok(())
            }
            // ffmpeg quit: its own words say why
            _ => Err(self.stop().err().unwrap_or_else(|| verr(&self.path, "ffmpeg stopped reading frames".into()))),
        }
    }

    /// Ends the input and waits for ffmpeg to finish the file; returns the frames written.
    pub fn finish(mut self) -> Result<u64, ExportError> {
        self.stop()?;
        Ok(self.frames)
    }

    fn stop(&mut self) -> Result<(), ExportError> {
        drop(self.stdin.take());
        let status = self.child.wait().map_err(|e| verr(&self.path, format!("waiting for ffmpeg: {e}")))?;
        let said = self.stderr.take().and_then(|h| h.join().ok()).unwrap_or_default();
        if status.success() {
            Ok(())
        } else {
            Err(verr(&self.path, format!("ffmpeg failed ({status}): {}", said.trim())))
        }
    }
}

impl Drop for VideoFile {
    /// An export that fails midway does not leave ffmpeg running.
    fn drop(&mut self) {
        if self.stdin.is_some() {
            drop(self.stdin.take());
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn odd_sizes_are_refused_before_ffmpeg_runs() {
        let e = VideoFile::start(
            Path::new("/nonexistent/ffmpeg"),
            Path::new("/tmp/x.mp4"),
            VideoShape { width: 127, height: 96, fps: 10 },
        );
        let m = e.err().expect("an error").to_string();
        assert!(m.contains("127×96") && m.contains("even"), "{m}");
    }

    #[test]
    fn a_missing_ffmpeg_is_named_with_what_to_install() {
        let m = check_ffmpeg(Path::new("/nonexistent/ffmpeg")).expect_err("an error").to_string();
        assert!(m.contains("/nonexistent/ffmpeg") && m.contains("apt install ffmpeg"), "{m}");
    }
}
