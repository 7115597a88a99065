//! [`C3dStream`]: a C3D file read from disk (or any `Read + Seek`) block by block.
//! The header and parameter section are parsed from a prefix of the file that grows
//! until no read falls past it, with the same code as [`parse`](super::parse); frames
//! are then decoded on demand and converted as [`to_recording`](super::to_recording)
//! converts, so memory is bounded by the block size, not the file size.

use super::bytes::Src;
use super::frames::{FrameLayout, PointTrack};
use super::metadata::{C3d, parse_meta};
use super::recording::{PointConversion, convert_track, point_conversion, put_samples, recording_shell, sample_valid};
use crate::readers::ReadError;
use crate::series::{AxisMap, Recording, TimeSeries};
use std::io::{BufReader, Read, Seek, SeekFrom};

/// A seekable byte source for [`C3dStream`] (any `Read + Seek + Send`: a file, a cursor).
pub trait ReadSeek: Read + Seek + Send {}

impl<T: Read + Seek + Send + ?Sized> ReadSeek for T {}

/// Bytes of the file loaded first to parse the header and parameters; more is loaded
/// when the parameter records reach further.
const INITIAL_PREFIX: usize = 16 * 1024;
/// Largest read of frame data at once, in bytes (at least one frame is read).
const READ_CHUNK: usize = 1 << 20;

/// The stream layout of the blocks for one axis choice: the channels of the
/// [`recording_header`](C3dStream::recording_header) streams, without samples.
struct BlockTemplate {
    axes: Option<AxisMap>,
    conv: PointConversion,
    streams: Vec<TimeSeries>,
}

/// Reads a C3D file from disk block by block: the header and parameter section first,
/// then frames on demand, so memory is bounded by the block size, not the file size.
///
/// The header, parameters and the samples it gives are exactly those of
/// [`parse`](super::parse) / [`read`](super::read) (the same parsing and decoding code).
/// Opening also reads the data section once, without keeping it, to count the invalid
/// point samples that the recording's provenance reports. A file cut inside a frame ends
/// at the last complete frame.
pub struct C3dStream {
    reader: BufReader<Box<dyn ReadSeek>>,
    file: String,
    /// Everything [`parse`](super::parse) gives, with empty point tracks and analog channels.
    meta: C3d,
    layout: FrameLayout,
    /// Index (0-based, among the stored frames) of the next frame to decode.
    next_frame: usize,
    /// Invalid point samples in the whole file.
    n_invalid: usize,
    /// Raw frame bytes of the current read.
    buf: Vec<u8>,
    template: Option<BlockTemplate>,
}

impl C3dStream {
    /// Opens a C3D file: reads the header and parameter section (see
    /// [`parse`](super::parse)) and scans the data once (see [`C3dStream`]). Errors name
    /// the file and the byte, header word, parameter or frame.
    pub fn open(path: &std::path::Path) -> Result<C3dStream, ReadError> {
        let file = path.display().to_string();
        let f = std::fs::File::open(path).map_err(|e| ReadError::new(&file, "", format!("cannot open: {e}")))?;
        let len = f.metadata().map_err(|e| ReadError::new(&file, "", format!("cannot read its size: {e}")))?.len();
        C3dStream::from_reader(Box::new(f), &file, len)
    }

