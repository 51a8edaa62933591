//! A small software rasterizer for the simulated cameras: flat-shaded boxes seen through a
//! pinhole camera, with a depth buffer, encoded as PNG.
//!
//! ```
//! use replay::render::{Box3, Camera, Frame};
//! let cam = Camera::looking_at([0.3, -0.3, 0.3], [0.0, 0.0, 0.0], 64, 48, 60.0);
//! let mut frame = Frame::new(64, 48, [200, 200, 200]);
//! frame.draw(&cam, &Box3::axis_aligned([-0.02, -0.02, 0.0], [0.02, 0.02, 0.04], [200, 30, 30]));
//! let png = frame.to_png().unwrap();
//! assert_eq!(&png[1..4], b"PNG");
//! ```
//!
//! Everything is in metres in one right-handed frame with z up (the simulator uses the plate's).
//! The camera follows the optical convention: x right, y down, z forward.

/// A 3-vector (m).
pub type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn scale(a: V3, k: f64) -> V3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn unit(a: V3) -> V3 {
    let n = dot(a, a).sqrt();
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        a
    }
}

/// A box with its own orientation: centre, three orthonormal axes and half-extents along them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Box3 {
    /// Centre (m).
    pub center: V3,
    /// The box's axes, orthonormal.
    pub axes: [V3; 3],
    /// Half-extent along each axis (m).
    pub half: V3,
    /// Colour (sRGB).
    pub color: [u8; 3],
}

impl Box3 {
    /// The box between corners `lo` and `hi`, aligned with the frame's axes.
    pub fn axis_aligned(lo: V3, hi: V3, color: [u8; 3]) -> Box3 {
        Box3 {
            center: scale(add(lo, hi), 0.5),
            axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            half: scale(sub(hi, lo), 0.5),
            color,
        }
    }

    /// This box turned by `angle` (rad) about the unit axis `k` through its centre.
    pub fn rotated(mut self, k: V3, angle: f64) -> Box3 {
        let (s, c) = angle.sin_cos();
        let k = unit(k);
        // Rodrigues' rotation of each axis
        for a in self.axes.iter_mut() {
            let v = *a;
            *a = add(add(scale(v, c), scale(cross(k, v), s)), scale(k, dot(k, v) * (1.0 - c)));
        }
        self
    }

    /// This box moved by `d` (m).
    pub fn moved(mut self, d: V3) -> Box3 {
        self.center = add(self.center, d);
        self
    }

    /// The corner at signs `(sx, sy, sz)` (each ±1).
    fn corner(&self, s: [f64; 3]) -> V3 {
        let mut p = self.center;
        for ((axis, sign), half) in self.axes.iter().zip(s).zip(self.half) {
            p = add(p, scale(*axis, sign * half));
        }
        p
    }
}

/// A pinhole camera: intrinsics and its pose (optical frame: x right, y down, z forward).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal lengths and principal point (px).
    pub fx: f64,
    /// Vertical focal length (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// Camera origin in the world frame (m).
    pub origin: V3,
    /// Rows of the world-to-camera rotation: the camera's x, y and z axes in the world frame.
    pub rot: [V3; 3],
}

impl Camera {
    /// A camera at `eye` looking at `target` with z up, horizontal field of view `hfov_deg`.
    pub fn looking_at(eye: V3, target: V3, width: u32, height: u32, hfov_deg: f64) -> Camera {
        let z = unit(sub(target, eye));
        let up =
            if cross(z, [0.0, 0.0, 1.0]).iter().all(|v| v.abs() < 1e-9) { [0.0, 1.0, 0.0] } else { [0.0, 0.0, 1.0] };
        let x = unit(cross(z, up));
        let y = cross(z, x);
        let fx = f64::from(width) / 2.0 / (hfov_deg.to_radians() / 2.0).tan();
        Camera {
            width,
            height,
            fx,
            fy: fx,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            origin: eye,
            rot: [x, y, z],
        }
    }

    /// A world point in the camera frame.
    pub fn to_camera(&self, p: V3) -> V3 {
        let d = sub(p, self.origin);
        [dot(self.rot[0], d), dot(self.rot[1], d), dot(self.rot[2], d)]
    }

