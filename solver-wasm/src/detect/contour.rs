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
    parent: Vec<u32>,
    slot: Vec<u32>,
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

/// All 8-connected components of non-background labels inside `roi`.
pub fn components(
    labels: &[u8],
    width: usize,
    roi: PixelBox,
    scratch: &mut ComponentScratch,
) -> Vec<Component> {
    let bw = roi.x1 - roi.x0 + 1;
    let bh = roi.y1 - roi.y0 + 1;
    let none = u32::MAX;
    let parent = &mut scratch.parent;
    parent.clear();
    parent.resize(bw * bh, none);
    for by in 0..bh {
        let y = roi.y0 + by;
        for bx in 0..bw {
            let x = roi.x0 + bx;
            let l = labels[y * width + x];
            if l == BACKGROUND {
                continue;
            }
            let me = (by * bw + bx) as u32;
            parent[me as usize] = me;
            // Neighbours already visited in raster order: W, NW, N, NE.
            let link = |nx: isize, ny: isize, parent: &mut Vec<u32>| {
                if nx < 0 || ny < 0 || nx as usize >= bw {
                    return;
                }
                let (nx, ny) = (nx as usize, ny as usize);
                if labels[(roi.y0 + ny) * width + roi.x0 + nx] != l {
                    return;
                }
                let a = find(parent, (ny * bw + nx) as u32);
                let b = find(parent, me);
                if a != b {
                    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                    parent[hi as usize] = lo;
                }
            };
            let (bx, by) = (bx as isize, by as isize);
            link(bx - 1, by, parent);
            link(bx - 1, by - 1, parent);
            link(bx, by - 1, parent);
            link(bx + 1, by - 1, parent);
        }
    }
    // Roots are the smallest index of each component, i.e. its first pixel in
    // raster order, so the first time a root is seen is at its start pixel.
    let mut out: Vec<Component> = Vec::new();
    let slot = &mut scratch.slot;
    slot.clear();
    slot.resize(bw * bh, none);
    for i in 0..bw * bh {
        if parent[i] == none {
            continue;
        }
        let r = find(parent, i as u32) as usize;
        let (x, y) = (roi.x0 + i % bw, roi.y0 + i / bw);
        let k = match slot[r] {
            k if k != none => k as usize,
            _ => {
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
                out.len() - 1
            }
        };
        let c = &mut out[k];
        c.pixels += 1;
        c.bbox.x0 = c.bbox.x0.min(x);
        c.bbox.x1 = c.bbox.x1.max(x);
        c.bbox.y1 = c.bbox.y1.max(y);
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
