//! The native compositor: draws a client frame from impostors the way the
//! browser does (`web/src/compositor.ts`), with wgpu, so the bench measures
//! what a viewer would see. The sky map is looked up per pixel exactly as
//! the renderer and the browser look it up; then one textured quad per
//! impostor, back to front ([`crate::order`]), premultiplied RGBA blended
//! with (ONE, ONE_MINUS_SRC_ALPHA) on colour and alpha, no colour-space
//! conversion, trilinear filtering over box-filtered mipmaps (the sky
//! writes alpha 0, so a frame's alpha is what the impostors cover); an object in
//! a crossfade draws its outgoing image, then its new one. A near-field
//! ground patch is drawn as the browser draws it (`web/src/nearfield.ts`):
//! its texture draped over the tile's height grid, each cell split along
//! the diagonal whose end heights differ less (the browser cuts these
//! triangles into smaller pieces in their own planes, for its software
//! rasterizer's sake: the same surface), and patches alone test and write
//! depth, so a patch's own rises hide what lies behind them; quads neither
//! test nor write it.
//! Where an impostor shows window glass ([`Image::reflectance`]) the quad
//! adds the sky map's reflection per fragment with the view of the frame,
//! by Schlick's Fresnel term of f0 [`GLASS_F0`] (what SceneInfo.glass_f0
//! carries to the browser).

use crate::order::{back_to_front, DrawOrder};
use anyhow::{Context, Result};
use glam::DVec3;
use std::collections::HashMap;
use std::sync::Arc;
use trompe_core::camera::Camera;
use trompe_core::ground_detail::{cells_per_period, origin_cell, OCTAVES, PERIOD_M};
use trompe_core::scene::TileGrid;
use trompe_core::sky::SkyMap;
use trompe_proto::v1::HeightGrid;
use trompe_render::{Image, GLASS_F0};

/// The browser's near and far planes (web/src/compositor.ts).
pub const NEAR: f64 = 0.05;
pub const FAR: f64 = 100000.0;

/// One image of an object on its quad.
#[derive(Clone, Debug)]
pub struct Layer {
    /// Top-left, top-right, bottom-right, bottom-left, scene coordinates.
    pub corners: [DVec3; 4],
    /// Premultiplied RGBA8, rows top to bottom, and its glass reflectance
    /// where it shows windows.
    pub image: Arc<Image>,
    /// Scales all four channels (the crossfade).
    pub opacity: f32,
    /// A ground patch's height grid (ImpostorUpdate.drape): the image is
    /// draped over it, `corners` giving its texture coordinates, instead of
    /// put on the quad.
    pub drape: Option<Arc<HeightGrid>>,
}

/// What the client has for one object this frame.
#[derive(Clone, Debug)]
pub struct Quad {
    pub object: u32,
    pub order: DrawOrder,
    pub current: Layer,
    /// The image being replaced, drawn first while the crossfade runs.
    pub outgoing: Option<Layer>,
}

/// Where the compositor's time went: uploads (with their mip chains) and
/// whole frames (sky, quads and readback).
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct DrawStats {
    pub frames: usize,
    pub draw_s: f64,
    pub upload_s: f64,
    pub uploaded_texels: u64,
    pub layers_drawn: usize,
}

/// The sky and the textured quads, drawn as the browser's GLSL draws them
/// (web/src/shaders).
const SHADER: &str = include_str!("shaders/compositor.wgsl");

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Vertex {
    clip: [f32; 4],
    uv: [f32; 2],
    opacity: f32,
    from_eye: [f32; 3],
    /// Ground patches: the point's xy less the patch's detail origin, and
    /// the origin's cell ([`trompe_core::ground_detail::PERIOD_M`] units).
    ground: [f32; 2],
    cell: [u32; 2],
}

struct Texture {
    /// Held so the pointer key stays unique while the texture lives.
    _image: Arc<Image>,
    /// The image and its reflectance (or [`Compositor::no_glass`]).
    bind: wgpu::BindGroup,
}

/// A headless compositor of one viewport size, for one scene's sky and
/// tile grid.
pub struct Compositor {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter_name: String,
    width: u32,
    height: u32,
    grid: TileGrid,
    sky_uniform: wgpu::Buffer,
    sky_bind: wgpu::BindGroup,
    sky_pipeline: wgpu::RenderPipeline,
    quad_pipeline: wgpu::RenderPipeline,
    /// The quad pipeline with the depth test and write, for ground patches.
    ground_pipeline: wgpu::RenderPipeline,
    quad_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    /// The reflectance of an image without glass: one zero texel.
    no_glass: wgpu::TextureView,
    target: wgpu::Texture,
    depth_target: wgpu::Texture,
    readback: wgpu::Buffer,
    padded_row: u32,
    /// Uploaded impostor images, by the address of the image.
    textures: HashMap<usize, Texture>,
    /// Towards the sun and the cosine of its radius; its disk's colour and
    /// whether it shows.
    sun: [f32; 4],
    sun_color: [f32; 4],
    pub stats: DrawStats,
}