    /// The intrinsic matrix K, row-major.
    pub fn k(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// The camera's orientation in the world frame as a unit quaternion `[x, y, z, w]`.
    pub fn quaternion(&self) -> [f64; 4] {
        // columns of the camera-to-world rotation are the camera's axes
        let m = |r: usize, c: usize| self.rot[c][r];
        let tr = m(0, 0) + m(1, 1) + m(2, 2);
        if tr > 0.0 {
            let s = (tr + 1.0).sqrt() * 2.0;
            [(m(2, 1) - m(1, 2)) / s, (m(0, 2) - m(2, 0)) / s, (m(1, 0) - m(0, 1)) / s, 0.25 * s]
        } else if m(0, 0) > m(1, 1) && m(0, 0) > m(2, 2) {
            let s = (1.0 + m(0, 0) - m(1, 1) - m(2, 2)).sqrt() * 2.0;
            [0.25 * s, (m(0, 1) + m(1, 0)) / s, (m(0, 2) + m(2, 0)) / s, (m(2, 1) - m(1, 2)) / s]
        } else if m(1, 1) > m(2, 2) {
            let s = (1.0 + m(1, 1) - m(0, 0) - m(2, 2)).sqrt() * 2.0;
            [(m(0, 1) + m(1, 0)) / s, 0.25 * s, (m(1, 2) + m(2, 1)) / s, (m(0, 2) - m(2, 0)) / s]
        } else {
            let s = (1.0 + m(2, 2) - m(0, 0) - m(1, 1)).sqrt() * 2.0;
            [(m(0, 2) + m(2, 0)) / s, (m(1, 2) + m(2, 1)) / s, 0.25 * s, (m(1, 0) - m(0, 1)) / s]
        }
    }
}

/// Points closer to the camera than this are not drawn (m).
const NEAR_M: f64 = 0.01;

/// The direction light comes from (world frame), and the share of ambient light.
const LIGHT: V3 = [-0.35, -0.5, 0.8];
const AMBIENT: f64 = 0.45;

/// An RGB image with a depth buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// RGB bytes, row by row.
    pub rgb: Vec<u8>,
    depth: Vec<f64>,
}

impl Frame {
    /// An empty frame filled with `background`.
    pub fn new(width: u32, height: u32, background: [u8; 3]) -> Frame {
        let n = width as usize * height as usize;
        Frame { width, height, rgb: background.repeat(n), depth: vec![0.0; n] }
    }

