//! One source for what the GPU twins' WGSL shares with Rust
//! (ARCHITECTURE §9).
//!
//! - **Constants.** A value a shader shares with its CPU twin (a table's
//!   size, a bound, the base cell grid, the workgroup width) is a Rust
//!   constant, written into a [`Prelude`] of WGSL `const` declarations that
//!   goes before the stage's shader: the `.wgsl` files declare none of
//!   them, so a changed Rust constant changes the shader with it (and a
//!   shader that declared one again would fail to compile: naga refuses a
//!   redefinition).
//! - **Struct layouts.** The buffers a shader reads are `bytemuck` structs
//!   with a WGSL twin of the same name; each twin's tests call
//!   `check_layout` (test-only), which reads the shader with naga and compares the
//!   struct's size (naga's layouter) and every member's offset with Rust's
//!   `size_of` and `offset_of!`.
//! - **Dispatch.** Every shader runs `@workgroup_size(WORKGROUP_SIZE)` over
//!   a 2-D grid of groups; [`workgroups`] sizes it and the shaders flatten
//!   it as `gid.x + gid.y * groups.x * WORKGROUP_SIZE`.

/// Invocations per workgroup of every avis shader (the prelude's
/// `WORKGROUP_SIZE`).
pub const WORKGROUP_SIZE: u32 = 64;

/// Most workgroups along one dimension of a dispatch (WebGPU's and
/// Vulkan's guaranteed minimum).
pub const MAX_GROUPS_PER_DIMENSION: usize = 65535;

/// Workgroup counts for `n` invocations: x ≤ 65535, y as needed (at least
/// one group, so an empty dispatch is still a valid one).
pub fn workgroups(n: usize) -> [u32; 3] {
    let groups = n.div_ceil(WORKGROUP_SIZE as usize).max(1);
    let x = groups.min(MAX_GROUPS_PER_DIMENSION);
    [x as u32, groups.div_ceil(x) as u32, 1]
}

/// WGSL `const` declarations made from Rust constants, put before a
/// shader's own source. Every prelude declares the math constants `TAU`,
/// `PI`, `HALF_PI` (from `std::f32::consts`) and `WORKGROUP_SIZE`.
#[derive(Clone, Debug)]
pub struct Prelude {
    text: String,
}

impl Default for Prelude {
    fn default() -> Self {
        Self::new()
    }
}

impl Prelude {
    /// The declarations every shader gets.
    pub fn new() -> Self {
        let p = Prelude {
            text: "// Generated from Rust constants (stages/src/wgsl.rs): do not declare these in the shader.\n"
                .to_string(),
        };
        p.f32("TAU", std::f32::consts::TAU)
            .f32("PI", std::f32::consts::PI)
            .f32("HALF_PI", std::f32::consts::FRAC_PI_2)
            .u32("WORKGROUP_SIZE", WORKGROUP_SIZE)
    }

    /// Declares `const NAME: u32 = value;`.
    pub fn u32(mut self, name: &str, value: u32) -> Self {
        self.text += &format!("const {name}: u32 = {value}u;\n");
        self
    }

    /// Declares `const NAME: f32 = value;`, written as Rust's shortest
    /// decimal that reads back as the same f32: WGSL reads it as an
    /// abstract float (f64) and rounds it to f32, a double rounding that
    /// is exact because f64 carries more than 2 × 24 + 2 bits (a test reads
    /// the values back through naga, bit for bit).
    ///
    /// # Panics
    /// On a value that is not finite (WGSL has no literal for it): a
    /// programming error of the stage that declares it.
    pub fn f32(mut self, name: &str, value: f32) -> Self {
        assert!(value.is_finite(), "WGSL constant {name} = {value} is not finite");
        self.text += &format!("const {name}: f32 = {value:?};\n");
        self
    }

    /// The prelude's declarations, then `body`.
    pub fn source(self, body: &str) -> String {
        self.text + "\n" + body
    }
}

/// The (size, [(member, offset)]) of a Rust struct, for [`check_layout`]:
/// `rust_layout!(Config { a, b })`.
#[cfg(test)]
macro_rules! rust_layout {
    ($ty:ty { $($f:ident),* $(,)? }) => {
        (std::mem::size_of::<$ty>(), vec![$((stringify!($f), std::mem::offset_of!($ty, $f))),*])
    };
}
#[cfg(test)]
pub(crate) use rust_layout;

