//! Instance masks: COCO uncompressed RLE on the wire, a row-major bitmap in memory.
//!
//! COCO runs are column-major (pycocotools' Fortran order) but everything downstream walks
//! images row by row, so masks are transposed once while decoding. A bitmap keeps `contains`
//! O(1) and a 640x480 mask at under 40 KB.

use super::error::{FieldPath, PerceptionError};
use super::frame::RawMask;

/// A binary mask over the whole image, rows padded to whole 64-bit words.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    width: u32,
    height: u32,
    words_per_row: usize,
    words: Vec<u64>,
    pixel_count: usize,
    /// `[x0, y0, x1, y1]` with exclusive ends; `None` while the mask is empty.
    bounds: Option<[u32; 4]>,
}

impl Mask {
    /// An empty mask; `None` when its bitmap would not fit in memory addresses.
    pub fn new(width: u32, height: u32) -> Option<Self> {
        let words_per_row = (width as usize).div_ceil(64);
        let len = words_per_row.checked_mul(height as usize)?;
        Some(Self {
            width,
            height,
            words_per_row,
            words: vec![0; len],
            pixel_count: 0,
            bounds: None,
        })
    }

    /// Builds a mask from row-major booleans, for simulators and tests; `None` if the slice is
    /// not `width * height` long.
    pub fn from_rowmajor(bits: &[bool], width: u32, height: u32) -> Option<Self> {
        let expected = (width as usize).checked_mul(height as usize)?;
        if bits.len() != expected {
            return None;
        }
        let mut mask = Self::new(width, height)?;
        for (v, row) in (0..height).zip(bits.chunks(width.max(1) as usize)) {
            for (u, _) in (0..width).zip(row).filter(|(_, set)| **set) {
                mask.set(u, v);
            }
        }
        Some(mask)
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Number of set pixels.
    pub fn pixel_count(&self) -> usize {
        self.pixel_count
    }

    pub fn is_empty(&self) -> bool {
        self.pixel_count == 0
    }

    /// Tight pixel bounds `[x0, y0, x1, y1]`, ends exclusive, so they read as box edges.
    pub fn bounds(&self) -> Option<[u32; 4]> {
        self.bounds
    }

    /// Whether pixel (u, v) is set; false outside the image.
    #[inline]
    pub fn contains(&self, u: u32, v: u32) -> bool {
        if u >= self.width || v >= self.height {
            return false;
        }
        self.word_index(u, v)
            .and_then(|i| self.words.get(i))
            .is_some_and(|w| w >> (u % 64) & 1 == 1)
    }

    /// Set pixels as `(u, v)` in row-major order.
    pub fn iter(&self) -> MaskPixels<'_> {
        MaskPixels::new(&self.words, 0, self.words_per_row)
    }

    /// Set pixels of row `v`, left to right; empty outside the image.
    pub fn iter_row(&self, v: u32) -> MaskPixels<'_> {
        let start = (v as usize).saturating_mul(self.words_per_row);
        let end = start.saturating_add(self.words_per_row);
        let words = self.words.get(start..end).unwrap_or(&[]);
        MaskPixels::new(words, start, self.words_per_row)
    }

    /// Row-major booleans, the inverse of [`Mask::from_rowmajor`].
    pub fn to_rowmajor(&self) -> Vec<bool> {
        let mut out = vec![false; (self.width as usize).saturating_mul(self.height as usize)];
        for (u, v) in self.iter() {
            let i = v as usize * self.width as usize + u as usize;
            if let Some(slot) = out.get_mut(i) {
                *slot = true;
            }
        }
        out
    }

    /// The COCO RLE a pycocotools client would send for this mask.
    pub fn to_rle(&self) -> RawMask {
        let rle = sgnav_codec::encode_rle_with(self.height, self.width, |u, v| self.contains(u, v));
        RawMask {
            size: rle.size,
            counts: rle.counts,
        }
    }

    #[inline]
    fn word_index(&self, u: u32, v: u32) -> Option<usize> {
        (v as usize)
            .checked_mul(self.words_per_row)?
            .checked_add(u as usize / 64)
    }

    fn set(&mut self, u: u32, v: u32) {
        let Some(word) = self.word_index(u, v).and_then(|i| self.words.get_mut(i)) else {
            return;
        };
        let bit = 1u64 << (u % 64);
        if *word & bit == 0 {
            *word |= bit;
            self.pixel_count += 1;
        }
        self.include(u, v, u, v);
    }

    /// Grows the bounds to cover the inclusive pixel rectangle.
    fn include(&mut self, u0: u32, v0: u32, u1: u32, v1: u32) {
        let (x1, y1) = (u1.saturating_add(1), v1.saturating_add(1));
        self.bounds = Some(match self.bounds {
            None => [u0, v0, x1, y1],
            Some([a, b, c, d]) => [a.min(u0), b.min(v0), c.max(x1), d.max(y1)],
        });
    }

    /// Sets a vertical run of pixels in column `u`, rows `v0..v1`.
    fn set_column_run(&mut self, u: u32, v0: u32, v1: u32) {
        if v0 >= v1 {
            return;
        }
        let bit = 1u64 << (u % 64);
        let column = u as usize / 64;
        for v in v0..v1 {
            let index = (v as usize)
                .checked_mul(self.words_per_row)
                .and_then(|i| i.checked_add(column));
            if let Some(word) = index.and_then(|i| self.words.get_mut(i))
                && *word & bit == 0
            {
                *word |= bit;
                self.pixel_count += 1;
            }
        }
        self.include(u, v0, u, v1 - 1);
    }
}

