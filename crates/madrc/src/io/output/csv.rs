//! `trajectory.csv`: its columns with their units, the streamed writer and the recorder thread.

use super::float::Text;
use super::{io_err, OutputError};
use crate::solve::sim::Sample;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Column names of `trajectory.csv`, with their units.
pub const TRAJECTORY_COLUMNS: [(&str, &str); 10] = [
    ("t", "s"),
    ("y", "m"),
    ("y_ref", "m"),
    ("e", "m"),
    ("u", "V"),
    ("u_dot", "V/s"),
    ("z", "V"),
    ("z_hat", "V"),
    ("omega_hat", "V/s^n"),
    ("y_meas", "m"),
];

/// A plant state column of `trajectory.csv`: name, unit and index into [`Sample::state`].
pub type PlantColumn = (&'static str, &'static str, usize);

/// The valve-cylinder's own states after the ten columns (`Sample::state` as its stiff stepper
/// reports it: `[y, y', y'', p1, p2, x_v, v_v, p_s]`).
pub const VALVE_COLUMNS: [PlantColumn; 4] = [
    ("v", "m/s", 1),
    ("p1", "Pa", 3),
    ("p2", "Pa", 4),
    ("x_v", "m", 5),
];

/// [`VALVE_COLUMNS`] and the supply pressure, for a valve-cylinder with a supply circuit.
pub const VALVE_SUPPLY_COLUMNS: [PlantColumn; 5] = [
    ("v", "m/s", 1),
    ("p1", "Pa", 3),
    ("p2", "Pa", 4),
    ("x_v", "m", 5),
    ("p_s", "Pa", 7),
];

/// The plant columns `trajectory.csv` carries for `model`: the valve-cylinder's states, none
/// for eq. (1) (whose state is y and its derivatives) or an FMU.
pub fn plant_columns(model: &crate::scenario::Model) -> &'static [PlantColumn] {
    match &model.valve {
        Some(v) if v.plant.params.supply.is_some() => &VALVE_SUPPLY_COLUMNS,
        Some(_) => &VALVE_COLUMNS,
        None => &[],
    }
}

/// `trajectory.csv` written as the samples come, so that a long simulation need not hold them:
/// a header row of [`TRAJECTORY_COLUMNS`] and the plant's columns as `name [unit]`, then one
/// row per sample.
pub struct TrajectoryWriter {
    w: BufWriter<fs::File>,
    path: PathBuf,
    error: Option<io::Error>,
    extra: &'static [PlantColumn],
}

impl TrajectoryWriter {
    /// Creates the file and writes the header (the ten columns).
    pub fn create(path: &Path) -> Result<Self, OutputError> {
        Self::create_with(path, &[])
    }

    /// Creates the file and writes the header: the ten columns, then `extra` (at most 5).
    pub fn create_with(path: &Path, extra: &'static [PlantColumn]) -> Result<Self, OutputError> {
        assert!(
            extra.len() <= MAX_EXTRA,
            "at most {MAX_EXTRA} plant columns"
        );
        let f = fs::File::create(path).map_err(io_err(path))?;
        let mut w = BufWriter::with_capacity(1 << 20, f);
        let header: Vec<String> = TRAJECTORY_COLUMNS
            .iter()
            .map(|(name, unit)| (*name, *unit))
            .chain(extra.iter().map(|(name, unit, _)| (*name, *unit)))
            .map(|(name, unit)| format!("{name} [{unit}]"))
            .collect();
        writeln!(w, "{}", header.join(",")).map_err(io_err(path))?;
        Ok(TrajectoryWriter {
            w,
            path: path.to_path_buf(),
            error: None,
            extra,
        })
    }

    /// Appends one row; the first write error is kept for [`TrajectoryWriter::finish`].
    pub fn push(&mut self, s: &Sample) {
        if self.error.is_some() {
            return;
        }
        let mut row = [0u8; ROW_BYTES];
        let len = format_row(s, &mut row, &mut [Text::default(); 10], self.extra);
        if let Err(e) = self.w.write_all(&row[..len]) {
            self.error = Some(e);
        }
    }

