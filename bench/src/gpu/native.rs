//! Appendix A.2 measured natively through wgpu: right triangles of each
//! side, target-filling triangles in each pixel mode, and texture uploads,
//! into a square RGBA8 target. Each time is one submission waited for with
//! `Device::poll` (the GPU has finished when it returns), less the same
//! submission with nothing drawn; a draw repeats its mesh as instances
//! until it takes [`Plan::draw_s`], and the median of the runs is what
//! the fit reads.

use super::mesh::{self, Mesh};
use super::samples::{median, Draw, Measurements, PixelDraw, PixelMode, Upload};
use super::Plan;
use anyhow::{Context, Result};
use std::time::Instant;
use wgpu::util::DeviceExt;

/// Side of the square render target, pixels.
pub const TARGET: u32 = 1024;
/// Side of the texture the textured modes repeat across the target.
const PATTERN: u32 = 256;
/// Side of the quad each uploaded texture is drawn on.
const UPLOAD_QUAD: u32 = 8;
const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Most instances of one mesh in one draw.
const MAX_INSTANCES: u32 = 1 << 16;
/// Fewest and most textures uploaded in one run: enough small ones that a
/// run outlasts the timer's resolution.
const UPLOADS: std::ops::RangeInclusive<u32> = 16..=4096;

/// A wgpu device with the target, the four pipelines of [`PixelMode`] and
/// the repeating texture.
pub struct Bench {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// Read back only by the coverage test; `view` draws into it.
    #[cfg_attr(not(test), allow(dead_code))]
    target: wgpu::Texture,
    view: wgpu::TextureView,
    globals: wgpu::BindGroup,
    texture_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    pattern: wgpu::BindGroup,
    pipelines: Vec<(PixelMode, wgpu::RenderPipeline)>,
    pub adapter: wgpu::AdapterInfo,
}

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
    triangles: u32,
}