    /// As [`C3dStream::open`], over any seekable source holding `file_len` bytes (named
    /// `file` in errors). Reading starts at byte 0 whatever the source's position.
    pub fn from_reader(r: Box<dyn ReadSeek>, file: &str, file_len: u64) -> Result<C3dStream, ReadError> {
        let len = usize::try_from(file_len)
            .map_err(|_| ReadError::new(file, "", format!("file of {file_len} bytes is too large to address")))?;
        let mut reader = BufReader::new(r);
        seek_to(&mut reader, 0, file, "byte 1")?;
        // Parse the header and parameters from a prefix of the file, loading more while
        // a read falls past it (see Src): the result is that of the whole file.
        let mut prefix: Vec<u8> = Vec::new();
        let mut want = len.min(INITIAL_PREFIX);
        let (meta, layout) = loop {
            load_prefix(&mut reader, &mut prefix, want, file)?;
            let src = Src::prefix(&prefix, len);
            let res = parse_meta(&src, file);
            if src.short() {
                want = src.want_len();
                continue;
            }
            break res?;
        };
        drop(prefix);
        let mut s = C3dStream {
            reader,
            file: file.to_string(),
            meta,
            layout,
            next_frame: 0,
            n_invalid: 0,
            buf: Vec::new(),
            template: None,
        };
        s.n_invalid = s.count_invalid()?;
        Ok(s)
    }

    /// The metadata: everything [`parse`](super::parse) gives (header, parameters,
    /// counts, rates in Hz, analog scaling, events, warnings), with one empty track per
    /// point and one empty vector per analog channel; `frames_stored` = the frames that
    /// fit in the file.
    pub fn meta(&self) -> &C3d {
        &self.meta
    }

    /// Frames not yet returned by [`C3dStream::next_block`].
    pub fn frames_left(&self) -> usize {
        self.meta.frames_stored - self.next_frame
    }

    /// What [`to_recording`](super::to_recording) returns for the whole file (facts,
    /// provenance, events, meta, frame, channel names/kinds/units; points in m, ISB frame)
    /// with every channel's samples empty and each stream's `len` = its total sample count.
    pub fn recording_header(&self, axes: Option<AxisMap>) -> Recording {
        let conv = point_conversion(&self.meta, axes);
        recording_shell(&self.meta, &self.file, &conv, self.n_invalid, self.analog_len(self.meta.frames_stored))
    }

    /// Decodes the next `max_frames` frames (fewer at the end; 0 is read as 1) and returns
    /// them converted exactly as [`to_recording`](super::to_recording) converts: stream
    /// "markers" (m, ISB frame or `axes`, NaN for invalid samples) and, when the file has analog channels,
    /// "analog" (ANALOG:UNITS), each with `start_s` = time in s of the block's first
    /// sample and `len` = the samples in the block. The streams carry rate, frame and
    /// channel names/kinds/units; events, provenance and meta are left empty (they are
    /// in [`C3dStream::recording_header`]). Returns Ok(None) after the last stored frame.
    /// Errors (a read failing) name the file, frame and byte.
    pub fn next_block(
        &mut self,
        max_frames: usize,
        axes: Option<AxisMap>,
    ) -> Result<Option<Vec<TimeSeries>>, ReadError> {
        let left = self.frames_left();
        if left == 0 {
            return Ok(None);
        }
        let n = max_frames.max(1).min(left);
        if self.template.as_ref().is_none_or(|t| t.axes != axes) {
            let conv = point_conversion(&self.meta, axes);
            let mut streams = recording_shell(&self.meta, &self.file, &conv, 0, 0).streams;
            for s in &mut streams {
                s.events.clear();
                s.provenance.clear();
                s.meta.clear();
            }
            self.template = Some(BlockTemplate { axes, conv, streams });
        }
        let mut points: Vec<PointTrack> = (0..self.meta.points.len())
            .map(|_| PointTrack {
                xyz: Vec::with_capacity(n),
                residual: Vec::with_capacity(n),
                cameras: Vec::with_capacity(n),
            })
            .collect();
        let analog_len = self.analog_len(n);
        let mut analog: Vec<Vec<f64>> = (0..self.meta.analog.len()).map(|_| Vec::with_capacity(analog_len)).collect();
        let first = self.next_frame;
        self.read_frames(first, n, |layout, data| layout.decode_frames(data, &mut points, &mut analog))?;
        self.next_frame += n;

        let Some(t) = self.template.as_ref() else {
            return Ok(None); // set above
        };
        let xyz: Vec<Vec<[f64; 3]>> = points.into_iter().map(|p| convert_track(p, &t.conv).0).collect();
        let mut streams = t.streams.clone();
        for s in &mut streams {
            let (i0, len) = if s.name == "analog" { (self.analog_len(first), analog_len) } else { (first, n) };
            s.start_s = if i0 == 0 { s.start_s } else { s.time(i0) };
            s.len = len;
        }
        put_samples(&mut streams, xyz, analog);
        Ok(Some(streams))
    }