    /// Appends every sample's row, formatted in parallel chunks on the current rayon pool and
    /// written in order: the same bytes as [`TrajectoryWriter::push`] one by one.
    pub fn push_all(&mut self, samples: &[Sample]) {
        use rayon::prelude::*;
        if self.error.is_some() {
            return;
        }
        // Waves of chunks: each wave's chunks are formatted in parallel into buffers that the
        // next wave reuses, then written in order; so the 12 MB of the paper scenario's text
        // need not all be held (and faulted in) at once.
        const WAVE: usize = 8 * CHUNK;
        // Each chunk's rows are formatted in place into a buffer with room for its longest
        // rows, and the buffer goes to the file in one write (the buffered header flushed
        // first): no copy of the text on the way.
        let mut bufs: Vec<(Vec<u8>, usize)> = Vec::new();
        let extra = self.extra;
        if let Err(e) = self.w.flush() {
            self.error = Some(e);
            return;
        }
        for wave in samples.chunks(WAVE) {
            let parts: Vec<&[Sample]> = wave.chunks(CHUNK).collect();
            bufs.resize_with(bufs.len().max(parts.len()), || {
                (vec![0u8; CHUNK * ROW_BYTES], 0)
            });
            bufs[..parts.len()]
                .par_iter_mut()
                .zip(parts.par_iter())
                .for_each(|((buf, used), part)| *used = format_rows(part, buf, extra));
            for (b, used) in &bufs[..parts.len()] {
                if let Err(e) = self.w.get_mut().write_all(&b[..*used]) {
                    self.error = Some(e);
                    return;
                }
            }
        }
    }

    /// Formats `part` (at most [`CHUNK`] samples) into `buf` and writes it unbuffered after
    /// whatever is buffered.
    fn write_formatted(&mut self, part: &[Sample], buf: &mut [u8]) {
        if self.error.is_some() {
            return;
        }
        let used = format_rows(part, buf, self.extra);
        if let Err(e) = self
            .w
            .flush()
            .and_then(|()| self.w.get_mut().write_all(&buf[..used]))
        {
            self.error = Some(e);
        }
    }

    /// Flushes; reports the first error of any write.
    pub fn finish(mut self) -> Result<(), OutputError> {
        if let Some(e) = self.error.take() {
            return Err(io_err(&self.path)(e));
        }
        self.w.flush().map_err(io_err(&self.path))
    }
}

/// Samples formatted as one piece by [`TrajectoryWriter::push_all`] and [`Recorder`].
const CHUNK: usize = 2048;

/// The rows of `part` (at most [`CHUNK`] samples) into `buf`, which has room for [`CHUNK`] rows of
/// [`ROW_BYTES`]; returns the bytes written.
fn format_rows(part: &[Sample], buf: &mut [u8], extra: &[PlantColumn]) -> usize {
    let mut used = 0;
    let mut texts = [Text::default(); 10];
    for s in part {
        let row: &mut [u8; ROW_BYTES] = (&mut buf[used..used + ROW_BYTES])
            .try_into()
            .expect("a chunk's buffer has room for its rows");
        used += format_row(s, row, &mut texts, extra);
    }
    used
}

