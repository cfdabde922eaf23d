//! The headless wgpu device the GPU benchmarks draw with: Vulkan, no window
//! and no surface. On a machine without a GPU that is Mesa's lavapipe
//! (`mesa-vulkan-drivers`, `libvulkan1`).

use anyhow::Context;

/// The high-performance Vulkan adapter, with a device of default limits.
pub fn headless() -> anyhow::Result<(wgpu::Adapter, wgpu::Device, wgpu::Queue)> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        ..Default::default()
    }))
    .context("no Vulkan adapter (install mesa-vulkan-drivers and libvulkan1 for lavapipe)")?;
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default()))
        .with_context(|| format!("opening a device on {}", adapter.get_info().name))?;
    Ok((adapter, device, queue))
}
