//! The trajectory view on a canvas: wgpu on WebGPU where the browser has an
//! adapter, WebGL2 otherwise.

use wasm_bindgen::prelude::*;
use web_sys::HtmlCanvasElement;

use crate::scene::{vertex_bytes, Scene, VERTEX_BYTES};

const SHADER: &str = r#"
struct VOut { @builtin(position) pos: vec4<f32>, @location(0) color: vec4<f32> };
@vertex fn vs(@location(0) pos: vec4<f32>, @location(1) color: vec4<f32>) -> VOut {
    var o: VOut;
    o.pos = pos;
    o.color = color;
    return o;
}
@fragment fn fs(i: VOut) -> @location(0) vec4<f32> { return i.color; }
"#;

const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth24Plus;

fn err(what: &str, e: impl std::fmt::Display) -> JsError {
    JsError::new(&format!("{what}: {e}"))
}

/// A 3D view of a pose track: the cube of the current frame, its axes, the
/// path of its centre and the proxy camera, orbiting about the track.
#[wasm_bindgen]
pub struct TrajectoryView {
    surface: wgpu::Surface<'static>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    triangles: wgpu::RenderPipeline,
    lines: wgpu::RenderPipeline,
    depth: wgpu::TextureView,
    buffer: Option<(wgpu::Buffer, u64)>,
    scene: Scene,
    backend: String,
}

async fn adapter_for(
    instance: &wgpu::Instance,
    surface: &wgpu::Surface<'static>,
) -> Option<wgpu::Adapter> {
    instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::LowPower,
            force_fallback_adapter: false,
            compatible_surface: Some(surface),
            ..Default::default()
        })
        .await
        .ok()
}