/// Records a simulation's samples and writes `trajectory.csv` while it runs: each full chunk of
/// samples is copied to a thread of its own, which formats and writes it, so the text of the rows
/// is made beside the simulation rather than after it. The simulation never waits for that
/// thread unless `bounded` and 8 chunks are pending (memory stays bounded for long runs).
///
/// [`Recorder::finish`] stops the thread after the chunk it is on and hands back the kept
/// samples, the writer and how many of them are written, so that the caller writes the rest (in
/// parallel, [`TrajectoryWriter::push_all`]) beside its figures. The file is the same as
/// [`TrajectoryWriter::push`] row by row (tested).
pub struct Recorder {
    /// The kept samples: every `keep_every`-th (and, once finished, the last).
    samples: Vec<Sample>,
    /// The samples since the last full chunk.
    chunk: Vec<Sample>,
    /// Chunk buffers the thread has written, for reuse.
    spare: std::sync::mpsc::Receiver<Vec<Sample>>,
    tx: Option<std::sync::mpsc::SyncSender<Vec<Sample>>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    worker: Option<std::thread::JoinHandle<(TrajectoryWriter, u64)>>,
    keep_every: u64,
    count: u64,
    /// The last sample of the last full chunk, when not every sample is kept.
    last_sent: Option<Sample>,
}

/// A finished [`Recorder`]: the writer, the samples kept (every `keep_every`-th and the last) and
/// how many of them are written.
pub struct Recorded {
    /// The trajectory's writer, every sample before `samples[written..]` written.
    pub writer: TrajectoryWriter,
    /// The kept samples, in order.
    pub samples: Vec<Sample>,
    /// How many of `samples` are written; the rest are to be written
    /// ([`TrajectoryWriter::push_all`]). When not every sample is kept, all are written.
    pub written: usize,
}

impl Recorder {
    /// Starts the formatting thread for `writer`. `samples` is the run's length, `keep_every`
    /// which samples are kept (1: all; the last is always kept). `bounded`: at most 8 chunks wait
    /// to be written and the simulation waits when it is that far ahead (for runs too long to
    /// hold); otherwise the whole run may wait, so that the simulation never does.
    pub fn spawn(
        writer: TrajectoryWriter,
        samples: u64,
        keep_every: u64,
        bounded: bool,
    ) -> Result<Self, OutputError> {
        use std::sync::atomic::Ordering;
        let queue = if bounded {
            8
        } else {
            (samples as usize).div_ceil(CHUNK) + 1
        };
        let (tx, rx) = std::sync::mpsc::sync_channel::<Vec<Sample>>(queue);
        let (give_back, spare) = std::sync::mpsc::channel::<Vec<Sample>>();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let seen_stop = stop.clone();
        let keep_every = keep_every.max(1);
        let path = writer.path.clone();
        let worker = std::thread::Builder::new()
            .name("trajectory.csv".into())
            .spawn(move || {
                let mut writer = writer;
                let mut buf = vec![0u8; CHUNK * ROW_BYTES];
                let mut rows = 0u64;
                while let Ok(chunk) = rx.recv() {
                    if seen_stop.load(Ordering::Acquire) {
                        break;
                    }
                    writer.write_formatted(&chunk, &mut buf);
                    rows += chunk.len() as u64;
                    // The recorder may be gone already; then the buffer is simply dropped.
                    let _ = give_back.send(chunk);
                }
                (writer, rows)
            })
            .map_err(io_err(&path))?;
        Ok(Recorder {
            samples: Vec::with_capacity((samples / keep_every) as usize + 1),
            chunk: Vec::with_capacity(CHUNK),
            spare,
            tx: Some(tx),
            stop,
            worker: Some(worker),
            keep_every,
            count: 0,
            last_sent: None,
        })
    }

    /// Records one sample.
    #[inline]
    pub fn push(&mut self, s: &Sample) {
        if self.count.is_multiple_of(self.keep_every) {
            self.samples.push(*s);
        }
        self.count += 1;
        self.chunk.push(*s);
        if self.chunk.len() == CHUNK {
            let next = match self.spare.try_recv() {
                Ok(mut v) => {
                    v.clear();
                    v
                }
                Err(_) => Vec::with_capacity(CHUNK),
            };
            let full = std::mem::replace(&mut self.chunk, next);
            if self.keep_every > 1 {
                self.last_sent = full.last().copied();
            }
            if let Some(tx) = &self.tx {
                // The thread ends only after `tx` is dropped: the send cannot fail.
                let _ = tx.send(full);
            }
        }
    }

