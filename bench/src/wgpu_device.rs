//! The headless wgpu device the bench draws with: Vulkan (Mesa's lavapipe
//! on a machine without a GPU, the GPU's own driver elsewhere), no window.

use anyhow::{Context, Result};

/// The first Vulkan adapter, a device and its queue.
pub fn headless() -> Result<(wgpu::Adapter, wgpu::Device, wgpu::Queue)> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    }))
    .context("no Vulkan adapter: install mesa-vulkan-drivers and libvulkan1 (scripts/setup.sh), or a GPU driver")?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("trompe-bench"),
        required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .with_context(|| format!("opening a device on {}", adapter.get_info().name))?;
    Ok((adapter, device, queue))
}
