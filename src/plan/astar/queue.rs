//! The open lists: a 4-ary heap with a hand-off of the next node, and a bucket queue
//! for searches whose f never decreases. Both pop the lowest f, then the highest g, then
//! the lowest index.

/// A heap entry as one 128-bit key, so that the smallest key is the lowest f, then the
/// highest g, then the lowest index: f (fixed point) on top, then `!(g >> 16)` (g at
/// 2^-16 cell precision, saturated at 32 bits), then the padded cell index.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord)]
pub(super) struct Entry(u128);

impl Entry {
    #[inline]
    pub(super) fn new(f: u64, g: u64, index: u32) -> Self {
        let g_key = (g >> 16).min(u64::from(u32::MAX)) as u32;
        Self((u128::from(f) << 64) | (u128::from(!g_key) << 32) | u128::from(index))
    }
    #[inline]
    pub(super) fn index(self) -> usize {
        (self.0 & 0xFFFF_FFFF) as usize
    }
    #[inline]
    pub(super) fn f(self) -> u64 {
        (self.0 >> 64) as u64
    }
    /// The same entry with f raised to at least `floor`.
    #[inline]
    pub(super) fn with_f_at_least(self, floor: u64) -> Self {
        if self.f() >= floor {
            self
        } else {
            Self((u128::from(floor) << 64) | (self.0 & u128::from(u64::MAX)))
        }
    }
}

/// A 4-ary min-heap of entries: half the depth of a binary heap, and the four children
/// of a node share one or two cache lines, which is what a large open list pays for.
#[derive(Debug, Default)]
pub(super) struct OpenList {
    pub(super) data: Vec<Entry>,
}

impl OpenList {
    #[inline]
    pub(super) fn clear(&mut self) {
        self.data.clear();
    }

    #[inline]
    pub(super) fn peek(&self) -> Option<Entry> {
        self.data.first().copied()
    }

    #[inline]
    pub(super) fn push(&mut self, entry: Entry) {
        let mut i = self.data.len();
        self.data.push(entry);
        while i > 0 {
            let parent = (i - 1) / 4;
            if self.data[parent] <= entry {
                break;
            }
            self.data[i] = self.data[parent];
            i = parent;
        }
        self.data[i] = entry;
    }

    /// Takes out the smallest entry. The hole left at the root moves down along the
    /// smaller children, and the last entry fills it where it fits. A node with all four
    /// children (nearly every one above the bottom row) takes them as one 4-element array,
    /// so the loop has no bounds checks, and compares the raw keys.
    #[inline]
    pub(super) fn pop(&mut self) -> Option<Entry> {
        let last = self.data.pop()?;
        let data = &mut self.data[..];
        let n = data.len();
        let Some(&top) = data.first() else { return Some(last) };
        let mut i = 0;
        loop {
            let first = 4 * i + 1;
            let best = if let Some(kids) = data.get(first..first + 4) {
                let kids: &[Entry; 4] = kids.try_into().expect("four children");
                let low = if kids[1].0 < kids[0].0 { 1 } else { 0 };
                let high = if kids[3].0 < kids[2].0 { 3 } else { 2 };
                first + if kids[high].0 < kids[low].0 { high } else { low }
            } else if first < n {
                (first + 1..n).fold(first, |best, c| if data[c].0 < data[best].0 { c } else { best })
            } else {
                break;
            };
            if data[best].0 >= last.0 {
                break;
            }
            data[i] = data[best];
            i = best;
        }
        data[i] = last;
        Some(top)
    }
}

/// The open list as the inner loop sees it: entries go in during an expansion, and
/// the best one comes out. Both implementations pop the lowest f, then the highest g
/// (at 2^-16 cell precision), then the lowest index.
pub(super) trait OpenQueue {
    /// Empties the queue and puts the start entry in.
    fn reset(&mut self, start: Entry);
    /// Adds a successor of the node being expanded.
    fn push(&mut self, entry: Entry);
    /// Called once after each expansion's pushes.
    fn end_expansion(&mut self);
    /// Takes out the best entry.
    fn pop(&mut self) -> Option<Entry>;
}

/// The 4-ary heap plus a direct hand-off of the node to expand next when a successor
/// beats the whole open list: taking it directly saves a push and a pop and gives
/// exactly the order the heap would. Any key order works, so the improved search (whose
/// dynamic weight makes f non-monotone) uses this one.
#[derive(Debug, Default)]
pub(super) struct HandOffHeap {
    pub(super) heap: OpenList,
    queued: Option<Entry>,
}

impl OpenQueue for HandOffHeap {
    #[inline]
    fn reset(&mut self, start: Entry) {
        self.heap.clear();
        self.queued = Some(start);
    }

    #[inline(always)]
    fn push(&mut self, entry: Entry) {
        match self.queued {
            Some(best) if best <= entry => self.heap.push(entry),
            Some(best) => {
                self.heap.push(best);
                self.queued = Some(entry);
            }
            None => self.queued = Some(entry),
        }
    }

    #[inline(always)]
    fn end_expansion(&mut self) {
        if let Some(best) = self.queued {
            if self.heap.peek().is_some_and(|top| top < best) {
                self.heap.push(best);
                self.queued = None;
            }
        }
    }