    /// Stops the formatting thread after its current chunk; returns the writer and the kept
    /// samples, of which `samples[written..]` are still to be written. When not every sample is
    /// kept, the thread first writes every chunk sent (at most 8 wait), then the last partial
    /// chunk is written here.
    pub fn finish(mut self) -> Result<Recorded, OutputError> {
        use std::sync::atomic::Ordering;
        let all_kept = self.keep_every == 1;
        if all_kept {
            self.stop.store(true, Ordering::Release);
        }
        drop(self.tx.take());
        let Some(worker) = self.worker.take() else {
            unreachable!("the worker is taken only here")
        };
        let (mut writer, rows) = worker.join().map_err(|_| OutputError::Io {
            path: "trajectory.csv".into(),
            cause: io::Error::other("the thread formatting trajectory.csv panicked"),
        })?;
        let mut samples = std::mem::take(&mut self.samples);
        if all_kept {
            return Ok(Recorded {
                writer,
                samples,
                written: rows as usize,
            });
        }
        let mut buf = vec![0u8; CHUNK * ROW_BYTES];
        writer.write_formatted(&self.chunk, &mut buf);
        // The run's last sample is always kept.
        if self.count > 0 && !(self.count - 1).is_multiple_of(self.keep_every) {
            if let Some(last) = self.chunk.last().or(self.last_sent.as_ref()) {
                samples.push(*last);
            }
        }
        let written = samples.len();
        Ok(Recorded {
            writer,
            samples,
            written,
        })
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Not finished (the run failed): the thread stops after its chunk and ends.
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        drop(self.tx.take());
    }
}

/// Most plant columns after the ten.
const MAX_EXTRA: usize = 5;

/// Longest row of `trajectory.csv` [bytes]: ten numbers and the plant's columns, each at most 24
/// bytes and a separator, and the room [`lower_exp_into`] may overwrite past the last.
const ROW_BYTES: usize = (10 + MAX_EXTRA) * 25 + 64;

/// One row of `trajectory.csv` into `row`; returns its length.
///
/// Two columns often repeat another's text, which is then copied rather than formatted again:
/// `y_meas` is `y` without noise or delay, and `omega_hat` is `-u_dot` whenever no limit acted
/// (law (21)). The copies are of bit-equal values, so the text is the one [`lower_exp`] writes.
/// `texts` is scratch space, reused from row to row.
fn format_row(
    s: &Sample,
    row: &mut [u8; ROW_BYTES],
    texts: &mut [Text; 10],
    extra: &[PlantColumn],
) -> usize {
    let mut num = zmij::Buffer::new();
    let values = s.columns();
    let copy_y = values[9].to_bits() == values[1].to_bits();
    let copy_u_dot = values[5].is_finite() && values[8].to_bits() == (-values[5]).to_bits();
    // Every text first, then every layout (see [`Text`]).
    for (i, (v, text)) in values.iter().zip(texts.iter_mut()).enumerate() {
        if !((i == 9 && copy_y) || (i == 8 && copy_u_dot)) {
            text.take(*v, &mut num);
        }
    }
    // Where each column's text starts and ends.
    let mut span = [(0usize, 0usize); 10];
    let mut len = 0;
    for (i, text) in texts.iter().enumerate() {
        let start = len;
        if i == 9 && copy_y {
            len += copy_text(row, span[1], start);
        } else if i == 8 && copy_u_dot {
            len += copy_negated(row, span[5], start);
        } else {
            len += text.lay_out(row, len);
        }
        span[i] = (start, len);
        row[len] = if i == 9 && extra.is_empty() {
            b'\n'
        } else {
            b','
        };
        len += 1;
    }
    for (k, (_, _, index)) in extra.iter().enumerate() {
        let mut text = Text::default();
        text.take(s.state[*index], &mut num);
        len += text.lay_out(row, len);
        row[len] = if k + 1 == extra.len() { b'\n' } else { b',' };
        len += 1;
    }
    len
}

