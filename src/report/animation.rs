//! Drawn pictures of environment states ([`Scene`]): one frame as RGB bytes (Gymnasium's
//! `render_mode="rgb_array"`), and an animated GIF of an episode with a caption beside each
//! frame (`metaprl eval --record`: the step, the action and the program's active branch).

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::env::{Ground, Scene};

/// Frame size in pixels: the picture (a square) and the caption column to its right.
pub const FRAME: (u32, u32) = (760, 440);
const PICTURE: u32 = 440;

const TABLE: RGBColor = RGBColor(0xF1, 0xE9, 0xD8);
const GREEN: RGBColor = RGBColor(0x8F, 0xC9, 0x7F);
const GREY: RGBColor = RGBColor(0xB4, 0xB4, 0xB4);
const WATER: RGBColor = RGBColor(0x4F, 0x8F, 0xD8);
const STAR: RGBColor = RGBColor(0xF2, 0xC0, 0x1E);
const AGENT: RGBColor = RGBColor(0xD5, 0x3E, 0x00);
const PLATE: RGBColor = RGBColor(0x00, 0x72, 0xB2);

/// `scene` with `caption` (one string per line) as RGB bytes, row-major, `FRAME` in size.
pub fn rgb(scene: &Scene, caption: &[String]) -> Result<Vec<u8>> {
    let mut buf = vec![0u8; (FRAME.0 * FRAME.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, FRAME).into_drawing_area();
        frame(&root, scene, caption).map_err(|e| anyhow!("drawing a frame: {e}"))?;
        root.present().map_err(|e| anyhow!("drawing a frame: {e}"))?;
    }
    Ok(buf)
}

/// An animated GIF at `path`, one frame per (scene, caption), `delay_ms` apart (the last one
/// held for a second).
pub fn gif(path: &Path, frames: &[(Scene, Vec<String>)], delay_ms: u32) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| anyhow!("writing {}: {e}", path.display());
    let root = BitMapBackend::gif(path, FRAME, delay_ms)
        .map_err(|e| err(&e))?
        .into_drawing_area();
    // plotters' GIF backend gives every frame one delay: the last is held by repeating it.
    let hold = (1000 / delay_ms.max(1)).max(1) as usize;
    let last = frames.len().saturating_sub(1);
    for (i, (scene, caption)) in frames.iter().enumerate() {
        for _ in 0..if i == last { hold } else { 1 } {
            frame(&root, scene, caption).map_err(|e| err(&e))?;
            root.present().map_err(|e| err(&e))?;
        }
    }
    Ok(())
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// One frame: the picture on the left, the caption on the right.
fn frame<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, scene: &Scene, caption: &[String]) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (picture, text) = root.split_horizontally(PICTURE);
    match scene {
        Scene::Pegs { discs, pegs } => pegs_picture(&picture, *discs, pegs)?,
        Scene::Grid {
            rows,
            cols,
            cells,
            agent,
            pile,
        } => grid_picture(&picture, (*rows, *cols), cells, *agent, pile.as_ref())?,
        Scene::Cart { x, theta } => cart_picture(&picture, *x, *theta)?,
    }
    let font = ("sans-serif", 16).into_font().color(&BLACK);
    for (i, line) in caption.iter().enumerate() {
        text.draw(&Text::new(line.clone(), (8, 24 + 22 * i as i32), font.clone()))?;
    }
    Ok(())
}

fn pegs_picture<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    discs: usize,
    pegs: &[Vec<usize>; 3],
) -> DrawResult<DB> {
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let base = h - 60;
    let height = ((base - 60) / discs.max(1) as i32).min(28);
    area.draw(&Rectangle::new([(20, base), (w - 20, base + 8)], BLACK.filled()))?;
    for (p, discs_on) in pegs.iter().enumerate() {
        let cx = w * (2 * p as i32 + 1) / 6;
        area.draw(&Rectangle::new([(cx - 3, 60), (cx + 3, base)], GREY.filled()))?;
        for (level, &d) in discs_on.iter().enumerate() {
            let half = 10 + (d as i32 * (w / 6 - 16)) / discs.max(1) as i32;
            let top = base - height * (level as i32 + 1);
            let shade = RGBColor(0x00, (0x40 + 0xA0 * d / discs.max(1)) as u8, 0xB2);
            area.draw(&Rectangle::new(
                [(cx - half, top + 1), (cx + half, top + height - 1)],
                shade.filled(),
            ))?;
        }
        let label = ["A", "B", "C"][p];
        area.draw(&Text::new(label, (cx - 5, base + 16), ("sans-serif", 18).into_font()))?;
    }
    Ok(())
}

