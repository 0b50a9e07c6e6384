//! The detector's stages one by one, for the detect bench's stage table
//! (`benches/detect.rs`) and `examples/stage_times.rs`, which runs them
//! natively and in wasm alike.

use nalgebra::Vector2;
use proxypose_solver::detect::contour::{components, trace_outer, Component, ComponentScratch};
use proxypose_solver::detect::refine::{refine_quad, Labels, RefineScratch, SilhouetteShift};
use proxypose_solver::detect::segment::{segment, PixelBox};
use proxypose_solver::detect::{fit_quad, polygon};
use proxypose_solver::{DetectOptions, FrameRef};

/// The detector's stages, each runnable on its own on one frame's
/// intermediate results (the same work [`Detector::detect`] does).
pub struct Stages<'f> {
    frame: FrameRef<'f>,
    opts: DetectOptions,
    labels: Vec<u8>,
    roi: Option<PixelBox>,
    cc: ComponentScratch,
    contour: Vec<Vector2<f64>>,
    refine: RefineScratch,
    /// The start pixels of the components that pass the detector's screens.
    starts: Vec<(usize, usize)>,
    /// Their coarse quads and labels.
    coarse: Vec<([Vector2<f64>; 4], u8)>,
}

impl<'f> Stages<'f> {
    pub fn new(frame: FrameRef<'f>) -> Self {
        let mut s = Stages {
            frame,
            opts: DetectOptions::default(),
            labels: Vec::new(),
            roi: None,
            cc: ComponentScratch::default(),
            contour: Vec::new(),
            refine: RefineScratch::default(),
            starts: Vec::new(),
            coarse: Vec::new(),
        };
        s.segment();
        let (w, h) = (frame.width as usize, frame.height as usize);
        let min_area = s.opts.min_area_for(frame.height);
        let comps = s.components();
        for c in comps {
            if (c.pixels as f64) < 0.5 * min_area.max(8.0) || c.touches_border(w, h) {
                continue;
            }
            s.starts.push(c.start);
            trace_outer(&s.labels, w, h, c.start, &mut s.contour);
            if let Some(q) = fit_quad(&s.contour, s.opts.approx_epsilon) {
                if polygon::signed_area(&q).abs() >= 0.7 * min_area {
                    s.coarse.push((q, c.label));
                }
            }
        }
        s
    }

    /// The faces that reached refinement.
    pub fn faces(&self) -> usize {
        self.coarse.len()
    }

    pub fn segment(&mut self) -> usize {
        let o = &self.opts;
        self.roi = segment(&self.frame, &o.colors, o.color_threshold, &mut self.labels);
        self.roi.map_or(0, |b| b.x1 - b.x0)
    }

    pub fn components(&mut self) -> Vec<Component> {
        let roi = self.roi.unwrap();
        components(&self.labels, self.frame.width as usize, roi, &mut self.cc)
    }

    pub fn trace(&mut self) -> usize {
        let (w, h) = (self.frame.width as usize, self.frame.height as usize);
        let mut n = 0;
        for &s in &self.starts {
            trace_outer(&self.labels, w, h, s, &mut self.contour);
            n += self.contour.len();
        }
        n
    }

    pub fn fit(&mut self) -> usize {
        let (w, h) = (self.frame.width as usize, self.frame.height as usize);
        let mut n = 0;
        for &s in &self.starts {
            trace_outer(&self.labels, w, h, s, &mut self.contour);
            n += usize::from(fit_quad(&self.contour, self.opts.approx_epsilon).is_some());
        }
        n
    }

    pub fn refine(&mut self) -> f64 {
        let o = self.opts;
        let mut acc = 0.0;
        for (q, label) in &self.coarse {
            let labels = Labels {
                map: &self.labels,
                face: *label,
                colors: &o.colors,
            };
            let shift = SilhouetteShift::NONE;
            if let Some((c, _)) = refine_quad(
                &self.frame,
                &labels,
                q,
                o.edge_window,
                shift,
                &mut self.refine,
            ) {
                acc += c[0].x;
            }
        }
        acc
    }
}