    #[inline]
    fn pop(&mut self) -> Option<Entry> {
        self.queued.take().or_else(|| self.heap.pop())
    }
}

/// Sorts worst first, so that the best ends on top of a stack: insertion sort for the
/// few entries a tie usually has.
#[inline]
pub(super) fn sort_worst_first(entries: &mut [Entry]) {
    if entries.len() > 16 {
        entries.sort_unstable_by(|a, b| b.cmp(a));
        return;
    }
    for k in 1..entries.len() {
        let entry = entries[k];
        let mut m = k;
        while m > 0 && entries[m - 1] < entry {
            entries[m] = entries[m - 1];
            m -= 1;
        }
        entries[m] = entry;
    }
}

/// log2 of the f range of one [`BucketQueue`] bucket, in fixed-point units: 1/64 cell.
pub(super) const BUCKET_SHIFT: u32 = 26;
/// Buckets in the ring: 4 cells of f, more than the 2 sqrt 2 by which a successor's f
/// can exceed its parent's (a move changes a consistent h by at most its cost).
pub(super) const BUCKETS: usize = 256;

/// A bucket queue on f for searches whose f never decreases along a move (A* with a
/// consistent heuristic and no dynamic weight): a ring of buckets 1/64 cell of f wide,
/// and `current`, the bucket being drained, as a stack sorted so that its top is the
/// best entry (lowest f, then highest g, then lowest index). Each entry is put into a
/// bucket once; a bucket is sorted once, when it becomes current. A successor with the
/// f of the node just popped goes on top (sorted among that expansion's successors)
/// without a search: its g is higher than every entry left with that f, because its
/// parent was the best of them and a move costs at least one cell. A successor with a
/// higher f in the current bucket (two f within 1/64 cell: rare) is inserted in order.
/// So the pop order is exactly the 4-ary heap's (up to g saturating at 65 536 cells).
/// All three heuristics are consistent, exactly in fixed point for Chebyshev and octile,
/// and for the rounded-down Euclidean up to the rounding of one `f64` product; a key
/// below the last popped f is raised to it.
#[derive(Debug, Default)]
pub(super) struct BucketQueue {
    current: Vec<Entry>,
    ring: Vec<Vec<Entry>>,
    /// Bit b set when ring bucket b is not empty.
    occupied: [u64; BUCKETS / 64],
    /// f >> BUCKET_SHIFT of `current` (not wrapped).
    current_key: u64,
    /// f of the last popped entry.
    last: u64,
    /// `current.len()` after the last pop: the successors pushed since sit above it.
    mark: usize,
}

impl BucketQueue {
    /// The first occupied ring bucket at or after `from`, circularly.
    #[inline]
    pub(super) fn next_occupied(&self, from: usize) -> Option<usize> {
        let words = BUCKETS / 64;
        for step in 0..=words {
            let w = (from / 64 + step) % words;
            let mut bits = self.occupied[w];
            if step == 0 {
                bits &= u64::MAX << (from % 64);
            }
            if bits != 0 {
                return Some(w * 64 + bits.trailing_zeros() as usize);
            }
        }
        None
    }
}

impl OpenQueue for BucketQueue {
    fn reset(&mut self, start: Entry) {
        if self.ring.is_empty() {
            self.ring = (0..BUCKETS).map(|_| Vec::with_capacity(64)).collect();
            self.current.reserve(1024);
        }
        for w in 0..BUCKETS / 64 {
            while self.occupied[w] != 0 {
                self.ring[w * 64 + self.occupied[w].trailing_zeros() as usize].clear();
                self.occupied[w] &= self.occupied[w] - 1;
            }
        }
        self.current.clear();
        self.current.push(start);
        self.last = start.f();
        self.current_key = start.f() >> BUCKET_SHIFT;
        self.mark = 0;
    }

    #[inline]
    fn push(&mut self, entry: Entry) {
        let entry = entry.with_f_at_least(self.last);
        let f = entry.f();
        let key = f >> BUCKET_SHIFT;
        if key != self.current_key {
            let b = (key as usize) % BUCKETS;
            self.ring[b].push(entry);
            self.occupied[b / 64] |= 1 << (b % 64);
        } else if f == self.last {
            self.current.push(entry);
        } else {
            // Below this expansion's successors (all with f == last, so better), in order.
            let at = self.current[..self.mark].partition_point(|e| *e > entry);
            self.current.insert(at, entry);
            self.mark += 1;
        }
    }

    #[inline]
    fn end_expansion(&mut self) {
        let mark = self.mark;
        if self.current.len() > mark + 1 {
            sort_worst_first(&mut self.current[mark..]);
        }
    }

    #[inline]
    fn pop(&mut self) -> Option<Entry> {
        if self.current.is_empty() {
            let from = (self.current_key as usize + 1) % BUCKETS;
            let b = self.next_occupied(from)?;
            self.current_key += 1 + ((b + BUCKETS - from) % BUCKETS) as u64;
            self.occupied[b / 64] &= !(1 << (b % 64));
            std::mem::swap(&mut self.current, &mut self.ring[b]);
            sort_worst_first(&mut self.current);
        }
        let top = self.current.pop()?;
        self.last = top.f();
        self.mark = self.current.len();
        Some(top)
    }
}
