//! Cache-line aligned `f64` storage, shared by [`super::Mat`] and the matrix kernel.

/// A cache line of values, 64-byte aligned.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(64))]
struct Line([f64; 8]);

/// `f64` storage that starts on a cache line: the rows of a matrix with a multiple of 8
/// columns each start on one, so the kernel's 8-wide vector loads never straddle two lines
/// (unaligned, every such load touches two, at a third of the kernel's speed).
#[derive(Default)]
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
        let zeroed = self.grow(len);
        // Lines just added are zero already.
        let end = if value.to_bits() == 0 {
            len.min(zeroed)
        } else {
            len
        };
        if end > old {
            self[old..end].fill(value);
        }
    }

    pub(super) fn extend_from_slice(&mut self, values: &[f64]) {
        let old = self.len;
        self.grow(old + values.len());
        self[old..].copy_from_slice(values);
    }

    /// Set the length to `len`, adding zeroed lines if needed; returns where the added ones
    /// start. The lines are never shortened: a buffer emptied and refilled every update (the
    /// rollout's tape, the backward pass's scratch) then costs no zeroing when refilled.
    fn grow(&mut self, len: usize) -> usize {
        let had = 8 * self.lines.len();
        if len > had {
            self.lines.resize(len.div_ceil(8), Line::default());
        }
        self.len = len;
        had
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

/// Only the lines in use: a buffer that once held a whole update does not copy it along.
impl Clone for Storage {
    fn clone(&self) -> Storage {
        Storage {
            lines: self.lines[..self.len.div_ceil(8)].to_vec(),
            len: self.len,
        }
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

#[cfg(test)]
mod tests {
    use super::Storage;

    /// Values past the old length read as the requested value however the buffer was used
    /// before: grown fresh, shrunk and regrown within its lines, or past them.
    #[test]
    fn regrown_values_are_the_requested_ones() {
        let mut s = Storage::zeros(0);
        s.extend_from_slice(&[1.0, 2.0, 3.0, f64::NAN, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]);
        assert_eq!(s.len(), 10);
        s.resize(3, 0.0);
        s.resize(13, 0.0);
        assert_eq!(&s[..3], &[1.0, 2.0, 3.0]);
        assert!(s[3..].iter().all(|v| v.to_bits() == 0), "{:?}", &s[..]);
        s.resize(2, 0.0);
        s.resize(40, -0.0);
        assert!(s[2..].iter().all(|v| v.to_bits() == (-0.0f64).to_bits()));
        s.resize(1, 0.0);
        s.resize(12, 4.5);
        assert!(s[1..].iter().all(|&v| v == 4.5));
        s.resize(0, 0.0);
        s.extend_from_slice(&[7.0; 9]);
        assert_eq!(&s[..], &[7.0; 9]);
        let c = s.clone();
        assert_eq!(
            (&c[..], c.lines.len()),
            (&s[..], 2),
            "a clone holds the lines in use"
        );
        assert_eq!(s.as_ptr() as usize % 64, 0, "aligned");
    }
}
