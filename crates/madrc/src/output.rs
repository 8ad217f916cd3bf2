//! Output files written all-or-nothing: each file is staged under a temporary name in the target
//! directory and renamed into place only when every file of the run has been written, so a failed
//! run never leaves a half-written file and never replaces earlier output.

use crate::plot::{self, Figure, Panel, Series, PALETTE};
use crate::sim::Sample;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Files staged for one run.
#[derive(Debug)]
pub struct Staged {
    dir: PathBuf,
    files: Vec<(PathBuf, PathBuf)>,
    family: Vec<String>,
}

/// Every staged temporary file not yet committed or dropped, process-wide, so that a signal
/// handler can remove them ([`remove_staged_files`]) before the process exits.
static LIVE: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// Removes every staged file of the process that is neither committed nor dropped yet: for a
/// SIGINT or SIGTERM handler, which then exits without committing.
pub fn remove_staged_files() {
    for p in live().drain(..) {
        let _ = fs::remove_file(p);
    }
}

/// Checks that `dir` can hold a command's outputs before anything is computed, without creating
/// it: it is a writable directory, or the nearest existing ancestor is one (so that it can be
/// created). The error names `dir`.
pub fn check_dir(dir: &Path) -> Result<(), OutputError> {
    let not_dir = |p: &Path| OutputError::Io {
        path: dir.display().to_string(),
        cause: io::Error::new(
            io::ErrorKind::AlreadyExists,
            format!("{} is not a directory", p.display()),
        ),
    };
    let mut probe_dir = dir;
    while !probe_dir.exists() {
        match probe_dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => probe_dir = p,
            _ => {
                probe_dir = Path::new(".");
                break;
            }
        }
    }
    if !probe_dir.is_dir() {
        return Err(not_dir(probe_dir));
    }
    let probe = probe_dir.join(format!(".madrc-tmp-{}-probe", std::process::id()));
    fs::write(&probe, b"").map_err(io_err(dir))?;
    let _ = fs::remove_file(&probe);
    Ok(())
}

/// Writing an output failed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// File-system error.
    #[error("{path}: {cause}")]
    Io {
        /// File or directory.
        path: String,
        /// Cause (in the message, not chained again).
        cause: io::Error,
    },
    /// A plot could not be drawn.
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    /// A JSON document could not be formed.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(io::Error) -> OutputError + '_ {
    move |cause| OutputError::Io {
        path: path.display().to_string(),
        cause,
    }
}

impl Staged {
    /// Stages into `dir`, creating it if needed.
    pub fn new(dir: &Path) -> Result<Self, OutputError> {
        fs::create_dir_all(dir).map_err(io_err(dir))?;
        Ok(Staged {
            dir: dir.to_path_buf(),
            files: Vec::new(),
            family: Vec::new(),
        })
    }

    /// Declares every file name the command can write (`family`): on commit, any of them left in
    /// the directory by an earlier run and not written by this one is removed, so that the
    /// directory always holds the files of one run.
    pub fn declare_family(&mut self, family: &[&str]) {
        self.family.extend(family.iter().map(|s| s.to_string()));
    }

    /// The temporary path under which `name` is staged; the caller writes it.
    pub fn path(&mut self, name: &str) -> PathBuf {
        let tmp = self
            .dir
            .join(format!(".madrc-tmp-{}-{name}", std::process::id()));
        live().push(tmp.clone());
        self.files.push((tmp.clone(), self.dir.join(name)));
        tmp
    }

    /// Stages a file with the given contents.
    pub fn write(&mut self, name: &str, contents: &[u8]) -> Result<(), OutputError> {
        let p = self.path(name);
        fs::write(&p, contents).map_err(io_err(&p))
    }

    /// Stages `stem.svg` and `stem.png` of a figure.
    pub fn figure(&mut self, stem: &str, fig: &Figure) -> Result<(), OutputError> {
        let svg = self.path(&format!("{stem}.svg"));
        let png = self.path(&format!("{stem}.png"));
        // Independent files: drawn side by side on the rayon pool.
        let (a, b) = rayon::join(|| plot::write_svg(fig, &svg), || plot::write_png(fig, &png));
        a?;
        b?;
        Ok(())
    }