#[wasm_bindgen]
impl TrajectoryView {
    /// Opens the view on `canvas`. Tries WebGPU first unless `webgl_only`;
    /// a canvas keeps the first kind of context it gives out, so the WebGPU
    /// adapter is asked for before the canvas is touched.
    pub async fn create(
        canvas: HtmlCanvasElement,
        webgl_only: bool,
    ) -> Result<TrajectoryView, JsError> {
        let (w, h) = (canvas.width().max(1), canvas.height().max(1));
        let mut backends = wgpu::Backends::GL;
        if !webgl_only {
            let probe = wgpu::util::new_instance_with_webgpu_detection(wgpu::InstanceDescriptor {
                backends: wgpu::Backends::BROWSER_WEBGPU,
                ..wgpu::InstanceDescriptor::new_without_display_handle()
            })
            .await;
            let has_webgpu = probe
                .request_adapter(&wgpu::RequestAdapterOptions::default())
                .await
                .is_ok();
            if has_webgpu {
                backends = wgpu::Backends::BROWSER_WEBGPU;
            }
        }
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let surface = instance
            .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
            .map_err(|e| err("cannot draw on the canvas", e))?;
        let adapter = adapter_for(&instance, &surface)
            .await
            .ok_or_else(|| JsError::new("no WebGPU or WebGL2 adapter in this browser"))?;
        let backend = match adapter.get_info().backend {
            wgpu::Backend::BrowserWebGpu => "webgpu",
            wgpu::Backend::Gl => "webgl2",
            _ => "other",
        }
        .to_string();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("trajectory view"),
                required_limits: wgpu::Limits::downlevel_webgl2_defaults()
                    .using_resolution(adapter.limits()),
                ..Default::default()
            })
            .await
            .map_err(|e| err("cannot open the GPU device", e))?;
        let config = surface
            .get_default_config(&adapter, w, h)
            .ok_or_else(|| JsError::new("the canvas cannot be drawn with this adapter"))?;
        surface.configure(&device, &config);

        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("flat"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: None,
            bind_group_layouts: &[],
            immediate_size: 0,
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4];
        let pipeline = |topology| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: None,
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: VERTEX_BYTES as wgpu::BufferAddress,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attrs,
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    topology,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::LessEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs"),
                    compilation_options: Default::default(),
                    targets: &[Some(config.format.into())],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let triangles = pipeline(wgpu::PrimitiveTopology::TriangleList);
        let lines = pipeline(wgpu::PrimitiveTopology::LineList);
        let depth = depth_view(&device, w, h);
        let mut scene = Scene::new();
        scene.linear_output = config.format.is_srgb();
        Ok(TrajectoryView {
            surface,
            device,
            queue,
            config,
            triangles,
            lines,
            depth,
            buffer: None,
            scene,
            backend,
        })
    }

    /// "webgpu" or "webgl2".
    #[wasm_bindgen(getter)]
    pub fn backend(&self) -> String {
        self.backend.clone()
    }

    /// The cube as the solver numbers it: 8 unit vertices (24 numbers), the
    /// 4 vertex indices of each of the 6 faces (24), their RGB colours (18).
    #[wasm_bindgen(js_name = setCube)]
    pub fn set_cube(
        &mut self,
        unit_vertices: &[f32],
        faces: &[u32],
        colors: &[u8],
    ) -> Result<(), JsError> {
        if unit_vertices.len() != 24 || faces.len() != 24 || colors.len() != 18 {
            return Err(JsError::new(
                "setCube needs 24 coordinates, 24 indices and 18 colour bytes",
            ));
        }
        if faces.iter().any(|&i| i >= 8) {
            return Err(JsError::new("face vertex index out of range"));
        }
        for i in 0..8 {
            self.scene.unit_vertices[i] = [
                unit_vertices[3 * i],
                unit_vertices[3 * i + 1],
                unit_vertices[3 * i + 2],
            ];
        }
        for f in 0..6 {
            for k in 0..4 {
                self.scene.faces[f][k] = faces[4 * f + k] as usize;
            }
            self.scene.colors[f] = [0, 1, 2].map(|c| f32::from(colors[3 * f + c]) / 255.0);
        }
        Ok(())
    }

    /// The track: `positions` 3 numbers a frame, `rotations` 9 (row-major),
    /// `suspect` one byte a frame (non-zero: suspect), cube `edge`.
    #[wasm_bindgen(js_name = setTrack)]
    pub fn set_track(
        &mut self,
        positions: &[f32],
        rotations: &[f32],
        suspect: &[u8],
        edge: f32,
    ) -> Result<(), JsError> {
        let n = positions.len() / 3;
        if positions.len() != 3 * n || rotations.len() != 9 * n {
            return Err(JsError::new(
                "setTrack needs 3 position and 9 rotation numbers a frame",
            ));
        }
        self.scene.positions = positions
            .chunks_exact(3)
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        self.scene.rotations = rotations
            .chunks_exact(9)
            .map(|r| std::array::from_fn(|i| r[i]))
            .collect();
        self.scene.suspect = (0..n)
            .map(|i| suspect.get(i).is_some_and(|&s| s != 0))
            .collect();
        self.scene.edge = edge;
        self.scene.frame = self.scene.frame.min(n.saturating_sub(1));
        Ok(())
    }

    /// A chained track's window boundaries: the first frame of every window
    /// after the first (none for a single track), marked on the path.
    #[wasm_bindgen(js_name = setBoundaries)]
    pub fn set_boundaries(&mut self, frames: &[u32]) {
        self.scene.boundaries = frames.iter().map(|&f| f as usize).collect();
    }

    /// The window boundaries the view marks (see `setBoundaries`).
    #[wasm_bindgen(getter)]
    pub fn boundaries(&self) -> Vec<u32> {
        self.scene.boundaries.iter().map(|&f| f as u32).collect()
    }

    /// Shows frame `i` as the solid cube.
    #[wasm_bindgen(js_name = setFrame)]
    pub fn set_frame(&mut self, i: usize) {
        self.scene.frame = i.min(self.scene.positions.len().saturating_sub(1));
    }

    /// Turns the orbit by `dyaw`, `dpitch` radians and scales the distance.
    pub fn orbit(&mut self, dyaw: f32, dpitch: f32, zoom: f32) {
        self.scene.yaw += dyaw;
        self.scene.pitch = (self.scene.pitch + dpitch).clamp(-1.5, 1.5);
        if zoom.is_finite() && zoom > 0.0 {
            self.scene.zoom = (self.scene.zoom * zoom).clamp(0.05, 20.0);
        }
    }

    /// Follows a canvas resize (device pixels).
    pub fn resize(&mut self, width: u32, height: u32) {
        let (w, h) = (width.max(1), height.max(1));
        if (w, h) == (self.config.width, self.config.height) {
            return;
        }
        self.config.width = w;
        self.config.height = h;
        self.surface.configure(&self.device, &self.config);
        self.depth = depth_view(&self.device, w, h);
    }

    /// Draws the view.
    pub fn render(&mut self) -> Result<(), JsError> {
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&self.device, &self.config);
                return Ok(());
            }
            _ => return Ok(()),
        };
        let g = self.scene.geometry(self.config.width, self.config.height);
        let mut bytes = vertex_bytes(&g.triangles);
        bytes.extend(vertex_bytes(&g.lines));
        let need = (bytes.len() as u64).max(VERTEX_BYTES as u64);
        if self.buffer.as_ref().is_none_or(|(_, cap)| *cap < need) {
            let cap = need.next_power_of_two();
            let b = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("vertices"),
                size: cap,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.buffer = Some((b, cap));
        }
        let (buffer, _) = self.buffer.as_ref().unwrap();
        self.queue.write_buffer(buffer, 0, &bytes);
        let view = frame.texture.create_view(&Default::default());
        let mut enc = self.device.create_command_encoder(&Default::default());
        {
            let bg = if self.scene.linear_output {
                0.006
            } else {
                0.07
            };
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: None,
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: bg,
                            g: bg,
                            b: bg * 1.3,
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let nt = g.triangles.len() as u32;
            let nl = g.lines.len() as u32;
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.set_pipeline(&self.triangles);
            pass.draw(0..nt, 0..1);
            pass.set_pipeline(&self.lines);
            pass.draw(nt..nt + nl, 0..1);
        }
        self.queue.submit([enc.finish()]);
        self.queue.present(frame);
        Ok(())
    }
}

fn depth_view(device: &wgpu::Device, w: u32, h: u32) -> wgpu::TextureView {
    device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("depth"),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        })
        .create_view(&Default::default())
}
