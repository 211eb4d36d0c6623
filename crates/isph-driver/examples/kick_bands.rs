//! The kick of one step next to a wall (docs/numerics.md, "The kick next to
//! a wall"): the rms velocity change `|uⁿ⁺¹ − uⁿ|` of one step at
//! Δt = 10⁻⁶, by distance from the walls, for `cases/open_channel` started
//! on its parabola, jittered, shifting off, with one and with four
//! projection passes.
//!
//! `cargo run --release -p isph-driver --example kick_bands [-- JITTER ...]`
//! (default jitters 0, 0.05 and 0.15 Δx).
//!
//! Goes through the public run API only: the step-0 state and the state
//! after the step are the run's checkpoints, read back with `isph-io`.

use isph_core::ParticleKind;
use isph_driver::{Case, Runner};
use std::collections::HashMap;
use std::error::Error;
use std::path::Path;

const CASE: &str = include_str!("../../../cases/open_channel/case.ron");

/// Bands of distance from the nearer wall, in units of Δx.
const BANDS: [(f64, &str); 4] = [
    (1.0, "<1Δx"),
    (2.0, "1-2Δx"),
    (4.0, "2-4Δx"),
    (f64::INFINITY, ">4Δx"),
];

/// rms of the one-step velocity change per band (and the particle count).
fn kick(jitter: f64, passes: u32, dir: &Path) -> Result<[(f64, usize); 4], Box<dyn Error>> {
    let mut case = Case::from_ron(CASE, "cases/open_channel/case.ron")?;
    for o in [
        format!("initial_jitter={jitter}"),
        "shifting.enabled=false".into(),
        "ppe.rtol=1e-10".into(),
        "ppe.reuse_preconditioner=1".into(),
        "time.projection=StepStart".into(),
        "time.fixed_dt=Some(1e-6)".into(),
        format!("ppe.passes={passes}"),
        // exactly one step, no statistics
        "t_end=1e-6".into(),
        "analysis=None".into(),
    ] {
        case = case.with_override(&o)?;
    }
    case.validate("kick_bands")?;
    let dx = case.dx();
    let (y_lo, y_hi) = (case.domain.lo[1], case.domain.hi[1]);
    let _ = std::fs::remove_dir_all(dir);
    let mut runner = Runner::new(case, dir)?;
    let before = isph_io::read_checkpoint(&runner.checkpoint()?)?.particles;
    runner
        .run(&mut isph_driver::run::Quiet, None)?
        .ok_or("the run stopped early")?;
    let (_, after) = isph_io::latest_checkpoint_loaded(dir).ok_or("no final checkpoint")?;
    if after.step != 1 {
        return Err(format!("expected one step, the run took {}", after.step).into());
    }
    let after = after.particles;
    let index: HashMap<u64, usize> = after
        .id
        .iter()
        .enumerate()
        .map(|(i, &id)| (id, i))
        .collect();
    let mut bands = [(0.0, 0usize); 4];
    for a in (0..before.len()).filter(|&a| before.kind[a] == ParticleKind::Fluid) {
        let Some(&b) = index.get(&before.id[a]) else {
            continue;
        };
        let p = before.pos[a];
        if !(0.5..=3.5).contains(&p.x) {
            continue; // away from the buffers
        }
        let d = (p.y - y_lo).min(y_hi - p.y) / dx;
        let k = BANDS.iter().position(|(edge, _)| d < *edge).unwrap_or(3);
        bands[k].0 += (after.vel[b] - before.vel[a]).length_squared();
        bands[k].1 += 1;
    }
    for (s, n) in &mut bands {
        *s = (*s / (*n).max(1) as f64).sqrt();
    }
    Ok(bands)
}

fn main() -> Result<(), Box<dyn Error>> {
    let jitters: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let jitters = if jitters.is_empty() {
        vec![0.0, 0.05, 0.15]
    } else {
        jitters
    };
    let dir = std::env::temp_dir().join(format!("isph-kick-bands-{}", std::process::id()));
    let labels: Vec<&str> = BANDS.iter().map(|b| b.1).collect();
    println!(
        "kick rms |u¹ − u⁰| by wall distance [{}]",
        labels.join(", ")
    );
    for jitter in jitters {
        for passes in [1, 4] {
            let bands = kick(jitter, passes, &dir)?;
            let row: Vec<String> = bands
                .iter()
                .map(|(rms, n)| format!("{rms:.3e} ({n})"))
                .collect();
            println!("jitter {jitter} passes {passes}: {}", row.join(", "));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