    /// Renames every staged file into place; returns the final paths.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, OutputError> {
        let files = std::mem::take(&mut self.files);
        let mut done = Vec::new();
        for (tmp, dst) in &files {
            fs::rename(tmp, dst).map_err(io_err(dst))?;
            live().retain(|p| p != tmp);
            done.push(dst.clone());
        }
        for name in &self.family {
            let p = self.dir.join(name);
            if !done.contains(&p) && p.is_file() {
                fs::remove_file(&p).map_err(io_err(&p))?;
            }
        }
        Ok(done)
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        // Not committed: remove whatever was staged.
        let mut l = live();
        for (tmp, _) in &self.files {
            let _ = fs::remove_file(tmp);
            l.retain(|p| p != tmp);
        }
    }
}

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

/// `src` (at most 24 bytes) into the zero-padded `dst`, by two overlapping fixed-size copies of
/// the size class of `src.len()` rather than a call to `memmove` for a few bytes; `dst` past
/// `src.len()` stays as it was.
#[inline(always)]
fn copy_short(dst: &mut [u8; 64], src: &[u8]) {
    let n = src.len();
    if n >= 16 {
        dst[..16].copy_from_slice(&src[..16]);
        dst[n - 16..n].copy_from_slice(&src[n - 16..]);
    } else if n >= 8 {
        dst[..8].copy_from_slice(&src[..8]);
        dst[n - 8..n].copy_from_slice(&src[n - 8..]);
    } else {
        for (d, c) in dst.iter_mut().zip(src) {
            *d = *c;
        }
    }
}

/// `x` exactly as Rust's `format!("{x:e}")` writes it (shortest round-trip digits, one before the
/// point, exponent without sign for positive or zero powers), without allocating: the digits come
/// from `zmij` (the shortest representation, as the standard library's, and the fastest
/// conversion on crates.io), rearranged into `out`. Written by hand because the standard
/// formatter was half the time of `madrc simulate` and zmij writes another layout (`0.001`,
/// `1e16`); `format_tests` compare the two on a million values.
pub fn lower_exp<'a>(x: f64, num: &mut zmij::Buffer, out: &'a mut [u8; 64]) -> &'a [u8] {
    let len = lower_exp_into(x, num, out, 0);
    &out[..len]
}

/// [`lower_exp`] written at `out[at..]`, which has at least 64 bytes of room (some past the
/// text are overwritten); returns the text's length.
#[inline]
fn lower_exp_into(x: f64, num: &mut zmij::Buffer, out: &mut [u8], at: usize) -> usize {
    let mut text = Text::default();
    text.take(x, num);
    text.lay_out(out, at)
}

/// zmij's text of a number, sign apart, in a zero-padded buffer: the first half of
/// [`lower_exp_into`]. A row takes all its numbers' texts before it lays any of them out
/// ([`format_row`]), so that the layout's word loads do not read the buffer straight after the
/// overlapping stores that filled it (a failed store forward stalls each for a dozen cycles,
/// which was a third of the formatting's time).
#[derive(Clone, Copy)]
struct Text {
    buf: [u8; 64],
    /// Length of the text in `buf`; 0 for a number that is not finite.
    n: usize,
    neg: bool,
    /// The number, for the text of one that is not finite.
    x: f64,
}

impl Default for Text {
    fn default() -> Self {
        Text {
            buf: [0; 64],
            n: 0,
            neg: false,
            x: 0.0,
        }
    }
}

impl Text {
    /// Takes the text of `x` from zmij (nothing for a number that is not finite).
    #[inline(always)]
    fn take(&mut self, x: f64, num: &mut zmij::Buffer) {
        self.x = x;
        if !x.is_finite() {
            self.n = 0;
            return;
        }
        let t = num.format_finite(x).as_bytes();
        let (neg, t) = match t.split_first() {
            Some((b'-', rest)) => (true, rest),
            _ => (false, t),
        };
        self.neg = neg;
        self.n = t.len();
        // The padding past the text is zero: the longest text (23 bytes) was written over the
        // first 32 only.
        self.buf[..32].fill(0);
        copy_short(&mut self.buf, t);
    }

