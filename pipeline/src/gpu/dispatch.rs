//! Upload, dispatch, read back: the one pattern every GPU twin uses.

use super::{GpuContext, GpuError};
use crate::Digest;
use wgpu::util::DeviceExt;

/// A compute shader: WGSL source (beside the stage, via `include_str!`) and entry point.
#[derive(Clone, Copy, Debug)]
pub struct ComputeKernel {
    /// Label for errors and GPU debuggers.
    pub label: &'static str,
    /// WGSL source.
    pub source: &'static str,
    /// Entry point name.
    pub entry: &'static str,
}

/// One buffer binding of group 0, in binding order.
#[derive(Clone, Copy, Debug)]
pub enum Binding<'a> {
    /// `var<uniform>`: read-only parameters.
    Uniform(&'a [u8]),
    /// `var<storage, read>`: input data.
    Storage(&'a [u8]),
    /// `var<storage, read_write>` initialised with these bytes, read back after the dispatch.
    ReadWrite(&'a [u8]),
    /// `var<storage, read_write>` of this many bytes, zeroed, not read back
    /// (intermediate results passed between the passes of one dispatch).
    Scratch(u64),
}

impl Binding<'_> {
    fn layout_entry(&self, binding: u32) -> wgpu::BindGroupLayoutEntry {
        let ty = match self {
            Binding::Uniform(_) => wgpu::BufferBindingType::Uniform,
            Binding::Storage(_) => wgpu::BufferBindingType::Storage { read_only: true },
            Binding::ReadWrite(_) | Binding::Scratch(_) => wgpu::BufferBindingType::Storage { read_only: false },
        };
        wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        }
    }
}

impl GpuContext {
    fn pipeline(
        &self,
        kernel: &ComputeKernel,
        entry: &str,
        bindings: &[Binding<'_>],
    ) -> Result<(wgpu::ComputePipeline, wgpu::BindGroupLayout), GpuError> {
        let signature: String = bindings
            .iter()
            .map(|b| match b {
                Binding::Uniform(_) => 'u',
                Binding::Storage(_) => 'r',
                Binding::ReadWrite(_) | Binding::Scratch(_) => 'w',
            })
            .collect();
        let key = (Digest::of(kernel.source.as_bytes()), format!("{entry}/{signature}"));
        let mut cache = self.pipelines.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = cache.get(&key) {
            return Ok(p.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(kernel.label),
            source: wgpu::ShaderSource::Wgsl(kernel.source.into()),
        });
        let entries: Vec<wgpu::BindGroupLayoutEntry> =
            bindings.iter().enumerate().map(|(i, b)| b.layout_entry(i as u32)).collect();
        let group_layout = self.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(kernel.label),
            entries: &entries,
        });
        let layout = self.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(kernel.label),
            bind_group_layouts: &[Some(&group_layout)],
            immediate_size: 0,
        });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel.label),
            layout: Some(&layout),
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Dispatch { kernel: kernel.label.into(), message: err.to_string() });
        }
        cache.insert(key, (pipeline.clone(), group_layout.clone()));
        Ok((pipeline, group_layout))
    }

    /// Runs `kernel` over `workgroups` with the bindings of group 0 and
    /// returns the contents of every [`Binding::ReadWrite`] buffer, in order.
    pub fn dispatch(
        &self,
        kernel: &ComputeKernel,
        bindings: &[Binding<'_>],
        workgroups: [u32; 3],
    ) -> Result<Vec<Vec<u8>>, GpuError> {
        self.dispatch_passes(kernel, &[(kernel.entry, workgroups)], bindings)
    }

    /// Runs several entry points of one shader in order, each over its own
    /// workgroup count, on the same bindings (later passes see earlier
    /// passes' writes), and reads back every [`Binding::ReadWrite`] buffer.
    pub fn dispatch_passes(
        &self,
        kernel: &ComputeKernel,
        passes: &[(&str, [u32; 3])],
        bindings: &[Binding<'_>],
    ) -> Result<Vec<Vec<u8>>, GpuError> {
        let pipelines: Vec<(wgpu::ComputePipeline, wgpu::BindGroupLayout)> =
            passes.iter().map(|(entry, _)| self.pipeline(kernel, entry, bindings)).collect::<Result<_, _>>()?;
        let err = |message: String| GpuError::Dispatch { kernel: kernel.label.into(), message };
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let buffers: Vec<(wgpu::Buffer, bool)> = bindings
            .iter()
            .map(|b| {
                let zeros;
                let (data, usage, rw) = match *b {
                    Binding::Uniform(d) => (d, wgpu::BufferUsages::UNIFORM, false),
                    Binding::Storage(d) => (d, wgpu::BufferUsages::STORAGE, false),
                    Binding::ReadWrite(d) => (d, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC, true),
                    Binding::Scratch(n) => {
                        zeros = vec![0u8; n as usize];
                        (&zeros[..], wgpu::BufferUsages::STORAGE, false)
                    }
                };
                // wgpu rejects zero-sized bindings; pad to one 16-byte word.
                let mut padded = data.to_vec();
                padded.resize(padded.len().max(16).next_multiple_of(4), 0);
                let buf = self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(kernel.label),
                    contents: &padded,
                    usage,
                });
                (buf, rw)
            })
            .collect();
        let layout = &pipelines[0].1;
        let entries: Vec<wgpu::BindGroupEntry<'_>> = buffers
            .iter()
            .enumerate()
            .map(|(i, (buf, _))| wgpu::BindGroupEntry { binding: i as u32, resource: buf.as_entire_binding() })
            .collect();
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(kernel.label),
            layout,
            entries: &entries,
        });
        let mut encoder =
            self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some(kernel.label) });
        for ((pipeline, _), (_, wg)) in pipelines.iter().zip(passes) {
            let mut pass = encoder
                .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(kernel.label), timestamp_writes: None });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(wg[0], wg[1], wg[2]);
        }
        let mut staging = Vec::new();
        for ((buf, rw), b) in buffers.iter().zip(bindings) {
            if let (true, Binding::ReadWrite(data)) = (*rw, b) {
                let size = buf.size();
                let read = self.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(kernel.label),
                    size,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                encoder.copy_buffer_to_buffer(buf, 0, &read, 0, size);
                staging.push((read, data.len()));
            }
        }
        self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(err(e.to_string()));
        }
        let mut out = Vec::with_capacity(staging.len());
        for (read, len) in staging {
            let slice = read.slice(..);
            let (tx, rx) = std::sync::mpsc::channel();
            slice.map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
            self.device
                .poll(wgpu::PollType::Wait { submission_index: None, timeout: None })
                .map_err(|e| err(e.to_string()))?;
            rx.recv().map_err(|e| err(e.to_string()))?.map_err(|e| err(e.to_string()))?;
            out.push(slice.get_mapped_range().map_err(|e| err(e.to_string()))?[..len].to_vec());
            read.unmap();
        }
        Ok(out)
    }
}