/// Copies the text at `from` (at most 24 bytes) to `row[at..]`; returns its length. A fixed
/// 32-byte copy: `row` has room past every column.
#[inline(always)]
fn copy_text(row: &mut [u8; ROW_BYTES], from: (usize, usize), at: usize) -> usize {
    row.copy_within(from.0..from.0 + 32, at);
    from.1 - from.0
}

/// Copies the text at `from` (a finite number) to `row[at..]` with its sign flipped; returns
/// the new length.
#[inline(always)]
fn copy_negated(row: &mut [u8; ROW_BYTES], from: (usize, usize), at: usize) -> usize {
    if row[from.0] == b'-' {
        copy_text(row, (from.0 + 1, from.1), at)
    } else {
        row[at] = b'-';
        1 + copy_text(row, from, at + 1)
    }
}

/// Writes the samples as CSV ([`TrajectoryWriter`]'s layout).
pub fn write_trajectory_csv(samples: &[Sample], path: &Path) -> Result<(), OutputError> {
    let mut w = TrajectoryWriter::create(path)?;
    w.push_all(samples);
    w.finish()
}

#[cfg(test)]
mod writer_tests {
    use super::super::lower_exp;
    use super::*;

    /// The paper scenario's first `duration` [s], every sample.
    fn paper_samples(duration: f64) -> Vec<Sample> {
        let mut s = crate::scenario::Scenario::paper();
        s.simulation.duration = duration;
        let mut samples = Vec::new();
        s.build().unwrap().run(|x| samples.push(*x)).unwrap();
        samples
    }

