//! LEGO geometry and the brick library: brick types, plates and brick poses on a plate.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Stud pitch in metres.
pub const STUD_PITCH: f64 = 0.008;
/// Brick height (one layer) in metres.
pub const BRICK_HEIGHT: f64 = 0.0096;
/// Stud (knob) height in metres.
pub const STUD_HEIGHT: f64 = 0.0017;
/// Plate size in studs (both directions).
pub const PLATE_STUDS: i64 = 48;

/// A 4×4 homogeneous transform, row-major.
pub type Transform = [[f64; 4]; 4];

/// The identity transform.
pub const IDENTITY: Transform =
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];

/// Matrix product `a · b`.
pub fn mul(a: &Transform, b: &Transform) -> Transform {
    let mut out = [[0.0; 4]; 4];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// Pure translation.
pub fn translation(x: f64, y: f64, z: f64) -> Transform {
    let mut t = IDENTITY;
    t[0][3] = x;
    t[1][3] = y;
    t[2][3] = z;
    t
}

/// Rotation from roll, pitch, yaw (radians), applied as Rz(yaw)·Ry(pitch)·Rx(roll).
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> Transform {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr, 0.0],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr, 0.0],
        [-sp, cp * sr, cp * cr, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// One brick type of the library (`height × width` in studs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BrickType {
    /// Type id as used by designs (`brick_id`).
    pub id: u32,
    /// Extent in studs along the brick's x axis.
    pub height: u32,
    /// Extent in studs along the brick's y axis.
    pub width: u32,
    /// How many a refilling station can supply in total.
    pub inventory: u64,
    /// Mass in kg.
    pub weight: f64,
}

impl BrickType {
    /// Human label, e.g. `2x4`.
    pub fn label(&self) -> String {
        format!("{}x{}", self.height, self.width)
    }
}

/// The brick library, keyed by type id.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LegoLibrary {
    /// Brick types by id.
    pub types: BTreeMap<u32, BrickType>,
    /// Where the library came from, for messages (e.g. `lego_library.json`).
    #[serde(skip)]
    pub source: String,
}

impl LegoLibrary {
    /// Looks a type up.
    pub fn get(&self, id: u32) -> Option<&BrickType> {
        self.types.get(&id)
    }
}

/// A calibrated plate (assembly or storage).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plate {
    /// Plate name, e.g. `assemble_plate`.
    pub name: String,
    /// Position of the plate centre in metres (world frame).
    pub xyz: [f64; 3],
    /// Orientation as roll, pitch, yaw in radians.
    pub rpy: [f64; 3],
    /// Size in studs along x.
    pub width: u32,
    /// Size in studs along y.
    pub height: u32,
}

impl Plate {
    /// The plate's pose as a transform.
    pub fn pose(&self) -> Transform {
        let mut t = rpy(self.rpy[0], self.rpy[1], self.rpy[2]);
        t[0][3] = self.xyz[0];
        t[1][3] = self.xyz[1];
        t[2][3] = self.xyz[2];
        t
    }

    /// Pose of a brick of type `brick` at stud cell (x, y), layer z (1 = on the plate), `ori` 0/1,
    /// following AIDF's convention (see docs/skill-graph-format.md).
    pub fn brick_pose(&self, brick: &BrickType, x: i64, y: i64, z: i64, ori: u8) -> Transform {
        let p = STUD_PITCH;
        let mut t =
            mul(&self.pose(), &translation(-(self.width as f64) * p / 2.0, -(self.height as f64) * p / 2.0, 0.0));
        t = mul(&t, &translation(x as f64 * p, y as f64 * p, z as f64 * BRICK_HEIGHT));
        let sign = if ori == 1 {
            t = mul(&t, &rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2));
            -1.0
        } else {
            1.0
        };
        mul(&t, &translation(brick.height as f64 * p / 2.0, sign * brick.width as f64 * p / 2.0, 0.0))
    }
}

/// The studs (plate cells) a brick covers at (x, y) with orientation `ori`.
pub fn footprint(brick: &BrickType, x: i64, y: i64, ori: u8) -> Vec<(i64, i64)> {
    let (dx, dy) =
        if ori == 1 { (brick.width as i64, brick.height as i64) } else { (brick.height as i64, brick.width as i64) };
    let mut cells = Vec::with_capacity((dx * dy) as usize);
    for i in 0..dx {
        for j in 0..dy {
            cells.push((x + i, y + j));
        }
    }
    cells
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brick_pose_follows_convention() {
        let plate = Plate { name: "p".into(), xyz: [0.4, 0.0, 0.2], rpy: [0.0, 0.0, 0.0], width: 48, height: 48 };
        let b = BrickType { id: 2, height: 2, width: 4, inventory: 10, weight: 0.0022 };
        let t = plate.brick_pose(&b, 24, 24, 1, 0);
        // plate centre + (24·P − 24·P) + half the brick
        assert!((t[0][3] - (0.4 + 0.008)).abs() < 1e-12);
        assert!((t[1][3] - 0.016).abs() < 1e-12);
        assert!((t[2][3] - (0.2 + 0.0096)).abs() < 1e-12);
        let r = plate.brick_pose(&b, 24, 24, 1, 1);
        // rotated +90°: local +x (height/2) maps to world +y, local −y (width/2) maps to world +x
        assert!((r[0][3] - (0.4 + 0.016)).abs() < 1e-12);
        assert!((r[1][3] - 0.008).abs() < 1e-12);
        assert_eq!(footprint(&b, 0, 0, 1).len(), 8);
    }
}