const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// One render pipeline of the compositor's shader module.
struct Stage<'a> {
    name: &'a str,
    layouts: &'a [Option<&'a wgpu::BindGroupLayout>],
    vs: &'a str,
    fs: &'a str,
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    blend: Option<wgpu::BlendState>,
    /// Only ground patches test and write depth (nearfield.ts).
    ground: bool,
}

fn render_pipeline(device: &wgpu::Device, module: &wgpu::ShaderModule, st: Stage) -> wgpu::RenderPipeline {
    let depth = wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(st.ground),
        // Less-equal: a detail block drawn after its tile's patch lies on
        // the same surface and must win there.
        depth_compare: Some(if st.ground { wgpu::CompareFunction::LessEqual } else { wgpu::CompareFunction::Always }),
        stencil: Default::default(),
        bias: Default::default(),
    };
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(st.name),
        bind_group_layouts: st.layouts,
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(st.name),
        layout: Some(&pl),
        vertex: wgpu::VertexState { module, entry_point: Some(st.vs), compilation_options: Default::default(), buffers: st.buffers },
        primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
        depth_stencil: Some(depth),
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(st.fs),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState { format: FORMAT, blend: st.blend, write_mask: wgpu::ColorWrites::ALL })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The sky's uniform buffer, bind group layout and bind group: its map as
/// RGBA8 texels, read with textureLoad.
fn sky_bindings(device: &wgpu::Device, queue: &wgpu::Queue, sky: &SkyMap) -> (wgpu::Buffer, wgpu::BindGroupLayout, wgpu::BindGroup) {
    let n = (sky.width * sky.height) as usize;
    let rgba: Vec<u8> = (0..n).flat_map(|k| [sky.rgb[3 * k], sky.rgb[3 * k + 1], sky.rgb[3 * k + 2], 255]).collect();
    let sky_texture = upload(device, queue, sky.width, sky.height, &[rgba]);
    let sky_uniform = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("sky"),
        size: 7 * 16,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let sky_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("sky"),
        entries: &[
            wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            },
            texture_entry(1, false),
        ],
    });
    let sky_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("sky"),
        layout: &sky_layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: sky_uniform.as_entire_binding() },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&sky_texture.create_view(&Default::default())),
            },
        ],
    });
    (sky_uniform, sky_layout, sky_bind)
}

/// The bind group layout of one impostor: its texels, the sampler, its glass.
fn quad_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("impostor"),
        entries: &[
            texture_entry(0, true),
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
            texture_entry(2, true),
        ],
    })
}