    /// Analog samples per channel in `frames` frames.
    fn analog_len(&self, frames: usize) -> usize {
        if self.meta.analog.is_empty() { 0 } else { frames.saturating_mul(self.meta.analog_samples_per_frame) }
    }

    /// Reads stored frames `first..first + count` in chunks of at most READ_CHUNK bytes,
    /// handing each chunk (whole frames) to `f`.
    fn read_frames(
        &mut self,
        first: usize,
        count: usize,
        mut f: impl FnMut(&FrameLayout, &[u8]),
    ) -> Result<(), ReadError> {
        let fs = self.layout.frame_size;
        if fs == 0 || count == 0 {
            return Ok(());
        }
        // Stored frames fit the file, so these offsets do too.
        let pos = self.meta.data_start + first * fs;
        let first_no = u64::from(self.meta.first_frame) + first as u64;
        seek_to(&mut self.reader, pos as u64, &self.file, &format!("frame {first_no} (byte {})", pos + 1))?;
        let per_read = (READ_CHUNK / fs).max(1);
        let mut done = 0;
        while done < count {
            let k = per_read.min(count - done);
            self.buf.resize(k * fs, 0);
            if let Err(e) = self.reader.read_exact(&mut self.buf) {
                let at = pos + done * fs;
                return Err(ReadError::new(
                    &self.file,
                    format!("frame {} (byte {})", first_no + done as u64, at + 1),
                    format!("cannot read {k} frames of {fs} bytes: {e}"),
                ));
            }
            f(&self.layout, &self.buf);
            done += k;
        }
        Ok(())
    }

    /// Number of invalid point samples in the stored frames (one pass over the data).
    fn count_invalid(&mut self) -> Result<usize, ReadError> {
        let n_points = self.meta.points.len();
        if n_points == 0 {
            return Ok(0);
        }
        let mut tracks: Vec<PointTrack> = vec![PointTrack::default(); n_points];
        let mut n_invalid = 0usize;
        self.read_frames(0, self.meta.frames_stored, |layout, data| {
            layout.decode_frames(data, &mut tracks, &mut []);
            for t in &mut tracks {
                n_invalid += t.xyz.iter().enumerate().filter(|&(i, p)| !sample_valid(t.residual.get(i), p)).count();
                t.xyz.clear();
                t.residual.clear();
                t.cameras.clear();
            }
        })?;
        Ok(n_invalid)
    }
}

fn seek_to(r: &mut BufReader<Box<dyn ReadSeek>>, pos: u64, file: &str, at: &str) -> Result<(), ReadError> {
    r.seek(SeekFrom::Start(pos)).map(|_| ()).map_err(|e| ReadError::new(file, at, format!("cannot seek: {e}")))
}

