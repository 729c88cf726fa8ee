//! COCO uncompressed run-length encoding, exactly as pycocotools' `encode` writes it:
//! column-major runs of alternating unset and set pixels, starting with unset.

/// `size` is `[height, width]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rle {
    pub size: [u32; 2],
    pub counts: Vec<u32>,
}

/// RLE of a row-major `height` x `width` mask. Entries missing from a short slice count as
/// unset.
pub fn encode_rle(mask_rowmajor: &[bool], height: u32, width: u32) -> Rle {
    encode_rle_with(height, width, |u, v| {
        let i = v as usize * width as usize + u as usize;
        mask_rowmajor.get(i).copied().unwrap_or(false)
    })
}

/// RLE of the mask whose pixel `(u, v)` (column, row) is set when `is_set(u, v)`.
pub fn encode_rle_with(height: u32, width: u32, is_set: impl Fn(u32, u32) -> bool) -> Rle {
    let mut counts = Vec::new();
    let mut current = false;
    let mut run = 0u32;
    for u in 0..width {
        for v in 0..height {
            if is_set(u, v) != current {
                counts.push(run);
                run = 0;
                current = !current;
            }
            run = run.saturating_add(1);
        }
    }
    if width > 0 && height > 0 {
        counts.push(run);
    }
    Rle {
        size: [height, width],
        counts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_pycocotools_by_hand() {
        // 3 rows x 4 columns; set pixels at (u=1, v=0), (u=1, v=1), (u=3, v=2).
        let mut m = vec![false; 12];
        m[1] = true;
        m[4 + 1] = true;
        m[8 + 3] = true;
        // Column-major: col 0 = 000, col 1 = 110, col 2 = 000, col 3 = 001.
        assert_eq!(encode_rle(&m, 3, 4).counts, vec![3, 2, 6, 1]);
        // A set first pixel starts with an empty unset run.
        assert_eq!(encode_rle(&[true, false], 2, 1).counts, vec![0, 1, 1]);
        assert_eq!(encode_rle(&[], 0, 0).counts, Vec::<u32>::new());
    }
}