impl Compositor {
    pub fn new(width: u32, height: u32, sky: &SkyMap, grid: TileGrid) -> Result<Self> {
        let (adapter, device, queue) = crate::wgpu_device::headless()?;
        let adapter_name = adapter.get_info().name;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("compositor"),
            source: wgpu::ShaderSource::Wgsl((detail_octaves_wgsl() + SHADER).into()),
        });
        // A viewport-sized render target.
        let attachment = |label: &str, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | usage,
                view_formats: &[],
            })
        };
        let target = attachment("frame", FORMAT, wgpu::TextureUsages::COPY_SRC);
        let padded_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded_row * height) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });

        let (sky_uniform, sky_layout, sky_bind) = sky_bindings(&device, &queue, sky);
        let quad_layout = quad_layout(&device);
        let pipeline =
            |name: &str,
             layouts: &[Option<&wgpu::BindGroupLayout>],
             vs: &str,
             fs: &str,
             buffers: &[Option<wgpu::VertexBufferLayout>],
             blend: Option<wgpu::BlendState>,
             ground: bool| { render_pipeline(&device, &module, Stage { name, layouts, vs, fs, buffers, blend, ground }) };
        let sky_pipeline = pipeline("sky", &[Some(&sky_layout)], "sky_vs", "sky_fs", &[], None, false);
        let premultiplied = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
            operation: wgpu::BlendOperation::Add,
        };
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x2, 2 => Float32, 3 => Float32x3, 4 => Float32x2, 5 => Uint32x2],
        };
        let blend = Some(wgpu::BlendState { color: premultiplied, alpha: premultiplied });
        let quad_pipeline = pipeline(
            "impostor",
            &[Some(&sky_layout), Some(&quad_layout)],
            "quad_vs",
            "quad_fs",
            &[Some(vertex_layout.clone())],
            blend,
            false,
        );
        let ground_pipeline =
            pipeline("ground patch", &[Some(&sky_layout), Some(&quad_layout)], "quad_vs", "ground_fs", &[Some(vertex_layout)], blend, true);
        let depth_target = attachment("depth", DEPTH_FORMAT, wgpu::TextureUsages::empty());
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("trilinear"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let no_glass = upload(&device, &queue, 1, 1, &[vec![0; 4]]).create_view(&Default::default());
        let mut c = Compositor {
            device,
            queue,
            adapter_name,
            width,
            height,
            grid,
            sky_uniform,
            sky_bind,
            sky_pipeline,
            quad_pipeline,
            ground_pipeline,
            quad_layout,
            sampler,
            no_glass,
            target,
            depth_target,
            readback,
            padded_row,
            textures: HashMap::new(),
            sun: [0.0; 4],
            sun_color: [0.0; 4],
            stats: DrawStats::default(),
        };
        c.set_sun(sky);
        Ok(c)
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The adapter it draws on ("llvmpipe" for lavapipe).
    pub fn adapter(&self) -> &str {
        &self.adapter_name
    }

    fn set_sun(&mut self, sky: &SkyMap) {
        self.sun = [sky.sun.x as f32, sky.sun.y as f32, sky.sun.z as f32, sky.sun_radius_deg.to_radians().cos() as f32];
        self.sun_color = [sky.sun_color[0], sky.sun_color[1], sky.sun_color[2], if sky.sun_radius_deg > 0.0 { 1.0 } else { 0.0 }];
    }

    /// Draws one frame from `cam` (whose viewport must be this
    /// compositor's): the sky, then every quad back to front.
    /// The key of `image`'s texture, uploaded with its mip chain (and its
    /// glass's) the first time a frame draws it.
    fn texture(&mut self, image: &Arc<Image>) -> usize {
        let key = Arc::as_ptr(image) as usize;
        if self.textures.contains_key(&key) {
            return key;
        }
        let t_up = std::time::Instant::now();
        let (w, h) = (image.width, image.height);
        let t = upload(&self.device, &self.queue, w, h, &mipmaps(w, h, &image.rgba));
        // The same mip chain and filtering as the image, as the browser has it.
        let glass =
            image.reflectance.as_ref().map(|r| upload(&self.device, &self.queue, w, h, &mipmaps(w, h, r)).create_view(&Default::default()));
        let bind = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &self.quad_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&t.create_view(&Default::default())) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(&self.sampler) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(glass.as_ref().unwrap_or(&self.no_glass)) },
            ],
        });
        self.textures.insert(key, Texture { _image: image.clone(), bind });
        self.stats.upload_s += t_up.elapsed().as_secs_f64();
        let planes = if glass.is_some() { 2 } else { 1 };
        self.stats.uploaded_texels += planes * (w * h) as u64;
        key
    }

    /// The frame just drawn, read back as RGBA8 rows, top to bottom.
    fn read_frame(&mut self) -> Result<Vec<u8>> {
        let slice = self.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).context("waiting for the frame")?;
        rx.recv().context("the frame's readback was dropped")?.context("mapping the frame")?;
        let mut rgba = Vec::with_capacity((self.width * self.height * 4) as usize);
        {
            let data = slice.get_mapped_range().context("reading the frame")?;
            for row in data.chunks_exact(self.padded_row as usize) {
                rgba.extend_from_slice(&row[..(self.width * 4) as usize]);
            }
        }
        self.readback.unmap();
        Ok(rgba)
    }

    pub fn draw(&mut self, cam: &Camera, quads: &[Quad]) -> Result<Image> {
        let t0 = std::time::Instant::now();
        anyhow::ensure!(
            (cam.width, cam.height) == (self.width, self.height),
            "camera viewport {}x{} is not the compositor's {}x{}",
            cam.width,
            cam.height,
            self.width,
            self.height
        );
        let tan = (0.5 * cam.fov_y_deg.to_radians()).tan();
        let aspect = self.width as f64 / self.height as f64;
        let v4 = |v: DVec3| [v.x as f32, v.y as f32, v.z as f32, 0.0];
        let view = [self.width as f32, self.height as f32, tan as f32, aspect as f32];
        let uniform: [[f32; 4]; 7] =
            [v4(cam.forward), v4(cam.right), v4(cam.up), self.sun, self.sun_color, view, [GLASS_F0, 0.0, 0.0, 0.0]];
        self.queue.write_buffer(&self.sky_uniform, 0, bytemuck::cast_slice(&uniform));

        let keyed: Vec<(&DrawOrder, u32)> = quads.iter().map(|q| (&q.order, q.object)).collect();
        let sorted = back_to_front(&keyed, cam.eye, cam.forward, Some(&self.grid));
        // Each layer's corners in clip space, computed in f64 relative to the
        // eye (the browser's float32 matrices agree to far below a pixel).
        let clip = |p: DVec3| {
            let d = p - cam.eye;
            let (x, y, z) = (d.dot(cam.right), d.dot(cam.up), d.dot(cam.forward));
            [(x / (tan * aspect)) as f32, (y / tan) as f32, ((z - NEAR) * FAR / (FAR - NEAR)) as f32, z as f32]
        };
        let mut vertices: Vec<Vertex> = Vec::new();
        // Per draw: its texture, its vertices, and whether it is a ground patch.
        let mut draws: Vec<(usize, std::ops::Range<u32>, bool)> = Vec::new();
        let mut used = std::collections::HashSet::new();
        for k in sorted {
            let q = &quads[k];
            for layer in q.outgoing.iter().chain(std::iter::once(&q.current)) {
                if layer.opacity <= 0.0 || layer.image.width == 0 || layer.image.height == 0 {
                    continue;
                }
                let key = self.texture(&layer.image);
                used.insert(key);
                let first = vertices.len() as u32;
                // The detail texture's origin: on its period's grid at the
                // patch's top-left corner.
                let cell = [origin_cell(layer.corners[0].x), origin_cell(layer.corners[0].y)];
                let vertex = |p: DVec3, uv: [f32; 2]| Vertex {
                    clip: clip(p),
                    uv,
                    opacity: layer.opacity,
                    from_eye: (p - cam.eye).as_vec3().to_array(),
                    ground: [(p.x - cell[0] as f64 * PERIOD_M) as f32, (p.y - cell[1] as f64 * PERIOD_M) as f32],
                    cell: cell.map(|c| c as u32),
                };
                match &layer.drape {
                    None => {
                        let uv = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
                        vertices.extend([0, 1, 2, 0, 2, 3].map(|i| vertex(layer.corners[i], uv[i])));
                    }
                    Some(grid) => vertices.extend(drape_triangles(grid, &layer.corners)?.into_iter().map(|(p, uv)| vertex(p, uv))),
                }
                draws.push((key, first..vertices.len() as u32, layer.drape.is_some()));
            }
        }
        let vertex_buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("quads"),
            size: (vertices.len().max(1) * std::mem::size_of::<Vertex>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue.write_buffer(&vertex_buffer, 0, bytemuck::cast_slice(&vertices));

        let view = self.target.create_view(&Default::default());
        let depth_view = self.depth_target.create_view(&Default::default());
        let mut enc = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("frame"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::BLACK), store: wgpu::StoreOp::Store },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.sky_pipeline);
            pass.set_bind_group(0, &self.sky_bind, &[]);
            pass.draw(0..3, 0..1);
            pass.set_bind_group(0, &self.sky_bind, &[]);
            pass.set_vertex_buffer(0, vertex_buffer.slice(..));
            for (key, range, ground) in &draws {
                pass.set_pipeline(if *ground { &self.ground_pipeline } else { &self.quad_pipeline });
                pass.set_bind_group(1, &self.textures[key].bind, &[]);
                pass.draw(range.clone(), 0..1);
            }
        }
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.target,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(self.padded_row), rows_per_image: None },
            },
            wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
        );
        self.queue.submit([enc.finish()]);
        let rgba = self.read_frame()?;
        // Keep the textures this frame drew: the next frame shows most of them.
        self.textures.retain(|k, _| used.contains(k));
        self.stats.frames += 1;
        self.stats.layers_drawn += draws.len();
        self.stats.draw_s += t0.elapsed().as_secs_f64();
        Ok(Image { width: self.width, height: self.height, rgba, reflectance: None })
    }
}

