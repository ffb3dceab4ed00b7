//! Cache-line aligned `f64` storage, shared by [`super::Mat`] and the matrix kernel.

/// A cache line of values, 64-byte aligned.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
struct Line([f64; 8]);

/// `f64` storage that starts on a cache line: the rows of a matrix with a multiple of 8
/// columns each start on one, so the kernel's 8-wide vector loads never straddle two lines
/// (unaligned, every such load touches two, at a third of the kernel's speed).
#[derive(Clone, Default)]
pub(super) struct Storage {
    lines: Vec<Line>,
    len: usize,
}

impl Storage {
    pub(super) fn zeros(len: usize) -> Storage {
        Storage {
            lines: vec![Line::default(); len.div_ceil(8)],
            len,
        }
    }

    /// `len` values, new ones `value`.
    pub(super) fn resize(&mut self, len: usize, value: f64) {
        let old = self.len;
        self.lines.resize(len.div_ceil(8), Line::default());
        self.len = len;
        if len > old {
            self[old..].fill(value);
        }
    }

    pub(super) fn extend_from_slice(&mut self, values: &[f64]) {
        let old = self.len;
        self.resize(old + values.len(), 0.0);
        self[old..].copy_from_slice(values);
    }
}

impl std::ops::Deref for Storage {
    type Target = [f64];

    fn deref(&self) -> &[f64] {
        // SAFETY: `lines` holds at least `len` contiguous f64 (a Line is 8 of them, no padding).
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr().cast(), self.len) }
    }
}

impl std::ops::DerefMut for Storage {
    fn deref_mut(&mut self) -> &mut [f64] {
        // SAFETY: as for `deref`, borrowed exclusively.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr().cast(), self.len) }
    }
}

impl PartialEq for Storage {
    fn eq(&self, other: &Storage) -> bool {
        **self == **other
    }
}

impl std::fmt::Debug for Storage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        (**self).fmt(f)
    }
}