/// Iterator over set pixels, produced by [`Mask::iter`] and [`Mask::iter_row`].
#[derive(Debug, Clone)]
pub struct MaskPixels<'a> {
    words: &'a [u64],
    /// Index in the whole bitmap of `words[0]`, to recover (u, v).
    first_index: usize,
    words_per_row: usize,
    next: usize,
    current: u64,
    current_index: usize,
}

impl<'a> MaskPixels<'a> {
    fn new(words: &'a [u64], first_index: usize, words_per_row: usize) -> Self {
        Self {
            words,
            first_index,
            words_per_row,
            next: 0,
            current: 0,
            current_index: 0,
        }
    }
}

impl Iterator for MaskPixels<'_> {
    type Item = (u32, u32);

    #[inline]
    fn next(&mut self) -> Option<(u32, u32)> {
        while self.current == 0 {
            self.current = *self.words.get(self.next)?;
            self.current_index = self.first_index + self.next;
            self.next += 1;
        }
        let bit = self.current.trailing_zeros() as usize;
        self.current &= self.current - 1;
        let v = self.current_index.checked_div(self.words_per_row)?;
        let u = (self.current_index % self.words_per_row) * 64 + bit;
        Some((u as u32, v as u32))
    }
}

/// Decodes COCO uncompressed RLE whose `size` the caller has already matched to the camera.
///
/// The sum is checked before anything is written so a hostile count cannot make us loop over
/// pixels that do not exist. `field` is the mask's path; errors name `.counts` under it.
pub(crate) fn decode_rle(raw: &RawMask, counts_field: FieldPath) -> Result<Mask, PerceptionError> {
    let [height, width] = raw.size;
    let total = u64::from(height) * u64::from(width);
    // Only the first run may be empty in a canonical RLE, so more runs than pixels + 1 is
    // padding someone is using to waste our time.
    if raw.counts.len() as u64 > total.saturating_add(1) {
        return Err(PerceptionError::OutOfRange {
            field: counts_field,
            detail: format!(
                "{} runs is more than a {height}x{width} mask can have",
                raw.counts.len()
            ),
        });
    }
    let sum = raw
        .counts
        .iter()
        .fold(0u64, |acc, &c| acc.saturating_add(u64::from(c)));
    if sum != total {
        return Err(PerceptionError::RleSum {
            field: counts_field,
            sum,
            expected: total,
        });
    }
    let too_large = || PerceptionError::OutOfRange {
        field: counts_field,
        detail: format!("a {height}x{width} mask does not fit in memory"),
    };
    let mut mask = Mask::new(width, height).ok_or_else(too_large)?;
    let h = u64::from(height);
    let mut position = 0u64;
    for (i, &count) in raw.counts.iter().enumerate() {
        let end = position + u64::from(count);
        if i % 2 == 1 {
            let mut p = position;
            while p < end {
                // h > 0 here: a non-empty run implies a non-empty mask.
                let (Some(u), Some(v0)) = (p.checked_div(h), p.checked_rem(h)) else {
                    break;
                };
                let v1 = h.min(v0 + (end - p));
                mask.set_column_run(u as u32, v0 as u32, v1 as u32);
                p += v1 - v0;
            }
        }
        position = end;
    }
    Ok(mask)
}

