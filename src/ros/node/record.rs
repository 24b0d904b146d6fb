//! The node's own bag (`record`): what it publishes (cloud, state, TF,
//! wrenches, tool states) and the tool poses it accepts, written by a
//! thread of its own. The threads that publish serialise and hand over; the
//! simulation thread never waits on the disk. A full queue drops the
//! message (counted); a file that reaches `record_max_size_mb` is closed and
//! the next one opened (`run.mcap`, `run_1.mcap`, `run_2.mcap`, …).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;

use ros2_interfaces_jazzy_serde::builtin_interfaces::msg::Time;
use serde::Serialize;

use super::super::bag::{BagWriter, Topics, MESSAGE_OVERHEAD};
use super::cdr_le;

/// Messages the recorder may fall behind by: about two seconds of the
/// default scene's wrenches and states at dt = 1 ms.
const QUEUE: usize = 4096;

/// One message for the bag.
struct Item {
    topic: String,
    ty: &'static str,
    stamp_ns: u64,
    cdr: Vec<u8>,
}

/// The sending end, one clone per publishing thread.
#[derive(Clone)]
pub(crate) struct RecordTx {
    tx: SyncSender<Item>,
    dropped: Arc<AtomicU64>,
}

fn ns_of(t: &Time) -> u64 {
    (t.sec.max(0) as u64) * 1_000_000_000 + t.nanosec as u64
}

impl RecordTx {
    /// Hands `msg` (ROS type `ty`, on `topic`, logged at `stamp`) to the
    /// recorder; a full queue drops it, counted.
    pub fn send<T: Serialize>(&self, topic: &str, ty: &'static str, stamp: &Time, msg: &T) {
        let item = Item {
            topic: topic.to_string(),
            ty,
            stamp_ns: ns_of(stamp),
            cdr: cdr_le(msg),
        };
        match self.tx.try_send(item) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Messages dropped so far because the recorder was behind.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A recording as the publishing threads see it.
#[derive(Clone)]
pub(crate) struct Recording {
    pub tx: RecordTx,
    pub topics: Arc<Topics>,
}

/// What a recording wrote.
#[derive(Debug, Clone, Default)]
pub(crate) struct RecordStats {
    pub files: Vec<PathBuf>,
    pub messages: u64,
    pub dropped: u64,
    /// The first write error, after which the recording stopped.
    pub error: Option<String>,
}

/// The k-th file of a recording at `base`: `base` itself, then
/// `<stem>_<k>.<ext>` beside it.
pub(crate) fn split_path(base: &Path, k: usize) -> PathBuf {
    if k == 0 {
        return base.to_path_buf();
    }
    let stem = base
        .file_stem()
        .map_or_else(|| "record".into(), |s| s.to_string_lossy().into_owned());
    let name = match base.extension() {
        Some(e) => format!("{stem}_{k}.{}", e.to_string_lossy()),
        None => format!("{stem}_{k}"),
    };
    base.with_file_name(name)
}

/// Opens the first file (a bad path fails here, at start-up) and starts
/// the writer thread. The thread ends when every [`RecordTx`] is gone.
pub(crate) fn spawn(
    base: &Path,
    max_bytes: u64,
) -> anyhow::Result<(RecordTx, JoinHandle<RecordStats>)> {
    let first = BagWriter::create(base)?;
    let (tx, rx) = mpsc::sync_channel(QUEUE);
    let dropped = Arc::new(AtomicU64::new(0));
    let base = base.to_path_buf();
    let d = dropped.clone();
    let h = std::thread::Builder::new()
        .name("sph_record".into())
        .spawn(move || {
            let mut st = write_all(first, &base, max_bytes, rx);
            st.dropped = d.load(Ordering::Relaxed);
            st
        })?;
    Ok((RecordTx { tx, dropped }, h))
}

fn write_all(first: BagWriter, base: &Path, max_bytes: u64, rx: Receiver<Item>) -> RecordStats {
    let mut st = RecordStats {
        files: vec![base.to_path_buf()],
        ..RecordStats::default()
    };
    let mut bag = Some(first);
    for item in rx {
        let Some(b) = bag.as_mut() else {
            // stopped after an error: drain so that senders never block
            continue;
        };
        if b.messages() > 0 && b.bytes() + item.cdr.len() as u64 + MESSAGE_OVERHEAD > max_bytes {
            let next = split_path(base, st.files.len());
            let done = bag.take().map(|b| b.finish());
            match (done, BagWriter::create(&next)) {
                (Some(Ok(n)), Ok(w)) => {
                    st.messages += n;
                    st.files.push(next);
                    bag = Some(w);
                }
                (Some(Err(e)), _) | (_, Err(e)) => {
                    st.error = Some(format!("{e:#}"));
                    continue;
                }
                (None, _) => continue,
            }
        }
        let Some(b) = bag.as_mut() else { continue };
        if let Err(e) = b.write_cdr(&item.topic, item.ty, item.stamp_ns, &item.cdr) {
            st.error = Some(format!("{e:#}"));
            bag = None;
        }
    }
    if let Some(b) = bag {
        match b.finish() {
            Ok(n) => st.messages += n,
            Err(e) => st.error = Some(format!("{e:#}")),
        }
    }
    st
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::FluidState;

    #[test]
    fn split_files_are_named_beside_the_first() {
        let b = Path::new("/tmp/x/run.mcap");
        assert_eq!(split_path(b, 0), b);
        assert_eq!(split_path(b, 2), Path::new("/tmp/x/run_2.mcap"));
        assert_eq!(split_path(Path::new("bag"), 1), Path::new("bag_1"));
    }

    /// 1000 states of 120 bytes with a 10 kB cap: the recording splits into
    /// files whose messages take at most the cap and loses nothing; each
    /// file is the cap plus the fixed part an empty bag has.
    #[test]
    fn a_recording_rotates_at_its_cap_and_keeps_every_message() {
        let dir = std::env::temp_dir().join(format!("sph_rec_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let empty = dir.join("empty.mcap");
        BagWriter::create(&empty).unwrap().finish().unwrap();
        let fixed = std::fs::metadata(&empty).unwrap().len();
        let base = dir.join("r.mcap");
        let (tx, h) = spawn(&base, 10_000).unwrap();
        for k in 0..1000u32 {
            let stamp = Time { sec: 1, nanosec: k };
            let mut m = FluidState::default();
            m.header.stamp = stamp.clone();
            m.count = k;
            // the queue (4096) holds all 1000: nothing drops
            tx.send("/s", "adaptive_sph/msg/FluidState", &stamp, &m);
        }
        assert_eq!(tx.dropped(), 0);
        drop(tx);
        let st = h.join().unwrap();
        assert!(st.error.is_none(), "{:?}", st.error);
        assert_eq!(st.messages, 1000);
        // 1000 × (120 + 47) bytes in files of 10 kB: 17 files
        assert!(st.files.len() >= 15, "{:?}", st.files);
        for f in &st.files {
            let len = std::fs::metadata(f).unwrap().len();
            // the cap, the fixed part, and the one channel record and chunk
            // records an empty bag lacks (under 200 bytes)
            assert!(
                len <= 10_000 + fixed + 200,
                "{} is {len} bytes, fixed {fixed}",
                f.display()
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