/// The detail octaves and the water texels' alpha as WGSL constants, from
/// the table and value the renderer uses.
fn detail_octaves_wgsl() -> String {
    let rows: Vec<String> = OCTAVES
        .iter()
        .flatten()
        .map(|o| format!("vec4<f32>({:?}, {:?}, {}.0, {}.0)", o.wavelength as f32, o.amplitude, o.seed, cells_per_period(o)))
        .collect();
    format!(
        "var<private> DETAIL_OCTAVES: array<vec4<f32>, {}> = array<vec4<f32>, {}>({});\nconst WATER_ALPHA: f32 = {}.0;\n",
        rows.len(),
        rows.len(),
        rows.join(", "),
        trompe_core::ground_detail::WATER_ALPHA
    )
}

/// A ground patch's triangles as `web/src/nearfield.ts` makeDrapeGeometry
/// makes them: the grid's cells, each split along the diagonal whose end
/// heights differ less, with texture coordinates from the xy of the
/// corners TL, TR, BR, BL, (s, t) at TL + s (TR - TL) + t (BL - TL).
pub fn drape_triangles(grid: &HeightGrid, corners: &[DVec3; 4]) -> Result<Vec<(DVec3, [f32; 2])>> {
    let (nx, ny) = (grid.nx as usize, grid.ny as usize);
    anyhow::ensure!(
        nx >= 2 && ny >= 2 && grid.spacing > 0.0 && grid.heights.len() == nx * ny,
        "a ground patch's height grid is malformed: {nx} x {ny} at {} m with {} heights",
        grid.spacing,
        grid.heights.len()
    );
    let [tl, tr, _, bl] = *corners;
    let (sx, ty) = (tr.x - tl.x, bl.y - tl.y);
    anyhow::ensure!(sx != 0.0 && ty != 0.0, "a ground patch's corners span no area");
    let point = |k: usize| {
        let (i, j) = (k % nx, k / nx);
        let p = DVec3::new(grid.min_x + i as f64 * grid.spacing, grid.min_y + j as f64 * grid.spacing, grid.heights[k] as f64);
        (p, [((p.x - tl.x) / sx) as f32, ((p.y - tl.y) / ty) as f32])
    };
    let h = |k: usize| grid.heights[k] as f64;
    let mut out = Vec::with_capacity(6 * (nx - 1) * (ny - 1));
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let a = j * nx + i;
            let (b, c, d) = (a + 1, a + nx + 1, a + nx);
            let cell = if (h(a) - h(c)).abs() <= (h(b) - h(d)).abs() { [a, b, c, a, c, d] } else { [a, b, d, b, c, d] };
            out.extend(cell.map(point));
        }
    }
    Ok(out)
}