/// [`sgnav_codec::encode_rle`] as the raw mask a frame carries.
pub fn encode_rle(mask_rowmajor: &[bool], height: u32, width: u32) -> RawMask {
    let rle = sgnav_codec::encode_rle(mask_rowmajor, height, width);
    RawMask {
        size: rle.size,
        counts: rle.counts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::error::InputErrorKind;

    const FIELD: FieldPath = FieldPath::Detection {
        index: 0,
        part: Some("mask.counts"),
    };

    /// 3 rows x 4 columns:
    /// ```text
    /// 0 1 1 0
    /// 0 1 1 0
    /// 0 0 1 1
    /// ```
    /// Column-major: 000 110 111 001 -> runs 3 zeros, 2 ones, 1 zero, 3 ones, 2 zeros, 1 one,
    /// which is what `pycocotools.mask.encode` reports for this array.
    fn example() -> (Vec<bool>, RawMask) {
        let rows = [[0, 1, 1, 0], [0, 1, 1, 0], [0, 0, 1, 1]];
        let bits = rows.iter().flatten().map(|&b| b == 1).collect();
        let rle = RawMask {
            size: [3, 4],
            counts: vec![3, 2, 1, 3, 2, 1],
        };
        (bits, rle)
    }

    /// What `json.dumps` of pycocotools' uncompressed RLE for the example looks like.
    #[test]
    fn decodes_pycocotools_json() {
        let json = r#"{"size": [3, 4], "counts": [3, 2, 1, 3, 2, 1]}"#;
        let value: serde_json::Value = serde_json::from_str(json).unwrap();
        let nums = |key: &str| -> Vec<u32> {
            value[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|n| n.as_u64().unwrap() as u32)
                .collect()
        };
        let size = nums("size");
        let rle = RawMask {
            size: [size[0], size[1]],
            counts: nums("counts"),
        };
        let (bits, _) = example();
        assert_eq!(decode_rle(&rle, FIELD).unwrap().to_rowmajor(), bits);
    }

    #[test]
    fn encode_matches_pycocotools_example() {
        let (bits, rle) = example();
        assert_eq!(encode_rle(&bits, 3, 4), rle);
    }

    #[test]
    fn decode_matches_pycocotools_example() {
        let (bits, rle) = example();
        let mask = decode_rle(&rle, FIELD).unwrap();
        assert_eq!(mask.to_rowmajor(), bits);
        assert_eq!(mask.pixel_count(), 6);
        assert_eq!(mask.bounds(), Some([1, 0, 4, 3]));
        assert!(mask.contains(3, 2));
        assert!(!mask.contains(0, 0));
        assert!(!mask.contains(4, 0));
        let pixels: Vec<_> = mask.iter().collect();
        assert_eq!(pixels, [(1, 0), (2, 0), (1, 1), (2, 1), (2, 2), (3, 2)]);
        assert_eq!(mask.iter_row(2).collect::<Vec<_>>(), [(2, 2), (3, 2)]);
        assert_eq!(mask.iter_row(3).count(), 0);
    }

    #[test]
    fn mask_starting_with_a_set_pixel_leads_with_an_empty_run() {
        let bits = [true, false, false, false];
        let rle = encode_rle(&bits, 2, 2);
        assert_eq!(rle.counts, [0, 1, 3]);
        assert_eq!(decode_rle(&rle, FIELD).unwrap().to_rowmajor(), bits);
    }

    #[test]
    fn round_trip_wide_mask_crossing_word_boundaries() {
        let (w, h) = (150u32, 7u32);
        let bits: Vec<bool> = (0..w * h).map(|i| (i * 7919) % 5 < 2).collect();
        let rle = encode_rle(&bits, h, w);
        assert_eq!(rle.counts.iter().map(|&c| u64::from(c)).sum::<u64>(), 1050);
        let mask = decode_rle(&rle, FIELD).unwrap();
        assert_eq!(mask.to_rowmajor(), bits);
        assert_eq!(mask.to_rle(), rle);
        assert_eq!(Mask::from_rowmajor(&bits, w, h), Some(mask));
    }

    #[test]
    fn wrong_sum_is_invalid() {
        for counts in [
            vec![3, 2, 1, 3, 2],
            vec![3, 2, 1, 3, 2, 2],
            vec![u32::MAX; 4],
        ] {
            let rle = RawMask {
                size: [3, 4],
                counts,
            };
            let e = decode_rle(&rle, FIELD).unwrap_err();
            assert!(matches!(e, PerceptionError::RleSum { .. }), "{e}");
            assert_eq!(e.kind(), InputErrorKind::Invalid);
            assert_eq!(e.field().to_string(), "detections[0].mask.counts");
        }
    }

    #[test]
    fn padding_with_empty_runs_is_invalid() {
        let rle = RawMask {
            size: [1, 2],
            counts: vec![1, 0, 0, 1],
        };
        let e = decode_rle(&rle, FIELD).unwrap_err();
        assert_eq!(e.kind(), InputErrorKind::Invalid);
        assert_eq!(e.field().to_string(), "detections[0].mask.counts");
    }

    #[test]
    fn from_rowmajor_rejects_wrong_length() {
        assert_eq!(Mask::from_rowmajor(&[true; 5], 2, 2), None);
    }
}