fn grid_picture<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (rows, cols): (usize, usize),
    cells: &[crate::env::Cell],
    agent: usize,
    pile: Option<&(Vec<usize>, usize)>,
) -> DrawResult<DB> {
    let (w, h) = area.dim_in_pixel();
    let reserve = if pile.is_some() { 50 } else { 0 };
    let side = ((w as i32 - 20) / cols as i32).min((h as i32 - 20 - reserve) / rows as i32);
    let at = |c: usize| (10 + side * (c % cols) as i32, 10 + side * (c / cols) as i32);
    for (c, cell) in cells.iter().enumerate() {
        let (x, y) = at(c);
        let colour = match cell.ground {
            Ground::Table => TABLE,
            Ground::Green => GREEN,
            Ground::Grey => GREY,
            Ground::Water => WATER,
        };
        area.draw(&Rectangle::new([(x, y), (x + side, y + side)], colour.filled()))?;
        area.draw(&Rectangle::new([(x, y), (x + side, y + side)], WHITE.stroke_width(1)))?;
        let centre = (x + side / 2, y + side / 2);
        match (cell.item, pile) {
            // A plate: a disc as wide as its size, its size written on it.
            (Some(size), Some((_, largest))) => {
                let r = 4 + (side / 2 - 6) * size as i32 / (*largest).max(1) as i32;
                area.draw(&Circle::new(centre, r, PLATE.filled()))?;
                let font = ("sans-serif", 14).into_font().color(&WHITE);
                area.draw(&Text::new(size.to_string(), (centre.0 - 4, centre.1 - 7), font))?;
            }
            (Some(_), None) => area.draw(&Circle::new(centre, side / 3, STAR.filled()))?,
            (None, _) => {}
        }
    }
    let (x, y) = at(agent);
    if pile.is_some() {
        // The gripper: a frame around its cell.
        area.draw(&Rectangle::new(
            [(x + 2, y + 2), (x + side - 2, y + side - 2)],
            AGENT.stroke_width(4),
        ))?;
    } else {
        area.draw(&Circle::new((x + side / 2, y + side / 2), side / 3, AGENT.filled()))?;
    }
    if let Some((stacked, _)) = pile {
        let y = 10 + side * rows as i32 + 12;
        let sizes: Vec<String> = stacked.iter().map(ToString::to_string).collect();
        let text = format!(
            "pile: {}",
            if sizes.is_empty() {
                "empty".into()
            } else {
                sizes.join(" ")
            }
        );
        area.draw(&Text::new(text, (12, y), ("sans-serif", 18).into_font()))?;
    }
    Ok(())
}

fn cart_picture<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, x: f32, theta: f32) -> DrawResult<DB> {
    let (w, h) = area.dim_in_pixel();
    let (w, h) = (w as i32, h as i32);
    let track = h * 2 / 3;
    area.draw(&Rectangle::new([(10, track), (w - 10, track + 3)], BLACK.filled()))?;
    // Gymnasium's track runs from −2.4 to 2.4.
    let cx = w / 2 + (x / 2.4 * (w / 2 - 40) as f32) as i32;
    area.draw(&Rectangle::new(
        [(cx - 30, track - 20), (cx + 30, track)],
        GREY.filled(),
    ))?;
    let len = (h / 3) as f32;
    let tip = (cx + (len * theta.sin()) as i32, track - 20 - (len * theta.cos()) as i32);
    area.draw(&PathElement::new([(cx, track - 20), tip], AGENT.stroke_width(6)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, EnvSpec};

    fn pixel(buf: &[u8], (x, y): (u32, u32)) -> [u8; 3] {
        let i = ((y * FRAME.0 + x) * 3) as usize;
        [buf[i], buf[i + 1], buf[i + 2]]
    }

    #[test]
    fn a_frame_draws_the_state() {
        let mut env = EnvSpec::parse("hiking:3:trail-nested").unwrap().make();
        let mut obs = vec![0.0; env.obs_dim()];
        env.reset(0, &mut obs);
        let buf = rgb(&env.scene(), &["step 0".into()]).unwrap();
        assert_eq!(buf.len(), (FRAME.0 * FRAME.1 * 3) as usize);
        // The character starts at (0, 0): its cell's centre is its colour; a water cell is blue.
        let side = (PICTURE as i32 - 20) / 10;
        let centre = |c: usize| {
            (
                (10 + side * (c % 10) as i32 + side / 2) as u32,
                (10 + side * (c / 10) as i32 + side / 2) as u32,
            )
        };
        assert_eq!(pixel(&buf, centre(0)), [AGENT.0, AGENT.1, AGENT.2]);
        let water = (0..100).find(|&c| obs[c] == -1.0).expect("a water cell");
        assert_eq!(pixel(&buf, centre(water)), [WATER.0, WATER.1, WATER.2]);
        let star = (0..100).find(|&c| obs[c] == 1.0).expect("a star");
        assert_eq!(pixel(&buf, centre(star)), [STAR.0, STAR.1, STAR.2]);
        // After a step right the character has moved and the frame changed.
        env.step(3, &mut obs);
        let moved = rgb(&env.scene(), &["step 1".into()]).unwrap();
        assert_ne!(pixel(&moved, centre(0)), [AGENT.0, AGENT.1, AGENT.2]);
    }

    #[test]
    fn an_episode_animates_into_a_gif() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("hanoi.gif");
        let mut env = EnvSpec::parse("hanoi:3").unwrap().make();
        let mut obs = vec![0.0; env.obs_dim()];
        env.reset(0, &mut obs);
        let mut frames = vec![(env.scene(), vec!["start".to_string()])];
        for a in env.solve().unwrap() {
            env.step(a, &mut obs);
            frames.push((env.scene(), vec![format!("action {a}")]));
        }
        gif(&path, &frames, 200).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..6], b"GIF89a");
        // 8 frames, the last held for a second (5 × 200 ms): 12 image descriptors.
        let images = bytes.windows(2).filter(|w| w == &[0x21, 0xF9]).count();
        assert_eq!(images, 12, "graphic control extensions, one per frame");
    }
}