fn texture_entry(binding: u32, filterable: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// A texture with the given mip levels (RGBA8, level 0 first).
fn upload(device: &wgpu::Device, queue: &wgpu::Queue, width: u32, height: u32, levels: &[Vec<u8>]) -> wgpu::Texture {
    let t = device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
        mip_level_count: levels.len() as u32,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: FORMAT,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (level, data) in levels.iter().enumerate() {
        let (w, h) = ((width >> level).max(1), (height >> level).max(1));
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &t,
                mip_level: level as u32,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            data,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * w), rows_per_image: Some(h) },
            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        );
    }
    t
}

/// The mip chain WebGL's generateMipmap makes of RGBA8 texels `rgba`
/// (each level half the last, rounded down, to 1x1): every texel a
/// bilinear sample of the level above at its centre, which is the 2x2 box
/// average where sizes are even (what a linear-filtered blit does).
pub fn mipmaps(width: u32, height: u32, rgba: &[u8]) -> Vec<Vec<u8>> {
    let mut levels = vec![rgba.to_vec()];
    let (mut w, mut h) = (width, height);
    while w > 1 || h > 1 {
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let src = levels.last().unwrap();
        let at = |i: i64, j: i64, c: usize| src[((j.clamp(0, h as i64 - 1) * w as i64 + i.clamp(0, w as i64 - 1)) * 4) as usize + c] as f32;
        let mut out = vec![0u8; (nw * nh * 4) as usize];
        for j in 0..nh {
            for i in 0..nw {
                // Centre of the destination texel in source texels, minus a half.
                let x = (i as f64 + 0.5) * w as f64 / nw as f64 - 0.5;
                let y = (j as f64 + 0.5) * h as f64 / nh as f64 - 0.5;
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
                let (x0, y0) = (x0 as i64, y0 as i64);
                for c in 0..4 {
                    let top = at(x0, y0, c) * (1.0 - fx) + at(x0 + 1, y0, c) * fx;
                    let bottom = at(x0, y0 + 1, c) * (1.0 - fx) + at(x0 + 1, y0 + 1, c) * fx;
                    out[((j * nw + i) * 4) as usize + c] = (top * (1.0 - fy) + bottom * fy + 0.5) as u8;
                }
            }
        }
        levels.push(out);
        (w, h) = (nw, nh);
    }
    levels
}

/// A frame as the browser exported it (`window.trompe.exportFrame()` in
/// web/src/main.ts): its camera and every impostor it holds, corners as the
/// browser's float32 quads have them.
#[derive(Debug, serde::Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ExportedFrame {
    pub width: u32,
    pub height: u32,
    pub pose: ExportedPose,
    pub quads: Vec<ExportedQuad>,
}

#[derive(Debug, serde::Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ExportedPose {
    pub position: [f64; 3],
    pub forward: [f64; 3],
    pub up: [f64; 3],
    pub fov_y_deg: f64,
}

#[derive(Debug, serde::Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ExportedQuad {
    pub object_id: u32,
    pub corners: [[f64; 3]; 4],
    pub width: u32,
    pub height: u32,
    pub order: DrawOrder,
    pub weight: f32,
    pub rgba: String,
    /// Base64 glass reflectance (ImpostorUpdate.reflectance's layout), where
    /// the impostor shows glass.
    #[serde(default)]
    pub reflectance: Option<String>,
    /// A ground patch's height grid, where the image is draped over it.
    #[serde(default)]
    pub drape: Option<ExportedGrid>,
}

#[derive(Debug, serde::Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct ExportedGrid {
    pub min_x: f64,
    pub min_y: f64,
    pub spacing: f64,
    pub nx: u32,
    pub ny: u32,
    pub heights: Vec<f32>,
}

impl ExportedFrame {
    pub fn read(file: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
        serde_json::from_str(&text).with_context(|| format!("{}: not an exported frame", file.display()))
    }

    pub fn camera(&self) -> Result<Camera> {
        let p = &self.pose;
        Ok(Camera::look(DVec3::from(p.position), DVec3::from(p.forward), DVec3::from(p.up), p.fov_y_deg, self.width, self.height)?)
    }

    /// The quads to draw, texels decoded and checked against their size.
    pub fn quads(&self) -> Result<Vec<Quad>> {
        use base64::Engine as _;
        self.quads
            .iter()
            .map(|q| {
                let decode = |what: &str, b64: &str| -> Result<Vec<u8>> {
                    let texels = base64::engine::general_purpose::STANDARD
                        .decode(b64)
                        .with_context(|| format!("object {}: {what} is not base64", q.object_id))?;
                    anyhow::ensure!(
                        texels.len() == (q.width * q.height * 4) as usize,
                        "object {}: {} bytes of {what} for {}x{} RGBA",
                        q.object_id,
                        texels.len(),
                        q.width,
                        q.height
                    );
                    Ok(texels)
                };
                let rgba = decode("rgba", &q.rgba)?;
                let reflectance = q.reflectance.as_deref().map(|r| decode("reflectance", r)).transpose()?;
                let drape = q.drape.as_ref().map(|g| {
                    Arc::new(HeightGrid {
                        min_x: g.min_x,
                        min_y: g.min_y,
                        spacing: g.spacing,
                        nx: g.nx,
                        ny: g.ny,
                        heights: g.heights.clone(),
                    })
                });
                let current = Layer {
                    corners: q.corners.map(DVec3::from),
                    image: Arc::new(Image { width: q.width, height: q.height, rgba, reflectance }),
                    opacity: q.weight,
                    drape,
                };
                Ok(Quad { object: q.object_id, order: q.order.clone(), current, outgoing: None })
            })
            .collect()
    }
}

