//! The headless wgpu device: any Vulkan GPU, or Mesa's lavapipe on a machine
//! without one. Futures from wgpu are driven by a small blocking executor.

use std::future::Future;
use std::sync::Arc;
use std::task::{Context, Poll, Wake, Waker};

/// What stops the renderer: no device, a size it cannot make, a failed
/// readback.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no GPU adapter: wgpu found no Vulkan device ({0}). On a machine without a GPU \
         install Mesa's lavapipe, a Vulkan device on the CPU: \
         `sudo apt-get install -y mesa-vulkan-drivers` (Debian, Ubuntu)"
    )]
    NoAdapter(String),
    #[error("the GPU device could not be opened: {0}")]
    Device(String),
    #[error("frame size {width}x{height}: {reason}")]
    Size {
        width: u32,
        height: u32,
        reason: String,
    },
    #[error("face size {size}: {reason}")]
    FaceSize { size: u32, reason: String },
    #[error("reading the frame back from the GPU failed: {0}")]
    Readback(String),
    #[error("the scene has {bodies} bodies to draw; this renderer was made for {capacity}")]
    Capacity { bodies: usize, capacity: usize },
    #[error("{count} markers in one frame: {reason}")]
    Markers { count: usize, reason: String },
}

struct Unpark(std::thread::Thread);

impl Wake for Unpark {
    fn wake(self: Arc<Self>) {
        self.0.unpark();
    }
}

/// Runs a future to completion on this thread.
pub(crate) fn block_on<F: Future>(future: F) -> F::Output {
    let mut future = std::pin::pin!(future);
    let waker = Waker::from(Arc::new(Unpark(std::thread::current())));
    let mut cx = Context::from_waker(&waker);
    loop {
        match future.as_mut().poll(&mut cx) {
            Poll::Ready(v) => return v,
            Poll::Pending => std::thread::park(),
        }
    }
}

/// An open device and its queue.
pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
}

impl Gpu {
    /// Opens the best Vulkan adapter there is: a GPU if any, else a CPU
    /// device such as lavapipe.
    pub fn new() -> Result<Gpu, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN;
        desc.flags = wgpu::InstanceFlags::empty().with_env();
        let instance = wgpu::Instance::new(desc);
        let adapter = block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let limits = adapter.limits();
        let (device, queue) = block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("tidemark"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        Ok(Gpu {
            device,
            queue,
            adapter: adapter.get_info(),
            limits,
        })
    }

    /// The adapter in words: its name and kind (`Cpu` for lavapipe).
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.adapter.name, self.adapter.device_type, self.adapter.backend
        )
    }
}
