//! Connected components of a label map and the outer boundary of each.
//!
//! Written here rather than taken from imageproc: the solver crate stays free of
//! image-crate dependencies (it ships to the browser), and working only inside
//! the box of labelled pixels with reused buffers keeps a 512x512 frame well
//! under a millisecond.

use nalgebra::Vector2;

use super::segment::{PixelBox, BACKGROUND};

/// One 8-connected component of equal labels.
#[derive(Debug, Clone, PartialEq)]
pub struct Component {
    /// Its label (1 + face colour index).
    pub label: u8,
    /// Number of pixels.
    pub pixels: usize,
    /// Bounding box, inclusive.
    pub bbox: PixelBox,
    /// First pixel in raster order (always on the outer boundary).
    pub start: (usize, usize),
}

impl Component {
    /// Whether the component reaches the first or last row or column.
    pub fn touches_border(&self, width: usize, height: usize) -> bool {
        self.bbox.x0 == 0
            || self.bbox.y0 == 0
            || self.bbox.x1 + 1 >= width
            || self.bbox.y1 + 1 >= height
    }
}

/// Reusable buffers for [`components`].
#[derive(Debug, Default, Clone)]
pub struct ComponentScratch {
    runs: Vec<Run>,
    parent: Vec<u32>,
    slot: Vec<u32>,
}