/// An RGBA8 PNG (what the browser's frame capture is saved as).
pub fn read_png(file: &std::path::Path) -> Result<Image> {
    let decoder =
        png::Decoder::new(std::io::BufReader::new(std::fs::File::open(file).with_context(|| format!("opening {}", file.display()))?));
    let mut reader = decoder.read_info().with_context(|| format!("{}: not a PNG", file.display()))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).with_context(|| format!("decoding {}", file.display()))?;
    anyhow::ensure!(
        info.color_type == png::ColorType::Rgba && info.bit_depth == png::BitDepth::Eight,
        "{}: {:?} {:?}, not 8-bit RGBA",
        file.display(),
        info.color_type,
        info.bit_depth
    );
    buf.truncate(info.buffer_size());
    Ok(Image { width: info.width, height: info.height, rgba: buf, reflectance: None })
}

#[cfg(test)]
mod tests {
    use super::*;
    use trompe_core::scene::synthetic;
    use trompe_render::reflection;

    /// An opaque black quad over the whole view, all glass of one normal:
    /// every pixel is the reference renderer's reflection along its ray
    /// (`trompe render` per sample), and nothing without the reflectance.
    /// Measured on lavapipe: at most 0.503 of 255 off, the output's rounding.
    #[test]
    fn glass_reflects_the_sky_map_as_the_reference_renderer_does() {
        let scene = synthetic::generate(&synthetic::Params { size: 320.0, tiles: 2, buildings: 0, trees: 0, ..Default::default() });
        let (w, h) = (64, 48);
        let mut c = Compositor::new(w, h, &scene.sky, scene.tiles).unwrap();
        let cam = Camera::look(DVec3::new(0.0, 0.0, 10.0), DVec3::new(1.0, 0.3, -0.2), DVec3::Z, 60.0, w, h).unwrap();
        // Facing back at the viewer and tilted up, so the mirror rays see the sky, at grazing and near head-on angles.
        let encoded = [255u8, 40, 110, 200];
        let n = (DVec3::new(encoded[1] as f64, encoded[2] as f64, encoded[3] as f64) / 255.0 * 2.0 - 1.0).normalize().as_vec3();
        let (tw, th) = (8, 8);
        let quad = |reflectance: Option<Vec<u8>>| {
            let p = |x: f64, y: f64| cam.eye + 5.0 * cam.ray_dir(x, y);
            let image = Image { width: tw, height: th, rgba: [0, 0, 0, 255].repeat((tw * th) as usize), reflectance };
            let layer = Layer {
                corners: [p(-10.0, -10.0), p(w as f64 + 10.0, -10.0), p(w as f64 + 10.0, h as f64 + 10.0), p(-10.0, h as f64 + 10.0)],
                image: Arc::new(image),
                opacity: 1.0,
                drape: None,
            };
            vec![Quad {
                object: 1,
                order: DrawOrder { tile: 0, layer: 0, anchor: None, tiles: Vec::new() },
                current: layer,
                outgoing: None,
            }]
        };
        let img = c.draw(&cam, &quad(Some(encoded.repeat((tw * th) as usize)))).unwrap();
        let mut worst: f32 = 0.0;
        for y in 0..h {
            for x in 0..w {
                let d = cam.ray_dir(x as f64 + 0.5, y as f64 + 0.5).normalize();
                let want = reflection(&scene, d, n);
                for k in 0..3 {
                    worst = worst.max((img.rgba[((y * w + x) * 4) as usize + k] as f32 - 255.0 * want[k]).abs());
                }
            }
        }
        assert!(worst <= 1.0, "off by {worst} of 255 from the reference's reflection");
        let bright = img.rgba.chunks(4).filter(|p| p[..3].iter().any(|v| *v >= 4)).count();
        assert!(bright > (w * h / 2) as usize, "the reflection shows: {bright} pixels");

        let plain = c.draw(&cam, &quad(None)).unwrap();
        assert!(plain.rgba.chunks(4).all(|p| p[..3] == [0, 0, 0]), "no reflectance, no reflection");
    }

