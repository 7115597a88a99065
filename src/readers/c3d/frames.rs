//! The data section: one record per 3-D frame, points (int16 scaled by |POINT:SCALE|,
//! or float32; the 4th word holds residual and camera mask) then analog samples
//! ((raw - OFFSET) x SCALE x GEN_SCALE), decoded into point tracks and channels.

use super::bytes::{Processor, Storage};

/// One point's samples over the stored frames, in source units and axes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointTrack {
    /// x, y, z per frame (source units); NaN when the sample is invalid.
    pub xyz: Vec<[f64; 3]>,
    /// Residual per frame (source units): low byte of the 4th word x |POINT:SCALE|;
    /// -1 when the 4th word is negative (invalid sample).
    pub residual: Vec<f32>,
    /// Camera mask per frame (high byte of the 4th word, bits 0-6); 0 when invalid.
    pub cameras: Vec<u8>,
}

impl PointTrack {
    /// Whether frame `i` holds a valid sample (4th word >= 0 and finite coordinates).
    pub fn valid(&self, i: usize) -> bool {
        let r_ok = self.residual.get(i).is_some_and(|&r| r >= 0.0);
        r_ok && self.xyz.get(i).is_some_and(|p| p.iter().all(|c| c.is_finite()))
    }
}

/// How one frame record is laid out and decoded (shared by [`parse`](super::parse) and
/// [`C3dStream`](super::C3dStream)).
#[derive(Debug, Clone)]
pub(super) struct FrameLayout {
    pub(super) processor: Processor,
    pub(super) storage: Storage,
    /// |POINT:SCALE|.
    pub(super) scale_abs: f64,
    /// Bytes of the point words of a frame.
    pub(super) point_bytes: usize,
    /// Bytes of a frame (points, then analog).
    pub(super) frame_size: usize,
    pub(super) n_analog: usize,
    pub(super) analog_unsigned: bool,
    pub(super) analog_offset: Vec<f64>,
    pub(super) analog_scale: Vec<f64>,
    /// ANALOG:GEN_SCALE as applied (1 when missing or not finite).
    pub(super) gen_used: f64,
}

impl FrameLayout {
    /// Decodes whole frames from `data` (a multiple of the frame size; a partial frame
    /// at the end is ignored), appending one sample per frame to each point track and
    /// the frame's analog samples to the channels.
    pub(super) fn decode_frames(&self, data: &[u8], points: &mut [PointTrack], analog: &mut [Vec<f64>]) {
        if self.frame_size == 0 {
            return;
        }
        for frame in data.chunks_exact(self.frame_size) {
            self.decode_frame(frame, points, analog);
        }
    }

    fn decode_frame(&self, frame: &[u8], points: &mut [PointTrack], analog: &mut [Vec<f64>]) {
        let (storage, processor) = (self.storage, self.processor);
        let w = storage.word_bytes();
        let Some((pdata, adata)) = frame.split_at_checked(self.point_bytes) else {
            return;
        };
        for (track, word) in points.iter_mut().zip(pdata.chunks_exact(4 * w)) {
            decode_point(track, word, storage, processor, self.scale_abs);
        }
        for (k, word) in adata.chunks_exact(w).enumerate() {
            let ch = k % self.n_analog.max(1);
            let raw = match storage {
                Storage::Float => f64::from(processor.f32([word[0], word[1], word[2], word[3]])),
                Storage::Int if self.analog_unsigned => f64::from(processor.u16([word[0], word[1]])),
                Storage::Int => f64::from(processor.i16([word[0], word[1]])),
            };
            if let (Some(v), Some(o), Some(s)) =
                (analog.get_mut(ch), self.analog_offset.get(ch), self.analog_scale.get(ch))
            {
                v.push((raw - o) * s * self.gen_used);
            }
        }
    }
}

/// Decodes one point sample (4 words) and appends it to `track`.
fn decode_point(track: &mut PointTrack, word: &[u8], storage: Storage, processor: Processor, scale_abs: f64) {
    let (xyz, fourth): ([f64; 3], Option<i32>) = match storage {
        Storage::Int => {
            let v = |k: usize| processor.i16([word[2 * k], word[2 * k + 1]]);
            (
                [f64::from(v(0)) * scale_abs, f64::from(v(1)) * scale_abs, f64::from(v(2)) * scale_abs],
                Some(i32::from(v(3))),
            )
        }
        Storage::Float => {
            let v = |k: usize| processor.f32([word[4 * k], word[4 * k + 1], word[4 * k + 2], word[4 * k + 3]]);
            let f4 = v(3);
            // The 4th word is a float holding the 16-bit residual/camera word.
            let fourth = if f4.is_nan() { None } else { Some(f4.trunc().clamp(-65536.0, 65536.0) as i32) };
            ([f64::from(v(0)), f64::from(v(1)), f64::from(v(2))], fourth)
        }
    };
    match fourth {
        Some(w4) if w4 >= 0 => {
            let finite = xyz.iter().all(|c| c.is_finite());
            track.xyz.push(if finite { xyz } else { [f64::NAN; 3] });
            track.residual.push((f64::from(w4 & 0xff) * scale_abs) as f32);
            track.cameras.push(((w4 >> 8) & 0x7f) as u8);
        }
        _ => {
            track.xyz.push([f64::NAN; 3]);
            track.residual.push(-1.0);
            track.cameras.push(0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::c3d::parse;
    use crate::readers::c3d::tests::Builder;

    #[test]
    fn float_storage_residual_word_and_nan_coordinates() {
        let p = Processor::Intel;
        let mut b = Builder::new(p);
        b.group(1, "POINT");
        b.int(1, "USED", &[3], &[]);
        b.float(1, "SCALE", &[-0.25], &[]);
        b.float(1, "RATE", &[100.0], &[]);
        let mut data = Vec::new();
        // valid, 4th word 0x0208 as a float (cameras 2, residual 8 x 0.25 = 2)
        for v in [1.5f32, -2.0, 3.25, 520.0] {
            data.extend(v.to_le_bytes());
        }
        // NaN coordinates with residual >= 0: invalid
        for v in [f32::NAN, 0.0, 0.0, 4.0] {
            data.extend(v.to_le_bytes());
        }
        // 4th word negative: invalid
        for v in [1.0f32, 1.0, 1.0, -1.0] {
            data.extend(v.to_le_bytes());
        }
        data.resize(512, 0);
        let c = parse(&b.file(3, 0, 1, 1, -0.25, 0, 100.0, &data), "f.c3d").unwrap();
        assert_eq!(c.storage, Storage::Float);
        assert_eq!(c.points[0].xyz[0], [1.5, -2.0, 3.25]);
        assert_eq!(c.points[0].residual[0], 2.0);
        assert_eq!(c.points[0].cameras[0], 2);
        assert!(!c.points[1].valid(0) && c.points[1].residual[0] == 1.0);
        assert!(!c.points[2].valid(0) && c.points[2].residual[0] == -1.0);
    }
}