/// Checks a WGSL struct against its Rust twin: the struct named `name`
/// in `source` must exist, have `size` bytes by naga's layouter, and have
/// exactly the members `fields` (name, Rust offset) at those offsets;
/// members whose names start with `_` are padding, checked through the
/// size alone. For the twins' tests (naga is a dev-dependency).
///
/// # Panics
/// Where the shader does not parse or the layouts differ, naming the
/// struct and the member.
#[cfg(test)]
pub(crate) fn check_layout(source: &str, name: &str, (size, fields): (usize, Vec<(&str, usize)>)) {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("the shader does not parse: {}", e.emit_to_string(source)));
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).expect("naga lays the module out");
    let (handle, ty) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no struct `{name}` in the shader: its Rust twin is named the same"));
    let naga::TypeInner::Struct { members, .. } = &ty.inner else { panic!("`{name}` is not a struct") };
    assert_eq!(layouter[handle].size as usize, size, "`{name}`: WGSL size against Rust's size_of");
    let wgsl: Vec<(&str, usize)> = members
        .iter()
        .filter_map(|m| m.name.as_deref().map(|n| (n, m.offset as usize)))
        .filter(|(n, _)| !n.starts_with('_'))
        .collect();
    let rust: Vec<(&str, usize)> = fields.into_iter().filter(|(n, _)| !n.starts_with('_')).collect();
    assert_eq!(wgsl, rust, "`{name}`: members (name, offset) in WGSL against Rust");
}

/// The value of the WGSL constant `name` in `source` as f64 (for tests
/// that read a prelude back).
#[cfg(test)]
pub(crate) fn constant(source: &str, name: &str) -> f64 {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("the shader does not parse: {}", e.emit_to_string(source)));
    let (_, c) = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("no constant `{name}`"));
    match module.global_expressions[c.init] {
        naga::Expression::Literal(naga::Literal::F32(v)) => v as f64,
        naga::Expression::Literal(naga::Literal::U32(v)) => v as f64,
        ref e => panic!("`{name}` is {e:?}, not an f32 or u32 literal"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values that are hard to write in decimal read back bit for bit:
    /// the prelude's f32 formatting and WGSL's double rounding lose nothing.
    #[test]
    fn prelude_values_read_back_exactly() {
        let hard = [
            0.1f32,
            1.0 / 3.0,
            f32::MIN_POSITIVE,
            f32::MAX,
            -9.210_340_4,
            1e-4,
            1e5,
            16_777_217.0,
            std::f32::consts::TAU,
            f32::from_bits(0x3f80_0001),
        ];
        let mut p = Prelude::new().u32("BIG", u32::MAX);
        for (i, v) in hard.iter().enumerate() {
            p = p.f32(&format!("V{i}"), *v);
        }
        let src = p.source("");
        for (i, v) in hard.iter().enumerate() {
            assert_eq!((constant(&src, &format!("V{i}")) as f32).to_bits(), v.to_bits(), "V{i} = {v:?}");
        }
        assert_eq!(constant(&src, "BIG"), u32::MAX as f64);
        assert_eq!(constant(&src, "WORKGROUP_SIZE"), WORKGROUP_SIZE as f64);
    }

    /// A shader that declares a prelude constant again does not compile:
    /// a stale copy cannot hide behind the generated one.
    #[test]
    fn a_redeclared_constant_is_refused() {
        let src = Prelude::new().u32("N", 3).source("const N: u32 = 4u;\n");
        assert!(naga::front::wgsl::parse_str(&src).is_err());
    }

    /// The dispatch covers n invocations within the per-dimension limit.
    #[test]
    fn workgroups_cover_every_invocation() {
        for n in [0usize, 1, 63, 64, 65, 65535 * 64, 65535 * 64 + 1, 1 << 26] {
            let [x, y, z] = workgroups(n);
            assert!(x as usize <= MAX_GROUPS_PER_DIMENSION && z == 1);
            let (groups, need) = (x as usize * y as usize, n.div_ceil(WORKGROUP_SIZE as usize).max(1));
            assert!(groups >= need && groups < need + x as usize, "{n}: {x} × {y} groups for {need}");
        }
    }

    /// The layout check sees a member moved, a size changed and a name
    /// that differs.
    #[test]
    fn check_layout_notices_what_differs() {
        let src = "struct S { a: u32, b: vec4<f32>, _pad: u32 }\n@group(0) @binding(0) var<uniform> s: S;\n";
        check_layout(src, "S", (48, vec![("a", 0), ("b", 16)]));
        for (size, fields) in
            [(48, vec![("a", 0), ("b", 4)]), (44, vec![("a", 0), ("b", 16)]), (48, vec![("a", 0), ("c", 16)])]
        {
            let r = std::panic::catch_unwind(|| check_layout(src, "S", (size, fields.clone())));
            assert!(r.is_err(), "{size} {fields:?} should not pass");
        }
    }
}