    /// A black ground patch of water (alpha WATER_ALPHA) seen from 2 m up:
    /// every pixel on it is the reference renderer's reflection about the
    /// vertical along its ray, as `trompe render` adds to water; the same
    /// patch marked grass has no reflection.
    #[test]
    fn water_in_a_ground_patch_mirrors_the_sky_as_the_reference_renderer_does() {
        use trompe_core::ground_detail::{DetailKind, WATER_ALPHA};
        let scene = synthetic::generate(&synthetic::Params { size: 320.0, tiles: 2, buildings: 0, trees: 0, ..Default::default() });
        let (w, h) = (64, 48);
        let mut c = Compositor::new(w, h, &scene.sky, scene.tiles).unwrap();
        let cam = Camera::look(DVec3::new(0.0, -20.0, 2.0), DVec3::new(0.0, 1.0, -0.3), DVec3::Z, 60.0, w, h).unwrap();
        let corners =
            [DVec3::new(-60.0, 60.0, 0.0), DVec3::new(60.0, 60.0, 0.0), DVec3::new(60.0, -60.0, 0.0), DVec3::new(-60.0, -60.0, 0.0)];
        let grid = HeightGrid { min_x: -60.0, min_y: -60.0, spacing: 30.0, nx: 5, ny: 5, heights: vec![0.0; 25] };
        let lake = |alpha: u8| Image { width: 16, height: 16, rgba: [0, 0, 0, alpha].repeat(16 * 16), reflectance: None };
        let img = c.draw(&cam, &patch(corners, lake(WATER_ALPHA), Some(grid.clone()))).unwrap();
        let (mut worst, mut on): (f32, usize) = (0.0, 0);
        for y in 0..h {
            for x in 0..w {
                let d = cam.ray_dir(x as f64 + 0.5, y as f64 + 0.5).normalize();
                let p = cam.eye + d * (-cam.eye.z / d.z);
                if d.z >= -0.05 || p.truncate().abs().max_element() > 55.0 {
                    continue;
                }
                on += 1;
                let want = reflection(&scene, d, glam::Vec3::Z);
                for k in 0..3 {
                    worst = worst.max((img.rgba[((y * w + x) * 4) as usize + k] as f32 - 255.0 * want[k]).abs());
                }
            }
        }
        assert!(on > (w * h / 3) as usize, "the lake covers {on} pixels");
        assert!(worst <= 1.5, "off by {worst} of 255 from the reference's reflection");
        let grass = c.draw(&cam, &patch(corners, lake(DetailKind::Grass.alpha()), Some(grid))).unwrap();
        let lit = grass.rgba.chunks(4).zip(img.rgba.chunks(4)).filter(|(g, w)| g[..3] == [0, 0, 0] && w[..3] != [0, 0, 0]).count();
        assert!(lit > on / 2, "black grass stays black where black water mirrors the sky: {lit} pixels");
    }

    fn patch(corners: [DVec3; 4], image: Image, drape: Option<HeightGrid>) -> Vec<Quad> {
        let current = Layer { corners, image: Arc::new(image), opacity: 1.0, drape: drape.map(Arc::new) };
        vec![Quad { object: 1, order: DrawOrder { tile: 0, layer: 0, anchor: None, tiles: Vec::new() }, current, outgoing: None }]
    }

    /// Rows top (north, +y) to bottom: `north` over the upper half, `south` below.
    fn halves(side: u32, north: [u8; 4], south: [u8; 4]) -> Image {
        let rgba = (0..side).flat_map(|j| if j < side / 2 { north } else { south }.repeat(side as usize)).collect();
        Image { width: side, height: side, rgba, reflectance: None }
    }

    /// A flat ground patch draped over its grid is the quad of its corners:
    /// the same plane, the same texture coordinates.
    #[test]
    fn a_flat_drape_draws_as_its_quad() {
        let scene = synthetic::generate(&synthetic::Params { size: 320.0, tiles: 2, buildings: 0, trees: 0, ..Default::default() });
        let (w, h) = (96, 72);
        let mut c = Compositor::new(w, h, &scene.sky, scene.tiles).unwrap();
        let cam = Camera::look(DVec3::new(-3.0, -25.0, 12.0), DVec3::new(0.1, 1.0, -0.6), DVec3::Z, 60.0, w, h).unwrap();
        let corners =
            [DVec3::new(-20.0, 20.0, 0.0), DVec3::new(20.0, 20.0, 0.0), DVec3::new(20.0, -20.0, 0.0), DVec3::new(-20.0, -20.0, 0.0)];
        let grid = HeightGrid { min_x: -20.0, min_y: -20.0, spacing: 5.0, nx: 9, ny: 9, heights: vec![0.0; 81] };
        let image = || halves(16, [20, 40, 200, 255], [200, 30, 30, 255]);
        let quad = c.draw(&cam, &patch(corners, image(), None)).unwrap();
        let draped = c.draw(&cam, &patch(corners, image(), Some(grid))).unwrap();
        let e = crate::measure::rms(&quad, &draped);
        assert!(e < 0.5, "draped against quad: RMS {e}");
    }