    /// Writes `{:e}`'s text at `out[at..]` (64 bytes of room); returns its length.
    #[inline(always)]
    fn lay_out(&self, out: &mut [u8], at: usize) -> usize {
        let out = &mut out[at..at + 64];
        let x = self.x;
        if self.n == 0 {
            let t: &[u8] = if x.is_nan() {
                b"NaN"
            } else if x > 0.0 {
                b"inf"
            } else {
                b"-inf"
            };
            out[..t.len()].copy_from_slice(t);
            return t.len();
        }
        // zmij writes `[-]I.F` (`60.0` for integers), `[-]0.00F` or `[-]M[.M]e[+-]X`. The
        // places of its point and its first significant digit are found a word at a time, and
        // the digits move with fixed-size copies: loops whose length depends on the number
        // mispredict their exit, which was most of the time.
        let (buf, n, neg) = (&self.buf, self.n, self.neg);
        let cell = out;
        let at = neg as usize;
        cell[0] = b'-';
        if buf[0] == b'0' && buf[1] == b'.' {
            // `0.00F` (zmij's fixed layout below 1, never with an exponent), the most common
            // form in a trajectory: the point and the exponent need no search.
            let z = leading_zeros(buf, 2, n);
            if 2 + z == n {
                cell[at..at + 3].copy_from_slice(b"0e0");
                return at + 3;
            }
            let first = 2 + z;
            cell[at] = buf[first];
            cell[at + 2..at + 26].copy_from_slice(&buf[first + 1..first + 25]);
            return write_exponent(cell, at, n - first, -(z as i32) - 1);
        }
        let (mant_len, exp) = match find_byte(buf, n, b'e') {
            Some(e) => (e, parse_exp(&buf[e + 1..n])),
            None => (n, 0),
        };
        let dot = find_byte(buf, mant_len, b'.').unwrap_or(mant_len);
        // `I.F`, `I` or `M[.M]eX`: the first significant digit as `cell[at]`, the others from
        // `cell[at + 2]` (the integer part's, then the fraction's); their count; the power of
        // ten of the first.
        cell[at] = buf[0];
        cell[at + 2..at + 26].copy_from_slice(&buf[1..25]);
        let frac = (dot + 1).min(mant_len);
        cell[at + 1 + dot..at + 25 + dot].copy_from_slice(&buf[frac..frac + 24]);
        let mut count = dot + (mant_len - frac);
        // Trailing zeros go (`60.0`, `1200.0`, `1e+16`): only integers have them.
        while count > 1 && cell[at + count] == b'0' {
            count -= 1;
        }
        let power = exp + dot as i32 - 1;
        write_exponent(cell, at, count, power)
    }
}

/// Ends the layout of [`Text::lay_out`]: `count` significant digits are at `cell[at]` and from
/// `cell[at + 2]`; writes the point (if more than one digit), `e` and `power`; returns the length.
#[inline(always)]
fn write_exponent(cell: &mut [u8], at: usize, count: usize, power: i32) -> usize {
    let mut len = if count > 1 {
        cell[at + 1] = b'.';
        at + 1 + count
    } else {
        at + 1
    };
    cell[len] = b'e';
    len += 1;
    let mut p = power;
    if p < 0 {
        cell[len] = b'-';
        len += 1;
        p = -p;
    }
    if p >= 100 {
        cell[len] = b'0' + (p / 100) as u8;
        len += 1;
    }
    if p >= 10 {
        cell[len] = b'0' + (p / 10 % 10) as u8;
        len += 1;
    }
    cell[len] = b'0' + (p % 10) as u8;
    len + 1
}

/// The bytes `buf[8 i .. 8 i + 8]` as one little-endian word.
#[inline(always)]
fn word(buf: &[u8; 64], i: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&buf[8 * i..8 * i + 8]);
    u64::from_le_bytes(w)
}

