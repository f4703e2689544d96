//! The binary side of a glTF file: one buffer that accessors and buffer
//! views are appended to (every view starts on a 4-byte boundary, as the spec
//! requires for float and multi-byte data), and the GLB container framing.

use gltf_json as json;
use json::accessor::{ComponentType, GenericComponentType, Type};
use json::buffer::Target;
use json::validation::{Checked, USize64};
use json::Index;

/// Accumulates the bytes of the single buffer and pushes matching buffer
/// views and accessors into `root`.
#[derive(Default)]
pub(crate) struct BinBuilder {
    pub data: Vec<u8>,
}

/// What an accessor holds: its element type and whether min/max are written.
pub(crate) struct Layout {
    pub component: ComponentType,
    pub type_: Type,
    pub target: Option<Target>,
    pub min_max: bool,
}

fn pad4(data: &mut Vec<u8>, fill: u8) {
    while data.len() % 4 != 0 {
        data.push(fill);
    }
}

impl BinBuilder {
    /// Append `bytes` as a new tightly packed buffer view.
    pub fn view(
        &mut self,
        root: &mut json::Root,
        bytes: &[u8],
        target: Option<Target>,
    ) -> Index<json::buffer::View> {
        pad4(&mut self.data, 0);
        let offset = self.data.len();
        self.data.extend_from_slice(bytes);
        root.push(json::buffer::View {
            buffer: Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Checked::Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    /// Float accessor of `count` elements of `width` components each; with
    /// `min_max` the per-component bounds (of the stored f32 values) are set.
    pub fn floats(
        &mut self,
        root: &mut json::Root,
        values: &[f32],
        width: usize,
        layout: Layout,
    ) -> Index<json::Accessor> {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let (min, max) = if layout.min_max {
            let mut lo = vec![f32::INFINITY; width];
            let mut hi = vec![f32::NEG_INFINITY; width];
            for chunk in values.chunks(width) {
                for (c, &v) in chunk.iter().enumerate() {
                    lo[c] = lo[c].min(v);
                    hi[c] = hi[c].max(v);
                }
            }
            (Some(serde_json::json!(lo)), Some(serde_json::json!(hi)))
        } else {
            (None, None)
        };
        self.accessor(root, &bytes, values.len() / width, layout, min, max)
    }

    /// Unsigned integer accessor (indices or joint indices) stored with the
    /// component type of `layout` (U8, U16 or U32).
    pub fn uints(
        &mut self,
        root: &mut json::Root,
        values: &[u32],
        width: usize,
        layout: Layout,
    ) -> Index<json::Accessor> {
        let bytes: Vec<u8> = match layout.component {
            ComponentType::U8 => values.iter().map(|&v| v as u8).collect(),
            ComponentType::U16 => values
                .iter()
                .flat_map(|&v| (v as u16).to_le_bytes())
                .collect(),
            _ => values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        };
        let (min, max) = if layout.min_max {
            let lo = values.iter().copied().min().unwrap_or(0);
            let hi = values.iter().copied().max().unwrap_or(0);
            (Some(serde_json::json!([lo])), Some(serde_json::json!([hi])))
        } else {
            (None, None)
        };
        self.accessor(root, &bytes, values.len() / width, layout, min, max)
    }

    fn accessor(
        &mut self,
        root: &mut json::Root,
        bytes: &[u8],
        count: usize,
        layout: Layout,
        min: Option<serde_json::Value>,
        max: Option<serde_json::Value>,
    ) -> Index<json::Accessor> {
        let view = self.view(root, bytes, layout.target);
        root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Checked::Valid(GenericComponentType(layout.component)),
            extensions: None,
            extras: Default::default(),
            type_: Checked::Valid(layout.type_),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }
}

/// Frame a JSON document and its binary buffer as a GLB file (glTF 2.0
/// spec §4.4): 12-byte header, JSON chunk padded with spaces, BIN chunk
/// padded with zeros, every chunk 4-byte aligned.
pub(crate) fn glb(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let mut j = json.to_vec();
    pad4(&mut j, b' ');
    let mut b = bin.to_vec();
    pad4(&mut b, 0);
    let has_bin = !b.is_empty();
    let total = 12 + 8 + j.len() + if has_bin { 8 + b.len() } else { 0 };
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    if has_bin {
        out.extend_from_slice(&(b.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&b);
    }
    out
}