/// A horizontal run of equal non-background labels, inclusive columns.
#[derive(Debug, Clone, Copy)]
struct Run {
    y: usize,
    x0: usize,
    x1: usize,
    label: u8,
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// Joins the sets of `a` and `b` under the smaller root, so that a set's root
/// is its first run in raster order.
fn union(parent: &mut [u32], a: u32, b: u32) {
    let (a, b) = (find(parent, a), find(parent, b));
    if a != b {
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        parent[hi as usize] = lo;
    }
}

/// Appends the runs of one row (`row` starts at column `x0` of row `y`).
fn row_runs(row: &[u8], x0: usize, y: usize, runs: &mut Vec<Run>) {
    let mut x = 0;
    while x < row.len() {
        let Some(skip) = row[x..].iter().position(|&l| l != BACKGROUND) else {
            return;
        };
        let s = x + skip;
        let label = row[s];
        let len = row[s..]
            .iter()
            .position(|&l| l != label)
            .unwrap_or(row.len() - s);
        runs.push(Run {
            y,
            x0: x0 + s,
            x1: x0 + s + len - 1,
            label,
        });
        x = s + len;
    }
}

/// All 8-connected components of non-background labels inside `roi`, in the
/// raster order of their first pixels.
///
/// Works on runs of equal labels rather than pixels: a face is a few runs a
/// row, so the union-find touches each run once instead of every pixel four
/// times.
pub fn components(
    labels: &[u8],
    width: usize,
    roi: PixelBox,
    scratch: &mut ComponentScratch,
) -> Vec<Component> {
    let ComponentScratch { runs, parent, slot } = scratch;
    runs.clear();
    parent.clear();
    let mut prev = 0..0;
    for y in roi.y0..=roi.y1 {
        let cur = runs.len();
        row_runs(
            &labels[y * width + roi.x0..=y * width + roi.x1],
            roi.x0,
            y,
            runs,
        );
        parent.extend(cur as u32..runs.len() as u32);
        // Runs of the row above that touch a run here, diagonals included.
        let mut j = prev.start;
        for i in cur..runs.len() {
            let r = runs[i];
            while j < prev.end && runs[j].x1 + 1 < r.x0 {
                j += 1;
            }
            let mut k = j;
            while k < prev.end && runs[k].x0 <= r.x1 + 1 {
                if runs[k].label == r.label {
                    union(parent, k as u32, i as u32);
                }
                k += 1;
            }
        }
        prev = cur..runs.len();
    }
    // A set's root is its first run, so the first time a root is seen is at
    // its component's first pixel.
    let none = u32::MAX;
    let mut out: Vec<Component> = Vec::new();
    slot.clear();
    slot.resize(runs.len(), none);
    for (i, r) in runs.iter().enumerate() {
        let root = find(parent, i as u32) as usize;
        let k = match slot[root] {
            k if k != none => k as usize,
            _ => {
                slot[root] = out.len() as u32;
                out.push(Component {
                    label: r.label,
                    pixels: 0,
                    bbox: PixelBox {
                        x0: r.x0,
                        y0: r.y,
                        x1: r.x1,
                        y1: r.y,
                    },
                    start: (r.x0, r.y),
                });
                out.len() - 1
            }
        };
        let c = &mut out[k];
        c.pixels += r.x1 - r.x0 + 1;
        c.bbox.x0 = c.bbox.x0.min(r.x0);
        c.bbox.x1 = c.bbox.x1.max(r.x1);
        c.bbox.y1 = c.bbox.y1.max(r.y);
    }
    out
}

/// Neighbour offsets clockwise on screen (y down), starting east.
const DIRS: [(isize, isize); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// Outer boundary of the component containing `start` (which must be its first
/// pixel in raster order), as pixel centres, clockwise on screen. Moore-neighbour
/// tracing with Jacob's stopping rule.
pub fn trace_outer(
    labels: &[u8],
    width: usize,
    height: usize,
    start: (usize, usize),
    out: &mut Vec<Vector2<f64>>,
) {
    out.clear();
    let label = labels[start.1 * width + start.0];
    let inside = |x: isize, y: isize| -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < width
            && (y as usize) < height
            && labels[y as usize * width + x as usize] == label
    };
    let s = (start.0 as isize, start.1 as isize);
    out.push(Vector2::new(s.0 as f64, s.1 as f64));
    // The west neighbour of the first raster pixel is outside: start the
    // clockwise search just after it.
    let mut back = 4usize;
    let mut cur = s;
    let mut first_move: Option<(isize, isize)> = None;
    let limit = 4 * width * height + 8;
    for _ in 0..limit {
        let mut found = None;
        for k in 1..=8 {
            let d = (back + k) % 8;
            let n = (cur.0 + DIRS[d].0, cur.1 + DIRS[d].1);
            if inside(n.0, n.1) {
                found = Some((d, n));
                break;
            }
        }
        let Some((d, next)) = found else {
            return; // an isolated pixel
        };
        if cur == s {
            match first_move {
                None => first_move = Some(next),
                Some(m) if m == next => {
                    out.pop(); // `s` was pushed again on arrival
                    return;
                }
                Some(_) => {}
            }
        }
        // The previous candidate (background) becomes the backtrack pixel, seen
        // from `next`: it sits at direction d-1 from `cur`.
        let b = (
            cur.0 + DIRS[(d + 7) % 8].0 - next.0,
            cur.1 + DIRS[(d + 7) % 8].1 - next.1,
        );
        back = DIRS.iter().position(|&o| o == b).unwrap_or((d + 4) % 8);
        cur = next;
        out.push(Vector2::new(cur.0 as f64, cur.1 as f64));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(rows: &[&str]) -> (Vec<u8>, usize, usize) {
        let h = rows.len();
        let w = rows[0].len();
        let mut v = Vec::new();
        for r in rows {
            v.extend(r.bytes().map(|b| if b == b'.' { 0 } else { b - b'0' }));
        }
        (v, w, h)
    }

    /// The per-pixel union-find that [`components`] replaced: the definition
    /// its runs must reproduce.
    fn components_per_pixel(labels: &[u8], width: usize, roi: PixelBox) -> Vec<Component> {
        let bw = roi.x1 - roi.x0 + 1;
        let bh = roi.y1 - roi.y0 + 1;
        let none = u32::MAX;
        let mut parent = vec![none; bw * bh];
        for by in 0..bh {
            for bx in 0..bw {
                let l = labels[(roi.y0 + by) * width + roi.x0 + bx];
                if l == BACKGROUND {
                    continue;
                }
                let me = (by * bw + bx) as u32;
                parent[me as usize] = me;
                for (dx, dy) in [(-1isize, 0isize), (-1, -1), (0, -1), (1, -1)] {
                    let (nx, ny) = (bx as isize + dx, by as isize + dy);
                    if nx < 0 || ny < 0 || nx as usize >= bw {
                        continue;
                    }
                    let (nx, ny) = (nx as usize, ny as usize);
                    if labels[(roi.y0 + ny) * width + roi.x0 + nx] == l {
                        union(&mut parent, (ny * bw + nx) as u32, me);
                    }
                }
            }
        }
        let mut out: Vec<Component> = Vec::new();
        let mut slot = vec![none; bw * bh];
        for i in 0..bw * bh {
            if parent[i] == none {
                continue;
            }
            let r = find(&mut parent, i as u32) as usize;
            let (x, y) = (roi.x0 + i % bw, roi.y0 + i / bw);
            if slot[r] == none {
                slot[r] = out.len() as u32;
                out.push(Component {
                    label: labels[y * width + x],
                    pixels: 0,
                    bbox: PixelBox {
                        x0: x,
                        y0: y,
                        x1: x,
                        y1: y,
                    },
                    start: (x, y),
                });
            }
            let c = &mut out[slot[r] as usize];
            c.pixels += 1;
            c.bbox.x0 = c.bbox.x0.min(x);
            c.bbox.x1 = c.bbox.x1.max(x);
            c.bbox.y1 = c.bbox.y1.max(y);
        }
        out
    }

    #[test]
    fn runs_give_the_per_pixel_components() {
        let mut rng = crate::synth::Rng::new(3);
        let mut scratch = ComponentScratch::default();
        for case in 0..400 {
            let (w, h) = (1 + case % 23, 1 + case % 17);
            // Sparse to dense maps of up to three labels, in blobs and noise.
            let density = (case % 5) as f64 / 4.0;
            let labels: Vec<u8> = (0..w * h)
                .map(|i| {
                    let blob = ((i % w) / 4 + (i / w) / 3) % 3;
                    if rng.uniform() < density {
                        1 + (if rng.uniform() < 0.8 { blob } else { i % 3 }) as u8
                    } else {
                        0
                    }
                })
                .collect();
            let x0 = (case / 3) % w;
            let y0 = (case / 7) % h;
            let roi = PixelBox {
                x0,
                y0,
                x1: x0 + (w - 1 - x0) * (case % 2),
                y1: h - 1,
            };
            assert_eq!(
                components(&labels, w, roi, &mut scratch),
                components_per_pixel(&labels, w, roi),
                "case {case}"
            );
        }
    }

    #[test]
    fn finds_components_and_traces_square() {
        let (l, w, h) = grid(&[
            "........", ".1111...", ".1111.2.", ".1111.2.", ".1111...", "........",
        ]);
        let roi = PixelBox {
            x0: 0,
            y0: 0,
            x1: w - 1,
            y1: h - 1,
        };
        let mut s = ComponentScratch::default();
        let mut cs = components(&l, w, roi, &mut s);
        cs.sort_by_key(|c| c.label);
        assert_eq!(cs.len(), 2);
        assert_eq!(cs[0].pixels, 16);
        assert_eq!(cs[0].start, (1, 1));
        assert_eq!(cs[1].pixels, 2);
        assert!(!cs[0].touches_border(w, h));
        let mut pts = Vec::new();
        trace_outer(&l, w, h, cs[0].start, &mut pts);
        assert_eq!(pts.len(), 12, "{pts:?}");
        // Clockwise on screen: signed area (y down) positive.
        let a: f64 = (0..pts.len())
            .map(|i| {
                let (p, q) = (pts[i], pts[(i + 1) % pts.len()]);
                p.x * q.y - q.x * p.y
            })
            .sum();
        assert!(a > 0.0);
        trace_outer(&l, w, h, cs[1].start, &mut pts);
        assert_eq!(pts.len(), 2);
    }

    #[test]
    fn diagonal_and_u_shapes_and_single_pixel() {
        let (l, w, h) = grid(&["1...", ".1..", "..1.", "...1"]);
        let roi = PixelBox {
            x0: 0,
            y0: 0,
            x1: 3,
            y1: 3,
        };
        let cs = components(&l, w, roi, &mut ComponentScratch::default());
        assert_eq!(cs.len(), 1);
        assert!(cs[0].touches_border(w, h));
        let mut pts = Vec::new();
        trace_outer(&l, w, h, cs[0].start, &mut pts);
        assert_eq!(pts.len(), 6);

        let (l, w, h) = grid(&["1.1", "1.1", "111"]);
        let roi = PixelBox {
            x0: 0,
            y0: 0,
            x1: 2,
            y1: 2,
        };
        let cs = components(&l, w, roi, &mut ComponentScratch::default());
        assert_eq!(cs.len(), 1, "a U joined at the bottom is one component");
        trace_outer(&l, w, h, cs[0].start, &mut pts);
        // The open cavity belongs to the outer boundary: down the inside of the
        // left arm, up and over the right arm, back along the bottom.
        assert_eq!(pts.len(), 10, "{pts:?}");

        let (l, w, h) = grid(&["...", ".3.", "..."]);
        trace_outer(&l, w, h, (1, 1), &mut pts);
        assert_eq!(pts.len(), 1);
    }
}