    /// Draws `b` as seen by `cam`, flat-shaded, hidden surfaces removed.
    pub fn draw(&mut self, cam: &Camera, b: &Box3) {
        const FACES: [(usize, f64); 6] = [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0), (2, -1.0)];
        let light = unit(LIGHT);
        for (axis, sign) in FACES {
            let normal = scale(b.axes[axis], sign);
            let face_center = add(b.center, scale(normal, b.half[axis]));
            if dot(normal, sub(cam.origin, face_center)) <= 0.0 {
                continue; // facing away
            }
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let mut quad = [[0.0; 3]; 4];
            for (k, (su, sv)) in [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)].into_iter().enumerate() {
                let mut s = [0.0; 3];
                s[axis] = sign;
                s[u] = su;
                s[v] = sv;
                quad[k] = cam.to_camera(b.corner(s));
            }
            let shade = AMBIENT + (1.0 - AMBIENT) * dot(normal, light).max(0.0);
            let color = b.color.map(|c| (f64::from(c) * shade).round().clamp(0.0, 255.0) as u8);
            self.triangle(cam, [quad[0], quad[1], quad[2]], color);
            self.triangle(cam, [quad[0], quad[2], quad[3]], color);
        }
    }

    /// Fills one triangle given in camera coordinates, clipped at the near plane.
    fn triangle(&mut self, cam: &Camera, p: [V3; 3], color: [u8; 3]) {
        if p.iter().all(|q| q[2] >= NEAR_M) {
            self.fill(cam, p, color);
            return;
        }
        // Sutherland–Hodgman against z = NEAR_M: 0, 3 or 4 corners remain
        let mut poly: Vec<V3> = Vec::with_capacity(4);
        for i in 0..3 {
            let (a, b) = (p[i], p[(i + 1) % 3]);
            if a[2] >= NEAR_M {
                poly.push(a);
            }
            if (a[2] >= NEAR_M) != (b[2] >= NEAR_M) {
                let t = (NEAR_M - a[2]) / (b[2] - a[2]);
                poly.push(add(a, scale(sub(b, a), t)));
            }
        }
        for i in 1..poly.len().saturating_sub(1) {
            self.fill(cam, [poly[0], poly[i], poly[i + 1]], color);
        }
    }

    /// Fills one triangle in front of the near plane.
    fn fill(&mut self, cam: &Camera, p: [V3; 3], color: [u8; 3]) {
        let s: Vec<[f64; 3]> =
            p.iter().map(|q| [cam.fx * q[0] / q[2] + cam.cx, cam.fy * q[1] / q[2] + cam.cy, 1.0 / q[2]]).collect();
        let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[2][0] - s[0][0]) * (s[1][1] - s[0][1]);
        if area.abs() < 1e-12 {
            return;
        }
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let x0 = s.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min).floor().max(0.0);
        let x1 = s.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max).ceil().min(w - 1.0);
        let y0 = s.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min).floor().max(0.0);
        let y1 = s.iter().map(|q| q[1]).fold(f64::NEG_INFINITY, f64::max).ceil().min(h - 1.0);
        if x0 > x1 || y0 > y1 {
            return;
        }
        // edge functions and inverse depth are affine in the pixel position: step them
        let inv = 1.0 / area;
        let edge = |a: usize, b: usize| {
            let (dx, dy) = (s[b][0] - s[a][0], s[b][1] - s[a][1]);
            [-dy * inv, dx * inv, (dy * s[a][0] - dx * s[a][1]) * inv]
        };
        let e = [edge(1, 2), edge(2, 0), edge(0, 1)];
        let iz = [0, 1, 2].map(|k| e[0][k] * s[0][2] + e[1][k] * s[1][2] + e[2][k] * s[2][2]);
        let width = self.width as usize;
        for y in y0 as usize..=y1 as usize {
            let py = y as f64 + 0.5;
            let px = x0 + 0.5;
            let mut w = [0, 1, 2].map(|k| e[k][0] * px + e[k][1] * py + e[k][2]);
            let mut z = iz[0] * px + iz[1] * py + iz[2];
            for x in x0 as usize..=x1 as usize {
                if w[0] >= 0.0 && w[1] >= 0.0 && w[2] >= 0.0 {
                    // the depth buffer holds 1/z: larger is nearer
                    let i = y * width + x;
                    if z > self.depth[i] {
                        self.depth[i] = z;
                        self.rgb[3 * i..3 * i + 3].copy_from_slice(&color);
                    }
                }
                for k in 0..3 {
                    w[k] += e[k][0];
                }
                z += iz[0];
            }
        }
    }

    /// The frame as a PNG file (8-bit RGB; the same pixels give the same bytes).
    pub fn to_png(&self) -> Result<Vec<u8>, png::EncodingError> {
        schema::image::encode_rgb_png(self.width, self.height, &self.rgb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_box_in_front_of_the_camera_covers_the_centre_and_not_the_corners() {
        let cam = Camera::looking_at([0.0, -0.5, 0.0], [0.0, 0.0, 0.0], 32, 32, 60.0);
        let mut f = Frame::new(32, 32, [0, 0, 0]);
        f.draw(&cam, &Box3::axis_aligned([-0.05, -0.05, -0.05], [0.05, 0.05, 0.05], [255, 255, 255]));
        let px = |x: usize, y: usize| f.rgb[3 * (y * 32 + x)];
        assert!(px(16, 16) > 0);
        assert_eq!(px(0, 0), 0);
        // a nearer red box in front hides the white one
        f.draw(&cam, &Box3::axis_aligned([-0.01, -0.2, -0.01], [0.01, -0.18, 0.01], [255, 0, 0]));
        assert_eq!(f.rgb[3 * (16 * 32 + 16) + 1], 0);
    }

    #[test]
    fn a_plate_reaching_behind_the_camera_is_clipped_not_dropped() {
        let cam = Camera::looking_at([0.0, -0.1, 0.05], [0.0, 0.0, 0.0], 16, 16, 60.0);
        let mut f = Frame::new(16, 16, [0, 0, 0]);
        f.draw(&cam, &Box3::axis_aligned([-1.0, -1.0, -0.01], [1.0, 1.0, 0.0], [0, 200, 0]));
        assert!(f.rgb[3 * (12 * 16 + 8) + 1] > 0, "the plate below the horizon is drawn");
    }

    #[test]
    fn the_quaternion_turns_the_optical_z_axis_onto_the_viewing_direction() {
        let cam = Camera::looking_at([0.3, -0.4, 0.5], [0.0, 0.0, 0.0], 8, 8, 60.0);
        let [x, y, z, w] = cam.quaternion();
        // third column of the quaternion's rotation matrix
        let col = [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)];
        for i in 0..3 {
            assert!((col[i] - cam.rot[2][i]).abs() < 1e-9, "{col:?} vs {:?}", cam.rot[2]);
        }
    }
}