/// Index of the first byte of `w` that is zero, 8 if none (the classic `(w - 0x01..) & !w & 0x80..`
/// test, exact for the lowest zero byte).
#[inline(always)]
fn first_zero_byte(w: u64) -> usize {
    const LO: u64 = 0x0101_0101_0101_0101;
    const HI: u64 = 0x8080_8080_8080_8080;
    ((w.wrapping_sub(LO) & !w & HI).trailing_zeros() / 8) as usize
}

/// Index of the first `c` in `buf[..end]` (zmij's text, at most 24 bytes, zero-padded), a word
/// at a time.
#[inline(always)]
fn find_byte(buf: &[u8; 64], end: usize, c: u8) -> Option<usize> {
    let pattern = u64::from_le_bytes([c; 8]);
    for k in 0..3 {
        let z = first_zero_byte(word(buf, k) ^ pattern);
        if z < 8 {
            let i = 8 * k + z;
            return (i < end).then_some(i);
        }
    }
    None
}

/// Number of `b'0'` bytes in `buf[from..end]` before the first other byte, a word at a time (the
/// zero padding ends every run).
#[inline(always)]
fn leading_zeros(buf: &[u8; 64], from: usize, end: usize) -> usize {
    let zeros = u64::from_le_bytes([b'0'; 8]);
    let mut i = from;
    while i + 8 <= buf.len() {
        let mut w = [0u8; 8];
        w.copy_from_slice(&buf[i..i + 8]);
        let x = u64::from_le_bytes(w) ^ zeros;
        if x != 0 {
            i += (x.trailing_zeros() / 8) as usize;
            break;
        }
        i += 8;
    }
    i.min(end) - from
}

fn parse_exp(s: &[u8]) -> i32 {
    let (neg, d) = match s.first() {
        Some(b'-') => (true, &s[1..]),
        Some(b'+') => (false, &s[1..]),
        _ => (false, s),
    };
    let v = d.iter().fold(0i32, |a, &c| a * 10 + (c - b'0') as i32);
    if neg {
        -v
    } else {
        v
    }
}

/// Writes the samples as CSV ([`TrajectoryWriter`]'s layout).
pub fn write_trajectory_csv(samples: &[Sample], path: &Path) -> Result<(), OutputError> {
    let mut w = TrajectoryWriter::create(path)?;
    w.push_all(samples);
    w.finish()
}

/// The paper's Figure 6 (y and y* against t) with panels for e(t), u(t) and z - z_hat: the
/// modified ADRC on the paper's reference ([`tracking_figure_of`] for any scenario).
pub fn tracking_figure(samples: &[Sample], title: &str) -> Figure {
    tracking_view(samples, title, "y* (eq. 57)", crate::family::Family::Madrc)
}

/// [`tracking_figure`] for `model`'s run: the reference named by its kind (eq. 57 only for the
/// paper's), and the last panel the observer's error of the scenario's family: z - z_hat [V]
/// for the modified ADRC, y - y_hat [m] for LADRC, none for PID (no observer).
pub fn tracking_figure_of(
    samples: &[Sample],
    title: &str,
    model: &crate::scenario::Model,
) -> Figure {
    let reference = match model.reference {
        crate::reference::Reference::Paper { .. } => "y* (eq. 57)",
        _ => "y*",
    };
    tracking_view(samples, title, reference, model.family())
}

