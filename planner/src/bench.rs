//! Benchmark fixtures: a large station-fed design in the style of AIDF's 258-step big_chair,
//! generated from a seedless rule so every run plans the same task.

use schema::design::{AssemblyStep, AssemblyTask, Design, EnvSetup, Manipulation, PressPose, Station};
use schema::lego::LegoLibrary;

fn step(index: u32, brick_type: u32, x: i64, y: i64, z: i64) -> AssemblyStep {
    AssemblyStep {
        index,
        brick_type,
        x,
        y,
        z,
        ori: 0,
        press: PressPose { x, y, z: z + 1, ori: 0, side: 1, offset: 0 },
        manipulation: Manipulation::PlaceTop,
        attack_dir: -1,
        support: None,
        brick_seq: None,
    }
}

/// A running-bond block of `n_steps` bricks over x 16–31, y 22–37: odd layers of 2x4 bricks,
/// even layers shifted by two studs with 2x2 bricks closing each row. Bricks come only from
/// refilling stations (two per type, one near each arm), as in AIDF's big_chair setup.
pub fn synthetic_block(n_steps: usize, library: &LegoLibrary) -> Design {
    let mut steps = vec![];
    let mut z = 1;
    'outer: loop {
        for col in 0..8 {
            let x = 16 + 2 * col;
            let cells: Vec<(u32, i64)> = if z % 2 == 1 {
                (0..4).map(|j| (2, 22 + 4 * j)).collect()
            } else {
                std::iter::once((12, 22))
                    .chain((0..3).map(|j| (2, 24 + 4 * j)))
                    .chain(std::iter::once((12, 36)))
                    .collect()
            };
            for (t, y) in cells {
                if steps.len() == n_steps {
                    break 'outer;
                }
                steps.push(step(steps.len() as u32 + 1, t, x, y, z));
            }
        }
        z += 1;
    }
    let station = |name: &str, t: u32, x: i64| Station {
        name: name.into(),
        brick_type: t,
        x,
        y: 0,
        z: 1,
        ori: 0,
        capacity: library.get(t).map(|b| b.inventory).unwrap_or(0),
    };
    let env = EnvSetup {
        bricks: vec![],
        stations: vec![
            station("b2_station1", 2, 6),
            station("b2_station2", 2, 41),
            station("b12_station1", 12, 14),
            station("b12_station2", 12, 33),
        ],
    };
    let name = format!("block{n_steps}");
    Design {
        name: name.clone(),
        description: format!("synthetic running-bond block of {n_steps} bricks fed by stations"),
        task: AssemblyTask { name, steps },
        env,
    }
}