impl Bench {
    pub fn new() -> Result<Bench> {
        let (adapter, device, queue) = crate::wgpu_device::headless()?;
        let target = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("gpu model target"),
            size: wgpu::Extent3d { width: TARGET, height: TARGET, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = target.create_view(&Default::default());
        let size = [TARGET as f32, TARGET as f32, 0.0, 0.0];
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("target size"),
            contents: bytemuck::cast_slice(&size),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: None,
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let globals = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &globals_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }],
        });
        let texture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: None,
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: None,
            bind_group_layouts: &[Some(&globals_layout), Some(&texture_layout)],
            immediate_size: 0,
        });
        let shader = device.create_shader_module(wgpu::include_wgsl!("draw.wgsl"));
        let pipelines = PixelMode::ALL.into_iter().map(|mode| (mode, pipeline(&device, &layout, &shader, mode))).collect();
        let pattern = texture(&device, PATTERN);
        queue.write_texture(pattern.as_image_copy(), &texels(PATTERN), copy_layout(PATTERN), extent(PATTERN));
        let pattern = bind_texture(&device, &texture_layout, &sampler, &pattern);
        Ok(Bench { adapter: adapter.get_info(), pattern, device, queue, target, view, globals, texture_layout, sampler, pipelines })
    }

    /// Runs the whole plan.
    pub fn measure(&self, plan: &Plan) -> Result<Measurements> {
        let baseline = self.baseline(plan.runs)?;
        let mut triangles = Vec::new();
        for &side in &plan.sides {
            triangles.push(self.draw(plan, baseline, side, PixelMode::Plain)?);
        }
        let mut pixels = Vec::new();
        for mode in PixelMode::ALL {
            pixels.push(PixelDraw { mode, draw: self.draw(plan, baseline, TARGET, mode)? });
        }
        let mut uploads = Vec::new();
        for &size in &plan.upload_sizes {
            uploads.push(self.upload(plan, size)?);
        }
        let a = &self.adapter;
        Ok(Measurements {
            key: "wgpu".into(),
            device: a.name.clone(),
            api: format!("wgpu {:?}, {} {}", a.backend, a.driver, a.driver_info).trim().to_string(),
            target_px: TARGET,
            triangles,
            pixels,
            uploads,
        })
    }

    /// Median time of a submission that only clears the target.
    fn baseline(&self, runs: usize) -> Result<f64> {
        self.timed(|_| {}, |_| {})?;
        let times = (0..2 * runs).map(|_| self.timed(|_| {}, |_| {})).collect::<Result<Vec<_>>>()?;
        Ok(median(&times))
    }

    /// Right triangles of `side` in `mode`, as many instances of the mesh
    /// as take about `plan.draw_s`.
    fn draw(&self, plan: &Plan, baseline: f64, side: u32, mode: PixelMode) -> Result<Draw> {
        let mesh = self.upload_mesh(&mesh::right_triangles(side, TARGET));
        let run = |instances: u32| self.timed(|_| {}, |pass| self.record(pass, &mesh, mode, instances)).map(|t| t - baseline);
        let mut instances = 1;
        loop {
            // The fastest of three: a busy machine only ever adds time, and
            // one slow run must not stop the growth early.
            let t = (0..3).map(|_| run(instances)).collect::<Result<Vec<_>>>()?.into_iter().fold(f64::INFINITY, f64::min);
            let grow = plan.draw_s / t.max(plan.draw_s / 64.0);
            if grow < 2.0 || instances == MAX_INSTANCES {
                instances = ((instances as f64 * grow).ceil() as u32).clamp(1, MAX_INSTANCES);
                break;
            }
            instances = ((instances as f64 * grow.min(64.0)) as u32).min(MAX_INSTANCES);
        }
        let seconds = (0..plan.runs).map(|_| run(instances)).collect::<Result<Vec<_>>>()?;
        Ok(Draw { side_px: side, triangles: mesh.triangles as u64 * instances as u64, seconds })
    }

    /// `textures` distinct textures of `size` uploaded and each drawn once,
    /// less the median of the same draws of textures already there. Level
    /// 0 only: wgpu builds no mipmap chains (the page measures those too).
    fn upload(&self, plan: &Plan, size: u32) -> Result<Upload> {
        let count = (plan.upload_bytes / (4 * size * size)).clamp(*UPLOADS.start(), *UPLOADS.end());
        let textures: Vec<_> = (0..count).map(|_| texture(&self.device, size)).collect();
        let groups: Vec<_> = textures.iter().map(|t| bind_texture(&self.device, &self.texture_layout, &self.sampler, t)).collect();
        let data = texels(size);
        let quad = self.upload_mesh(&mesh::right_triangles(UPLOAD_QUAD, TARGET));
        let record = |pass: &mut wgpu::RenderPass<'_>| {
            self.bind(pass, &quad, PixelMode::Textured);
            for g in &groups {
                pass.set_bind_group(1, g, &[]);
                pass.draw_indexed(0..6, 0, 0..1);
            }
        };
        let write = |queue: &wgpu::Queue| {
            for t in &textures {
                queue.write_texture(t.as_image_copy(), &data, copy_layout(size), extent(size));
            }
        };
        // The draws alone first, then the uploads: an upload run may leave
        // work behind that the next run pays for, so runs of one kind
        // follow each other.
        self.timed(|_| {}, record)?;
        let drawn = (0..plan.runs).map(|_| self.timed(|_| {}, record)).collect::<Result<Vec<_>>>()?;
        let baseline = median(&drawn);
        self.timed(write, record)?;
        let seconds = (0..plan.runs).map(|_| self.timed(write, record).map(|t| t - baseline)).collect::<Result<Vec<_>>>()?;
        Ok(Upload { size_px: size, mipmaps: false, textures: count, seconds })
    }

    /// Wall time from `prepare` through the submission of one render pass
    /// (clear, then `record`) until the device says it is done.
    fn timed(&self, prepare: impl FnOnce(&wgpu::Queue), record: impl FnOnce(&mut wgpu::RenderPass<'_>)) -> Result<f64> {
        let t0 = Instant::now();
        prepare(&self.queue);
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = self.pass(&mut encoder);
            record(&mut pass);
        }
        self.queue.submit([encoder.finish()]);
        self.device.poll(wgpu::PollType::wait_indefinitely()).context("waiting for the GPU")?;
        Ok(t0.elapsed().as_secs_f64())
    }

    fn pass<'e>(&self, encoder: &'e mut wgpu::CommandEncoder) -> wgpu::RenderPass<'e> {
        encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: None,
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &self.view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        })
    }

    fn bind(&self, pass: &mut wgpu::RenderPass<'_>, mesh: &GpuMesh, mode: PixelMode) {
        let pipeline = &self.pipelines.iter().find(|(m, _)| *m == mode).expect("a pipeline per mode").1;
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &self.globals, &[]);
        pass.set_bind_group(1, &self.pattern, &[]);
        pass.set_vertex_buffer(0, mesh.vertices.slice(..));
        pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
    }

    fn record(&self, pass: &mut wgpu::RenderPass<'_>, mesh: &GpuMesh, mode: PixelMode, instances: u32) {
        self.bind(pass, mesh, mode);
        pass.draw_indexed(0..mesh.index_count, 0, 0..instances);
    }

    fn upload_mesh(&self, m: &Mesh) -> GpuMesh {
        let buffer =
            |contents: &[u8], usage| self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: None, contents, usage });
        GpuMesh {
            vertices: buffer(bytemuck::cast_slice(&m.vertices), wgpu::BufferUsages::VERTEX),
            indices: buffer(bytemuck::cast_slice(&m.indices), wgpu::BufferUsages::INDEX),
            index_count: m.indices.len() as u32,
            triangles: m.triangles(),
        }
    }

    /// Draws one instance of the `side` mesh in plain colour (0.4, 0.2, 0.2,
    /// 0.6: exact in 8 bits) and counts the
    /// target pixels it covered, read back through a mapped buffer.
    #[cfg(test)]
    fn covered_pixels(&self, side: u32) -> Result<usize> {
        let mesh = self.upload_mesh(&mesh::right_triangles(side, TARGET));
        let row = 4 * TARGET;
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: None,
            size: (row * TARGET) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = self.pass(&mut encoder);
            self.record(&mut pass, &mesh, PixelMode::Plain, 1);
        }
        encoder.copy_texture_to_buffer(
            self.target.as_image_copy(),
            wgpu::TexelCopyBufferInfo { buffer: &readback, layout: copy_layout(TARGET) },
            extent(TARGET),
        );
        self.queue.submit([encoder.finish()]);
        readback.slice(..).map_async(wgpu::MapMode::Read, |r| r.expect("mapping the readback"));
        self.device.poll(wgpu::PollType::wait_indefinitely())?;
        let texels = readback.get_mapped_range(..)?;
        Ok(texels.chunks(4).filter(|p| p == &[102, 51, 51, 153]).count())
    }
}