    /// A patch's own rise hides what lies behind it: seen from low down, a
    /// ridge's near face (the image's southern half) covers its far slope
    /// (the northern half), though the far slope's cells are drawn later.
    #[test]
    fn a_ground_patch_hides_what_lies_behind_its_own_rise() {
        let scene = synthetic::generate(&synthetic::Params { size: 320.0, tiles: 2, buildings: 0, trees: 0, ..Default::default() });
        let (w, h) = (64, 48);
        let mut c = Compositor::new(w, h, &scene.sky, scene.tiles).unwrap();
        let cam = Camera::look(DVec3::new(0.0, -30.0, 1.0), DVec3::new(0.0, 30.0, 1.5), DVec3::Z, 60.0, w, h).unwrap();
        let corners =
            [DVec3::new(-10.0, 10.0, 0.0), DVec3::new(10.0, 10.0, 0.0), DVec3::new(10.0, -10.0, 0.0), DVec3::new(-10.0, -10.0, 0.0)];
        let ridge = HeightGrid {
            min_x: -10.0,
            min_y: -10.0,
            spacing: 10.0,
            nx: 3,
            ny: 3,
            heights: vec![0.0, 0.0, 0.0, 5.0, 5.0, 5.0, 0.0, 0.0, 0.0],
        };
        let img = c.draw(&cam, &patch(corners, halves(16, [0, 0, 255, 255], [255, 0, 0, 255]), Some(ridge))).unwrap();
        let px = |x: u32, y: u32| &img.rgba[((y * w + x) * 4) as usize..][..3];
        // The centre ray meets the near face at y = -5.6, z = 2.2; it would
        // pass through the far slope at y = 4.5 without the depth test.
        let centre = px(w / 2, h / 2);
        assert!(centre[0] > 200 && centre[2] < 40, "the near face shows at the centre: {centre:?}");
        let top = px(w / 2, 0);
        assert!(top[0] < 200, "the sky shows above the ridge: {top:?}");
    }

    /// A ground patch's alpha names its detail texture, which the
    /// compositor adds per pixel as the renderer's model gives it: on a
    /// flat patch seen from eye height, far from the origin, every pixel is
    /// the texel's colour times the model's detail at the point the pixel's
    /// centre sees, with the pixel's footprint.
    #[test]
    fn a_ground_patch_shows_the_detail_texture_its_alpha_names() {
        use trompe_core::ground_detail::{detail, DetailKind};
        use trompe_core::sky::{srgb_decode, srgb_encode};
        let scene = synthetic::generate(&synthetic::Params { size: 320.0, tiles: 2, buildings: 0, trees: 0, ..Default::default() });
        let (w, h) = (96, 72);
        let mut c = Compositor::new(w, h, &scene.sky, scene.tiles).unwrap();
        let o = DVec3::new(52_000.3, 4_100_000.7, 0.0);
        // A narrow view, so its pixels are a few millimetres on the ground.
        let cam = Camera::look(o + DVec3::new(0.0, -1.0, 1.2), DVec3::new(0.0, 1.6, -1.2), DVec3::Z, 8.0, w, h).unwrap();
        let corners =
            [DVec3::new(-4.0, 4.0, 0.0), DVec3::new(4.0, 4.0, 0.0), DVec3::new(4.0, -4.0, 0.0), DVec3::new(-4.0, -4.0, 0.0)].map(|p| p + o);
        let grid = HeightGrid { min_x: o.x - 4.0, min_y: o.y - 4.0, spacing: 4.0, nx: 3, ny: 3, heights: vec![0.0; 9] };
        let texel = [90u8, 120, 40];
        for kind in DetailKind::ALL {
            let image =
                Image { width: 64, height: 64, rgba: [texel[0], texel[1], texel[2], kind.alpha()].repeat(64 * 64), reflectance: None };
            let img = c.draw(&cam, &patch(corners, image, Some(grid.clone()))).unwrap();
            let (mut sq, mut n) = (0.0, 0);
            // The green channel's range, drawn and wanted.
            let (mut spread, mut wanted) = ((255.0f32, 0.0f32), (255.0f32, 0.0f32));
            for j in 0..h {
                for i in 0..w {
                    let d = cam.ray_dir(i as f64 + 0.5, j as f64 + 0.5);
                    let t = -cam.eye.z / d.z;
                    if !(t > 0.0) {
                        continue;
                    }
                    let p = cam.eye + d * t;
                    if (p - o).abs().max_element() > 3.9 {
                        continue;
                    }
                    let f = detail(kind, p.truncate(), t * d.length() / cam.focal_px());
                    let got = &img.rgba[((j * w + i) * 4) as usize..][..3];
                    for k in 0..3 {
                        let want = (srgb_encode(srgb_decode(texel[k] as f32 / 255.0) * f) * 255.0).round();
                        sq += (got[k] as f64 - want as f64).powi(2);
                        n += 1;
                        if k == 1 {
                            spread = (spread.0.min(got[1] as f32), spread.1.max(got[1] as f32));
                            wanted = (wanted.0.min(want), wanted.1.max(want));
                        }
                    }
                }
            }
            let e = (sq / n as f64).sqrt();
            assert!(n > w as usize * h as usize, "{kind:?}: the patch covers {n} channels");
            assert!(e < 1.0, "{kind:?}: RMS {e} against the model");
            assert!(wanted.1 - wanted.0 > 5.0, "{kind:?}: the view shows no detail: green {wanted:?}");
            assert!(spread.1 - spread.0 > 0.8 * (wanted.1 - wanted.0), "{kind:?}: green spans {spread:?}, the model {wanted:?}");
        }
    }
}