fn tracking_view(
    samples: &[Sample],
    title: &str,
    reference: &str,
    family: crate::family::Family,
) -> Figure {
    let col = |f: fn(&Sample) -> f64| -> Vec<(f64, f64)> {
        let pts: Vec<(f64, f64)> = samples.iter().map(|s| (s.t, f(s))).collect();
        plot::decimate(&pts, 1500)
    };
    let series = |label: &str, points, k: usize| Series {
        label: label.into(),
        points,
        color: PALETTE[k],
    };
    // The observer error's start (the ESO converging from rest) can be orders of magnitude
    // above the rest of the run: then the axis is fitted to the samples after the first 2 % of
    // the run and the start is clipped, as the label says.
    let obs = |s: &Sample| s.z - s.z_hat;
    let skip = samples.len() / 50;
    let (lo_all, hi_all) =
        crate::metrics::extent(samples.iter().map(obs).filter(|v| v.is_finite()));
    let (lo, hi) =
        crate::metrics::extent(samples[skip..].iter().map(obs).filter(|v| v.is_finite()));
    let clipped = skip > 0 && hi > lo && (hi_all - lo_all) > 3.0 * (hi - lo);
    let (what, legend) = match family {
        crate::family::Family::Ladrc => ("y - y_hat [m]", "observer error y - y_hat"),
        _ => ("z - z_hat [V]", "observer error z - z_hat"),
    };
    let (obs_label, obs_range) = if clipped {
        let t = samples[skip].t;
        (
            format!("{what} (clipped for t < {} s)", crate::human::sig(t, 3)),
            Some((lo, hi)),
        )
    } else {
        (what.to_string(), None)
    };
    let mut panels = vec![
        Panel {
            y_label: "position [m]".into(),
            y_range: None,
            series: vec![
                series("y", col(|s| s.y), 0),
                series(reference, col(|s| s.y_ref), 1),
            ],
        },
        Panel {
            y_label: "e = y - y* [m]".into(),
            y_range: None,
            series: vec![series("e", col(|s| s.e), 3)],
        },
        Panel {
            y_label: "u [V]".into(),
            y_range: None,
            series: vec![series("u", col(|s| s.u), 2)],
        },
    ];
    if family != crate::family::Family::Pid {
        panels.push(Panel {
            y_label: obs_label,
            y_range: obs_range,
            series: vec![series(legend, col(|s| s.z - s.z_hat), 4)],
        });
    }
    Figure {
        title: title.into(),
        x_label: "t [s]".into(),
        panels,
    }
}

#[cfg(test)]
mod writer_tests {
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

#[cfg(test)]
mod format_tests {
    use super::lower_exp;
    use rand::{Rng, SeedableRng};

    /// Parses back to `x` bit for bit, has `{:e}`'s layout and exponent and as many digits (the
    /// shortest); the last digit may differ from the standard library's where two 17-digit
    /// strings both round-trip (zmij and the standard library may break that tie differently).
    fn same(x: f64) -> bool {
        let mut num = zmij::Buffer::new();
        let mut out = [0u8; 64];
        let got = std::str::from_utf8(lower_exp(x, &mut num, &mut out))
            .unwrap()
            .to_string();
        let want = format!("{x:e}");
        if !x.is_finite() {
            assert_eq!(got, want);
            return true;
        }
        assert_eq!(
            got.parse::<f64>().unwrap().to_bits(),
            x.to_bits(),
            "{got} for {x:?}"
        );
        let (gm, ge) = got.split_once('e').unwrap();
        let (wm, we) = want.split_once('e').unwrap();
        assert_eq!((gm.len(), ge), (wm.len(), we), "{got} vs {want}");
        got == want
    }

    /// The hand-made layout is the standard library's `{:e}` on special values, on every power
    /// of ten and its neighbours, and on a million random bit patterns and magnitudes (equal text
    /// in all but a few ties of the 17th digit).
    #[test]
    fn equals_the_standard_formatter() {
        for x in [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            1e-3,
            123.0,
            1e16,
            1e-300,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.1 + 0.2,
            60.0,
            0.001,
            2.2473812e-5,
        ] {
            same(x);
        }
        for e in -320..=308 {
            let p = 10f64.powi(e);
            if p == 0.0 {
                continue;
            }
            same(p);
            same(-p);
            same(f64::from_bits(p.to_bits() + 1));
            same(f64::from_bits(p.to_bits() - 1));
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut differ = 0;
        for _ in 0..500_000 {
            differ += usize::from(!same(f64::from_bits(rng.gen::<u64>())));
            let m: f64 = rng.gen_range(-1.0..1.0);
            differ += usize::from(!same(m * 10f64.powi(rng.gen_range(-12..6))));
        }
        assert!(differ < 1000, "{differ} of 1e6 differ in the last digit");
    }
}