fn pipeline(device: &wgpu::Device, layout: &wgpu::PipelineLayout, shader: &wgpu::ShaderModule, mode: PixelMode) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(mode.name()),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
            entry_point: Some("vs"),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: 8,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &wgpu::vertex_attr_array![0 => Float32x2],
            })],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some(if mode.textured() { "fs_textured" } else { "fs_plain" }),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: FORMAT,
                // The compositor's premultiplied (ONE, ONE_MINUS_SRC_ALPHA).
                blend: mode.blended().then_some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

fn texture(device: &wgpu::Device, size: u32) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: None,
        size: extent(size),
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: FORMAT,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    })
}

fn bind_texture(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    sampler: &wgpu::Sampler,
    texture: &wgpu::Texture,
) -> wgpu::BindGroup {
    let view = texture.create_view(&Default::default());
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout,
        entries: &[
            wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&view) },
            wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::Sampler(sampler) },
        ],
    })
}

/// A premultiplied RGBA pattern with alpha from 1/4 to 1, different in
/// every texel of a row so nothing compresses it away.
fn texels(size: u32) -> Vec<u8> {
    (0..size * size)
        .flat_map(|k| {
            let (x, y) = (k % size, k / size);
            let a = 64 + (x * 191 / size.max(2)) as u8;
            let premul = |c: u32| ((c % 256) * a as u32 / 255) as u8;
            [premul(x * 7), premul(y * 5), premul(x ^ y), a]
        })
        .collect()
}

fn extent(size: u32) -> wgpu::Extent3d {
    wgpu::Extent3d { width: size, height: size, depth_or_array_layers: 1 }
}

fn copy_layout(size: u32) -> wgpu::TexelCopyBufferLayout {
    wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * size), rows_per_image: None }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The triangles land on the target and tile it exactly: the bench
    /// times the pixels it claims to draw.
    #[test]
    fn right_triangles_cover_exactly_their_area() {
        let bench = Bench::new().expect("a Vulkan adapter (lavapipe: mesa-vulkan-drivers, libvulkan1)");
        for side in [1, 3, 16, 256] {
            let m = mesh::right_triangles(side, TARGET);
            let area = m.triangles() as usize * (side * side) as usize / 2;
            assert_eq!(bench.covered_pixels(side).unwrap(), area, "side {side}");
        }
    }
}