/// Extends `prefix` (the file's first bytes, read in order) to `want` bytes.
fn load_prefix(
    r: &mut BufReader<Box<dyn ReadSeek>>,
    prefix: &mut Vec<u8>,
    want: usize,
    file: &str,
) -> Result<(), ReadError> {
    let have = prefix.len();
    if want <= have {
        return Ok(());
    }
    let got = r.by_ref().take((want - have) as u64).read_to_end(prefix);
    match got {
        Ok(_) if prefix.len() == want => Ok(()),
        Ok(_) => Err(ReadError::new(
            file,
            format!("byte {}", prefix.len() + 1),
            format!("file ends at byte {} but its length was given as more", prefix.len()),
        )),
        Err(e) => Err(ReadError::new(file, format!("byte {}", prefix.len() + 1), format!("cannot read: {e}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::readers::c3d::tests::{int_file, next};
    use crate::readers::c3d::{C3dEvent, C3dWriteSpec, C3dWriter, Processor, parse, read, write_c3d};
    use crate::series::Samples;

    // ---- streaming reader ----

    fn stream_of(bytes: &[u8], name: &str) -> Result<C3dStream, ReadError> {
        C3dStream::from_reader(Box::new(std::io::Cursor::new(bytes.to_vec())), name, bytes.len() as u64)
    }

    /// Bit patterns of every sample, per stream and channel (NaN == NaN).
    fn sample_bits(streams: &[TimeSeries]) -> Vec<Vec<Vec<u64>>> {
        streams
            .iter()
            .map(|s| {
                s.channels
                    .iter()
                    .map(|c| match &c.samples {
                        Samples::Point(v) => v.iter().flatten().map(|x| x.to_bits()).collect(),
                        Samples::Scalar(v) => v.iter().map(|x| x.to_bits()).collect(),
                    })
                    .collect()
            })
            .collect()
    }

    fn without_samples(r: &Recording) -> Recording {
        let mut r = r.clone();
        for s in &mut r.streams {
            for c in &mut s.channels {
                c.samples = match c.samples {
                    Samples::Point(_) => Samples::Point(Vec::new()),
                    Samples::Scalar(_) => Samples::Scalar(Vec::new()),
                };
            }
        }
        r
    }

    /// Streams `bytes` with blocks of 1, 7 and 1000 frames and checks the result against
    /// `read`: header = recording without samples, blocks = its samples, bit for bit.
    fn check_stream_matches_read(bytes: &[u8], name: &str, axes: Option<AxisMap>) {
        let want = read(bytes, name, axes).unwrap();
        let parsed = parse(bytes, name).unwrap();
        let want_bits = sample_bits(&want.streams);
        let header = stream_of(bytes, name).unwrap().recording_header(axes);
        assert_eq!(format!("{:?}", without_samples(&want)), format!("{header:?}"), "{name}: header");
        for bs in [1, 7, 1000] {
            let mut s = stream_of(bytes, name).unwrap();
            let mut meta = parsed.clone();
            meta.points.iter_mut().for_each(|t| *t = PointTrack::default());
            meta.analog.iter_mut().for_each(Vec::clear);
            assert_eq!(format!("{:?}", s.meta()), format!("{meta:?}"), "{name}: meta");
            let mut got: Vec<Vec<Vec<u64>>> = want_bits.iter().map(|s| vec![Vec::new(); s.len()]).collect();
            let mut at = vec![0usize; want.streams.len()];
            let mut blocks = 0;
            while let Some(block) = s.next_block(bs, axes).unwrap() {
                blocks += 1;
                assert_eq!(block.len(), want.streams.len(), "{name}: streams");
                for (k, (b, w)) in block.iter().zip(&want.streams).enumerate() {
                    assert_eq!((&b.name, b.rate_hz.to_bits(), &b.frame), (&w.name, w.rate_hz.to_bits(), &w.frame));
                    let t0 = if at[k] == 0 { w.start_s } else { w.time(at[k]) };
                    assert_eq!(b.start_s.to_bits(), t0.to_bits(), "{name}: {} start at {}", b.name, at[k]);
                    assert!(b.events.is_empty() && b.provenance.is_empty() && b.meta.is_empty());
                    assert_eq!(b.channels.len(), w.channels.len());
                    for (bc, wc) in b.channels.iter().zip(&w.channels) {
                        assert_eq!(
                            (&bc.name, bc.kind, &bc.unit, &bc.source_unit),
                            (&wc.name, wc.kind, &wc.unit, &wc.source_unit)
                        );
                        assert_eq!(bc.samples.len(), b.len);
                    }
                    at[k] += b.len;
                }
                for (g, b) in got.iter_mut().zip(sample_bits(&block)) {
                    for (gc, bc) in g.iter_mut().zip(b) {
                        gc.extend(bc);
                    }
                }
            }
            assert_eq!(blocks, parsed.frames_stored.div_ceil(bs), "{name}: blocks of {bs}");
            assert!(s.next_block(bs, axes).unwrap().is_none());
            assert_eq!(at, want.streams.iter().map(|w| w.len).collect::<Vec<_>>(), "{name}: lengths");
            assert!(got == want_bits, "{name}: samples with blocks of {bs}");
        }
    }

    fn shared_path(rel: &str) -> String {
        format!("{}/../shared/{rel}", env!("CARGO_MANIFEST_DIR"))
    }

    #[test]
    fn stream_matches_read_on_the_conformance_corpus() {
        let root = shared_path("conformance/files");
        let mut stack = vec![std::path::PathBuf::from(&root)];
        let mut checked = 0;
        while let Some(dir) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&dir) else {
                continue;
            };
            for e in entries.flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                    continue;
                }
                if !p.extension().is_some_and(|x| x.eq_ignore_ascii_case("c3d")) {
                    continue;
                }
                let bytes = std::fs::read(&p).unwrap();
                let name = p.display().to_string();
                match parse(&bytes, &name) {
                    Ok(_) => {
                        check_stream_matches_read(&bytes, &name, None);
                        checked += 1;
                    }
                    // The stream refuses what parse refuses, with the same error.
                    Err(e) => assert_eq!(stream_of(&bytes, &name).err(), Some(e), "{name}"),
                }
            }
        }
        if std::path::Path::new(&root).is_dir() {
            assert!(checked > 0, "no readable C3D files under {root}");
        } else {
            eprintln!("skipped: {root} not present");
        }
    }

    #[test]
    fn stream_matches_read_on_the_racing_file() {
        let path = shared_path("data/kineticstoolkit/kinematics_racing_full.c3d");
        let Ok(bytes) = std::fs::read(&path) else {
            eprintln!("skipped: {path} not present");
            return;
        };
        check_stream_matches_read(&bytes, &path, None);
        let z_up = AxisMap::from_forward_up((0, 1.0), (2, 1.0));
        check_stream_matches_read(&bytes, &path, z_up);
        // From disk too.
        let mut s = C3dStream::open(std::path::Path::new(&path)).unwrap();
        assert_eq!((s.meta().frames_stored, s.meta().point_count()), (700, 46));
        let b = s.next_block(700, None).unwrap().unwrap();
        assert_eq!(sample_bits(&b), sample_bits(&read(&bytes, &path, None).unwrap().streams));
    }

    #[test]
    fn stream_matches_read_on_written_files() {
        // Longer than 65535 frames: header last frame 65535, TRIAL start/end fields.
        let n = 70_000;
        let mut spec = C3dWriteSpec::new(vec!["A".into(), "B".into(), "C".into()], 240.0, n);
        spec.first_frame = 5;
        let mut w = C3dWriter::new(Vec::new(), &spec).unwrap();
        for i in 0..n {
            let b = if i % 97 == 3 { [f64::NAN; 3] } else { [1.0, -(i as f64), 0.5] };
            w.write_frame(&[[i as f64 * 0.25, 2.0, -3.0], b, [0.0, 0.0, i as f64]], &[]).unwrap();
        }
        let long = w.finish().unwrap();
        let c = parse(&long, "long.c3d").unwrap();
        assert_eq!((c.header.last_frame, c.frames_stored, c.first_frame), (65535, n, 5));
        check_stream_matches_read(&long, "long.c3d", None);
        let mut s = stream_of(&long, "long.c3d").unwrap();
        let prov = &s.recording_header(None).streams[0].provenance;
        // Frames 3, 100, ... of point B are invalid: ceil((70000 - 3) / 97).
        let n_bad = (n - 3).div_ceil(97);
        assert!(prov.iter().any(|l| l.ends_with(&format!("set to NaN: {n_bad} of {}", 3 * n))), "{prov:?}");
        // The last frame, in m (mm written) and ISB (+X, +Y screen axes: identity).
        let mut last = None;
        while let Some(b) = s.next_block(32_768, None).unwrap() {
            last = Some(b);
        }
        let last = last.unwrap();
        let m = &last[0];
        assert_eq!((m.len, m.start_s), (n - 2 * 32_768, (4 + 2 * 32_768) as f64 / 240.0));
        let Samples::Point(c_pts) = &m.channels[2].samples else { unreachable!() };
        assert_eq!(c_pts[m.len - 1], [0.0, 0.0, (n - 1) as f64 * 0.001]);

        // Analog channels (4 samples per frame) and events; cut inside the last frame.
        let mut spec = C3dWriteSpec::new(vec!["M1".into(), "M2".into()], 240.0, 600);
        spec.analog_labels = vec!["Fx".into(), "Fy".into(), "Fz".into()];
        spec.analog_units = vec!["N".into(), "N".into(), "N".into()];
        spec.analog_samples_per_frame = 4;
        spec.events = vec![C3dEvent { label: "Push".into(), context: Some("Right".into()), time_s: 1.25 }];
        let pts: Vec<Vec<[f64; 3]>> = (0..2)
            .map(|k| {
                (0..600).map(|i| if (i + k) % 50 == 0 { [f64::NAN; 3] } else { [i as f64, k as f64, 1.0] }).collect()
            })
            .collect();
        let an: Vec<Vec<f64>> = (0..3).map(|c| (0..2400).map(|i| (i * (c + 1)) as f64 * 0.5).collect()).collect();
        let with_analog = write_c3d(&spec, &pts, &an).unwrap();
        check_stream_matches_read(&with_analog, "analog.c3d", None);
        let c = parse(&with_analog, "analog.c3d").unwrap();
        let cut = &with_analog[..c.data_start + 599 * (2 * 16 + 12 * 4) + 10];
        assert_eq!(parse(cut, "cut.c3d").unwrap().frames_stored, 599);
        check_stream_matches_read(cut, "cut.c3d", None);

        // A parameter section larger than the first read (long labels, 2 000 points).
        let labels: Vec<String> = (0..2000).map(|i| format!("a_rather_long_marker_label_{i:04}")).collect();
        let spec = C3dWriteSpec::new(labels, 100.0, 3);
        let pts = vec![vec![[1.0, 2.0, 3.0]; 3]; 2000];
        let big = write_c3d(&spec, &pts, &[]).unwrap();
        assert!(parse(&big, "big.c3d").unwrap().data_start > 4 * INITIAL_PREFIX);
        check_stream_matches_read(&big, "big.c3d", None);
    }

    #[test]
    fn stream_blocks_have_known_values_and_times() {
        // int_file: 50 Hz, 2 points x 3 frames, 1 analog channel at 2 samples per frame.
        let f = int_file(Processor::Mips);
        let mut s = stream_of(&f, "t.c3d").unwrap();
        assert_eq!((s.meta().frames_stored, s.meta().point_count(), s.meta().analog_count()), (3, 2, 1));
        assert_eq!(s.meta().points[0].xyz.len() + s.meta().analog[0].len(), 0);
        let h = s.recording_header(None);
        assert_eq!((h.streams[0].len, h.streams[1].len), (3, 6));
        assert!(h.streams.iter().all(|t| t.channels.iter().all(|c| c.samples.is_empty())));
        let b1 = s.next_block(2, None).unwrap().unwrap();
        let b2 = s.next_block(2, None).unwrap().unwrap();
        assert!(s.next_block(2, None).unwrap().is_none());
        assert_eq!((b1[0].len, b1[1].len, b2[0].len, b2[1].len), (2, 4, 1, 2));
        assert_eq!((b2[0].start_s, b2[1].start_s), (2.0 / 50.0, 4.0 / 100.0));
        // Frame 3 of L1: raw (20, 20, -30) x 0.5 mm, +X forward / +Z up -> ISB (X, Z, -Y), m.
        let Samples::Point(l1) = &b2[0].channels[0].samples else { unreachable!() };
        assert_eq!(l1[0], [0.010, -0.015, -0.010]);
        // Point 2 is invalid in frame 2.
        let Samples::Point(r2) = &b1[0].channels[1].samples else { unreachable!() };
        assert!(r2[1][0].is_nan() && r2[0][0].is_finite());
        // Analog sample (f, s) = (100 f + s) x 0.01 x 2.
        let Samples::Scalar(a) = &b2[1].channels[0].samples else { unreachable!() };
        assert!((a[1] - 201.0 * 0.01f32 as f64 * 2.0).abs() < 1e-9, "{a:?}");
        // max_frames 0 is read as 1.
        let mut s = stream_of(&f, "t.c3d").unwrap();
        assert_eq!(s.next_block(0, None).unwrap().unwrap()[0].len, 1);
        assert_eq!(s.frames_left(), 2);
    }

    #[test]
    fn stream_errors_name_the_file_and_place() {
        let mut spec = C3dWriteSpec::new(vec!["M".into()], 100.0, 3000);
        spec.point_units = "m".into();
        let f = write_c3d(&spec, &[vec![[0.0; 3]; 3000]], &[]).unwrap();
        let ds = parse(&f, "e.c3d").unwrap().data_start;
        // The source holds fewer bytes than the length given: the data scan fails at a frame
        // (past the first read of the file).
        let short = &f[..ds + 2000 * 16 + 3];
        assert!(short.len() > INITIAL_PREFIX);
        let r = C3dStream::from_reader(Box::new(std::io::Cursor::new(short.to_vec())), "e.c3d", f.len() as u64);
        let e = r.err().unwrap();
        assert_eq!(e.file, "e.c3d");
        assert!(e.at.starts_with("frame ") && e.at.contains("(byte ") && e.message.contains("cannot read"), "{e}");
        // ... or inside the parameter section: a byte.
        let r = C3dStream::from_reader(Box::new(std::io::Cursor::new(f[..600].to_vec())), "e.c3d", f.len() as u64);
        let e = r.err().unwrap();
        assert!(e.at.starts_with("byte ") && e.message.contains("file ends"), "{e}");
        // Not a C3D file.
        let e = stream_of(&[0u8; 600], "z.c3d").err().unwrap();
        assert_eq!((e.file.as_str(), e.at.as_str()), ("z.c3d", "byte 2"));
        let e = C3dStream::open(std::path::Path::new("/nonexistent/x.c3d")).err().unwrap();
        assert_eq!(e.file, "/nonexistent/x.c3d");
    }

    #[test]
    fn stream_agrees_with_parse_on_mutated_inputs() {
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        for base in [int_file(Processor::Intel), int_file(Processor::Dec)] {
            for n in (0..base.len()).step_by(7) {
                let f = &base[..n];
                match parse(f, "t.c3d") {
                    Ok(_) => check_stream_matches_read(f, "t.c3d", None),
                    Err(e) => assert_eq!(stream_of(f, "t.c3d").err(), Some(e)),
                }
            }
            for _ in 0..1500 {
                let mut f = base.clone();
                for _ in 0..1 + next(&mut s) % 4 {
                    let i = (next(&mut s) % f.len() as u64) as usize;
                    f[i] = next(&mut s) as u8;
                }
                match parse(&f, "m.c3d") {
                    Ok(c) if c.frames_stored <= 10_000 => check_stream_matches_read(&f, "m.c3d", None),
                    Ok(_) => {}
                    Err(e) => assert_eq!(stream_of(&f, "m.c3d").err(), Some(e)),
                }
            }
        }
    }
}