    /// `push_all` (parallel waves of chunks, buffers reused) writes the bytes of `push` row by
    /// row: 40 000 samples of the paper scenario, two full waves and a partial one.
    #[test]
    fn push_all_writes_the_rows_of_push() {
        let samples = paper_samples(40.0);
        assert_eq!(samples.len(), 40_000);
        let dir = std::env::temp_dir().join(format!("madrc-writer-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let (a, b) = (dir.join("all.csv"), dir.join("one.csv"));
        let mut w = TrajectoryWriter::create(&a).unwrap();
        w.push_all(&samples);
        w.finish().unwrap();
        let mut w = TrajectoryWriter::create(&b).unwrap();
        samples.iter().for_each(|x| w.push(x));
        w.finish().unwrap();
        let (ta, tb) = (fs::read(&a).unwrap(), fs::read(&b).unwrap());
        fs::remove_dir_all(&dir).unwrap();
        assert_eq!(ta.iter().filter(|&&c| c == b'\n').count(), 40_001);
        assert!(ta == tb, "push_all and push differ");
    }
    /// The [`Recorder`] writes the file of [`TrajectoryWriter::push`] row by row and keeps the
    /// right samples: every sample (the rest written after `finish`) and every 7th and the last
    /// of a run whose length is and is not a whole number of chunks, with a bounded queue.
    #[test]
    fn recorder_writes_the_rows_of_push() {
        let all = paper_samples(3.0 * CHUNK as f64 * 1e-3);
        assert_eq!(all.len(), 3 * CHUNK);
        let dir = std::env::temp_dir().join(format!("madrc-recorder-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let one = dir.join("one.csv");
        for n in [3 * CHUNK, 3 * CHUNK - 5, 1, 0] {
            let samples = &all[..n];
            let mut w = TrajectoryWriter::create(&one).unwrap();
            samples.iter().for_each(|x| w.push(x));
            w.finish().unwrap();
            let want = fs::read(&one).unwrap();
            for (keep_every, bounded) in [(1, false), (7, true), (1, true)] {
                let path = dir.join("rec.csv");
                let w = TrajectoryWriter::create(&path).unwrap();
                let mut rec = Recorder::spawn(w, n as u64, keep_every, bounded).unwrap();
                samples.iter().for_each(|x| rec.push(x));
                let Recorded {
                    mut writer,
                    samples: kept,
                    written,
                } = rec.finish().unwrap();
                writer.push_all(&kept[written..]);
                writer.finish().unwrap();
                assert!(fs::read(&path).unwrap() == want, "n {n} keep {keep_every}");
                let mut idx: Vec<usize> = (0..n).step_by(keep_every as usize).collect();
                if n > 0 && (n - 1) % keep_every as usize != 0 {
                    idx.push(n - 1);
                }
                let expect: Vec<Sample> = idx.iter().map(|&i| samples[i]).collect();
                assert!(kept == expect, "n {n} keep {keep_every}: kept samples");
            }
        }
        fs::remove_dir_all(&dir).unwrap();
    }

    /// A row is its ten columns each written by [`lower_exp`], whether or not a column's text is
    /// copied from another: samples of the paper scenario (y_meas = y, omega_hat = -u_dot where
    /// no limit acted), the same with every column distinct, and signed zeros, NaN and infinities
    /// in the copied places.
    #[test]
    fn rows_are_their_columns_formatted() {
        let mut samples = paper_samples(2.0);
        let paper = samples.clone();
        for x in &paper {
            let mut d = *x;
            d.y_meas = x.y * (1.0 + 1e-12);
            d.omega_hat = -x.u_dot * (1.0 - 1e-12);
            samples.push(d);
        }
        for (uy, om) in [
            (0.0, -0.0),
            (-0.0, 0.0),
            (0.0, 0.0),
            (f64::NAN, f64::NAN),
            (f64::INFINITY, f64::NEG_INFINITY),
            (-1.5e-300, 1.5e-300),
        ] {
            let mut d = paper[1];
            d.u_dot = uy;
            d.omega_hat = om;
            d.y = uy;
            d.y_meas = uy;
            samples.push(d);
        }
        let mut copied = 0;
        // Scratch reused from row to row, as in a chunk.
        let mut texts = [Text::default(); 10];
        for x in &samples {
            let mut row = [0u8; ROW_BYTES];
            let len = format_row(x, &mut row, &mut texts, &[]);
            let want: Vec<String> = x
                .columns()
                .iter()
                .map(|v| {
                    let (mut num, mut out) = (zmij::Buffer::new(), [0u8; 64]);
                    String::from_utf8(lower_exp(*v, &mut num, &mut out).to_vec()).unwrap()
                })
                .collect();
            assert_eq!(
                std::str::from_utf8(&row[..len]).unwrap(),
                format!("{}\n", want.join(",")),
                "{x:?}"
            );
            copied += usize::from(x.omega_hat.to_bits() == (-x.u_dot).to_bits());
        }
        // The copies were exercised: most paper samples have omega_hat = -u_dot.
        assert!(copied > paper.len() / 2, "{copied} of {}", paper.len());
    }

    /// The plant's columns follow the ten, each the shortest text that parses back to its
    /// `Sample::state` entry, and the row still ends in one newline.
    #[test]
    fn plant_columns_follow_the_ten() {
        let mut x = paper_samples(0.01)[3];
        x.state = [0.1, -2.5e-3, 7.0, 1.25e7, 0.0, -3.3e-4, 12.0, 2.185e7];
        let mut row = [0u8; ROW_BYTES];
        let len = format_row(
            &x,
            &mut row,
            &mut [Text::default(); 10],
            &VALVE_SUPPLY_COLUMNS,
        );
        let text = std::str::from_utf8(&row[..len]).unwrap();
        assert!(
            text.ends_with('\n') && text.matches('\n').count() == 1,
            "{text:?}"
        );
        let cells: Vec<f64> = text
            .trim_end()
            .split(',')
            .map(|c| c.parse().unwrap())
            .collect();
        assert_eq!(cells.len(), 15);
        assert_eq!(cells[..10], x.columns());
        assert_eq!(cells[10..], [-2.5e-3, 1.25e7, 0.0, -3.3e-4, 2.185e7]);
    }
}
