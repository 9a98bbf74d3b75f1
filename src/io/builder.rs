//! From what a reader parsed to a [`Problem`]: every reader goes through here. Variables are named by file ids
//! and get a slot when first named; factors are stored as they will be solved, with slots as their variable
//! indices. [`Builder::finish`] checks every reference (declared, of the right kind, not a duplicate), gives each
//! kind dense indices in ascending id order, and initialises the variables no line gave a value.

use super::*;
use crate::factors::{MAX_VARS, PoseHint, VarKind, VarList};
use crate::graph::{Origin, Source};
use rustc_hash::FxHashMap;

/// Whether poses and landmarks share one id space (g2o, TORO) or each kind has its own (GTSAM, data sets).
/// Biases always have their own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum IdSpace {
    Shared,
    Separate,
}

/// Which variables may lack a vertex line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Implied {
    /// None, unless the file has no vertex lines at all (then the edges imply them all).
    WhenNoVertices,
    /// Any (GTSAM: poses without `VERTEX2`; the data sets: every landmark).
    Always,
}

/// A place in the input: a source plus the field and tag that named something there.
#[derive(Debug, Clone, Copy)]
pub(crate) struct At {
    pub src: Source,
    pub field: &'static str,
    pub tag: &'static str,
}

impl At {
    /// Line `line` of file `file` (indices of [`Builder::add_file`]).
    pub fn new(file: u32, line: usize, field: &'static str, tag: &'static str) -> Self {
        Self {
            src: Source {
                file,
                line: line as u32,
            },
            field,
            tag,
        }
    }
}

/// One variable as named by the file.
struct Slot {
    id: i64,
    kind: VarKind,
    value: [f64; 3],
    /// The vertex line that declared it, if any.
    declared: Option<At>,
    /// The first line that named it.
    first: At,
}

/// A reference resolved at the end (FIX, truth lines): the variable must exist by then.
struct Pending {
    at: At,
    kind: VarKind,
    id: i64,
    truth: Option<[f64; 3]>,
}

/// The slot of each `(kind, id)` named so far. Files number their vertices densely from 0 or 1, so ids up to
/// a bound that grows with the slots (at most four per slot, and 4096, so that a crafted id cannot make it
/// large) are looked up in a vector per kind: in file order that is a sequential read where a hash table's
/// lookups were the reader's second largest cost (SipHash and cache misses, 10⁶ entries). Other ids go to a
/// hash table.
#[derive(Default)]
struct IdIndex {
    dense: [Vec<u32>; 3],
    sparse: FxHashMap<(VarKind, i64), u32>,
}

impl IdIndex {
    const NONE: u32 = u32::MAX;
    const MIN_DENSE: usize = 4096;

    fn kind(kind: VarKind) -> usize {
        match kind {
            VarKind::Pose => 0,
            VarKind::Landmark => 1,
            VarKind::Bias => 2,
        }
    }

    fn get(&self, kind: VarKind, id: i64) -> Option<u32> {
        let dense = &self.dense[Self::kind(kind)];
        match usize::try_from(id).ok().and_then(|i| dense.get(i)) {
            Some(&k) if k != Self::NONE => Some(k),
            // An id within the vector is never in the table.
            Some(_) => None,
            None => self.sparse.get(&(kind, id)).copied(),
        }
    }

    /// The slot of `(kind, id)`, which becomes `next` if it has none.
    fn get_or_insert(&mut self, kind: VarKind, id: i64, next: u32) -> u32 {
        let bound = (4 * next as usize).max(Self::MIN_DENSE);
        let dense = &mut self.dense[Self::kind(kind)];
        if let Ok(i) = usize::try_from(id)
            && i < bound
        {
            if i >= dense.len() {
                // Ids the table holds move into the vector as it grows over them.
                let old = dense.len();
                dense.resize((i + 1).max(2 * old).min(bound), Self::NONE);
                let sparse = &mut self.sparse;
                for (j, k) in dense.iter_mut().enumerate().skip(old) {
                    if sparse.is_empty() {
                        break;
                    }
                    if let Some(k_old) = sparse.remove(&(kind, j as i64)) {
                        *k = k_old;
                    }
                }
            }
            let k = &mut dense[i];
            if *k == Self::NONE {
                *k = next;
            }
            return *k;
        }
        *self.sparse.entry((kind, id)).or_insert(next)
    }
}

/// Collects what a reader parsed and turns it into a [`Problem`], checking ids and kinds.
pub(crate) struct Builder {
    files: Vec<PathBuf>,
    space: IdSpace,
    implied: Implied,
    /// How error messages name this format's vertex lines, e.g. "VERTEX_SE2 or VERTEX_XY".
    vertex_tags: &'static str,
    slots: Vec<Slot>,
    /// Each named variable's slot.
    index: IdIndex,
    bias_names: HashMap<u32, String>,
    factors: Vec<Factor>,
    sources: Vec<Source>,
    pending: Vec<Pending>,
    has_truth: bool,
    name: Option<String>,
    lab_noise: Option<(LabNoise, usize)>,
    /// Anonymous sightings, their pose a slot ([`Builder::anonymous`]).
    anonymous: Vec<crate::sighting::Sighting>,
    /// `GRAPHSLAM_TRUTH_SIGHTING`: (sighting index, true landmark id, where).
    sighting_truth: Vec<(usize, i64, At)>,
    pub report: ReadReport,
}

impl Builder {
    pub fn new(file: &Path, format: Format, vertex_tags: &'static str) -> Self {
        Self {
            files: vec![file.to_path_buf()],
            space: IdSpace::Shared,
            implied: Implied::WhenNoVertices,
            vertex_tags,
            slots: Vec::new(),
            index: IdIndex::default(),
            bias_names: HashMap::new(),
            factors: Vec::new(),
            sources: Vec::new(),
            pending: Vec::new(),
            has_truth: false,
            name: None,
            lab_noise: None,
            anonymous: Vec::new(),
            sighting_truth: Vec::new(),
            report: ReadReport {
                format,
                ..Default::default()
            },
        }
    }

    /// Separate id spaces per kind, and variables that need no vertex line (GTSAM, the data sets).
    pub fn separate(mut self) -> Self {
        self.space = IdSpace::Separate;
        self.implied = Implied::Always;
        self
    }

    /// [`Problem::name`], when not the first file's stem.
    pub fn named(mut self, name: String) -> Self {
        self.name = Some(name);
        self
    }

    /// Whether variable `(kind, id)` has been named.
    pub fn has(&self, kind: VarKind, id: i64) -> bool {
        self.index.get(kind, id).is_some()
    }

    pub fn is_shared(&self) -> bool {
        self.space == IdSpace::Shared
    }

    /// Another file of a multi-file set; its index goes into [`Source::file`].
    pub fn add_file(&mut self, path: &Path) -> u32 {
        self.files.push(path.to_path_buf());
        (self.files.len() - 1) as u32
    }

    pub fn file(&self, src: Source) -> &Path {
        &self.files[src.file as usize]
    }

    fn error(&self, at: At, message: String) -> ReadError {
        ReadError::new(self.file(at.src), at.src.line as usize, at.field, message)
    }

    /// The slot of `(kind, id)`, created on first use.
    pub fn slot(&mut self, kind: VarKind, id: i64, at: At) -> usize {
        let next = self.slots.len() as u32;
        let k = self.index.get_or_insert(kind, id, next);
        if k == next {
            self.slots.push(Slot {
                id,
                kind,
                value: [0.0; 3],
                declared: None,
                first: at,
            });
        }
        k as usize
    }

    /// The slot of the other kind sharing this id space, if any.
    fn other(&self, kind: VarKind, id: i64) -> Option<&Slot> {
        let other = match (self.space, kind) {
            (IdSpace::Shared, VarKind::Pose) => VarKind::Landmark,
            (IdSpace::Shared, VarKind::Landmark) => VarKind::Pose,
            _ => return None,
        };
        self.index.get(other, id).map(|k| &self.slots[k as usize])
    }

    /// A vertex line: variable `(kind, id)` with its value.
    pub fn vertex(
        &mut self,
        kind: VarKind,
        id: i64,
        value: [f64; 3],
        at: At,
    ) -> Result<usize, ReadError> {
        if let Some(d) = self
            .index
            .get(kind, id)
            .and_then(|k| self.slots[k as usize].declared)
        {
            return Err(self.error(at, self.duplicate(kind, id, d)));
        }
        if let Some(d) = self
            .other(kind, id)
            .and_then(|s| s.declared.map(|d| (s.kind, d)))
        {
            let msg = format!(
                "id {id} is already a {} ({} on line {}): poses and landmarks share one id space",
                d.0.name(),
                d.1.tag,
                d.1.src.line
            );
            return Err(self.error(at, msg));
        }
        let k = self.slot(kind, id, at);
        self.slots[k].declared = Some(at);
        self.slots[k].value = value;
        Ok(k)
    }

    /// A pose with its value (a data set's pose per step).
    pub fn pose(&mut self, id: i64, p: Pose2, at: At) -> Result<usize, ReadError> {
        self.vertex(VarKind::Pose, id, [p.x, p.y, p.theta], at)
    }

    fn duplicate(&self, kind: VarKind, id: i64, d: At) -> String {
        match (self.space, kind) {
            (IdSpace::Shared, VarKind::Pose | VarKind::Landmark) => format!(
                "duplicate id {id}: already declared as a {} by {} on line {}",
                kind.name(),
                d.tag,
                d.src.line
            ),
            _ => format!(
                "duplicate {} id {id}: already declared on line {}",
                kind.name(),
                d.src.line
            ),
        }
    }

    /// A bias variable: its id (own id space), initial value and name.
    pub fn bias(&mut self, id: i64, value: f64, name: String, at: At) -> Result<(), ReadError> {
        let k = self.vertex(VarKind::Bias, id, [value, 0.0, 0.0], at)?;
        self.bias_names.insert(k as u32, name);
        Ok(())
    }

    /// A factor whose variable indices are slots (from [`Builder::slot`]).
    pub fn factor(&mut self, f: Factor, src: Source) {
        self.factors.push(f);
        self.sources.push(src);
    }

    /// An anonymous sighting (no landmark id): `f`'s pose is a slot, its landmark index is unused.
    pub fn anonymous(&mut self, f: Factor, src: Source) {
        self.anonymous.push(crate::sighting::Sighting {
            factor: f,
            source: src,
            truth: None,
        });
    }

    /// The true landmark id of anonymous sighting `index` (0-based, in file order), checked at the end.
    pub fn sighting_truth(&mut self, index: usize, landmark: i64, at: At) {
        self.sighting_truth.push((index, landmark, at));
    }

    /// A true landmark position not tied to a variable (for scoring anonymous sightings).
    pub fn true_landmark(&mut self, id: i64, p: Point2, at: At) -> Result<(), ReadError> {
        if self.report.sightings.true_position(id).is_some() {
            let msg = format!("second true position for landmark {id}");
            return Err(self.error(at, msg));
        }
        self.report.sightings.true_landmarks.push((id, p));
        Ok(())
    }

    /// Map the anonymous sightings' pose slots to dense indices and attach their true ids.
    fn finish_anonymous(&mut self, dense: &[usize]) -> Result<(), ReadError> {
        for s in &mut self.anonymous {
            let vars = s.factor.vars();
            let slot = vars[0].index();
            if self.slots[slot].kind != VarKind::Pose {
                let at = self.slots[slot].first;
                let msg = format!("vertex {} is not a pose", self.slots[slot].id);
                return Err(ReadError::new(
                    &self.files[0],
                    at.src.line as usize,
                    "pose",
                    msg,
                ));
            }
            s.factor.set_vars(&[dense[slot], 0]);
        }
        for &(k, id, at) in &self.sighting_truth {
            let Some(s) = self.anonymous.get_mut(k) else {
                let msg = format!(
                    "sighting {k} does not exist: the file has {} anonymous sightings (numbered from 0)",
                    self.anonymous.len()
                );
                return Err(self.error(at, msg));
            };
            if s.truth.replace(id).is_some() {
                return Err(self.error(at, format!("second truth line for sighting {k}")));
            }
        }
        self.report.sightings.list = std::mem::take(&mut self.anonymous);
        Ok(())
    }

    /// Resolve a pose by id at the end and hold it fixed.
    pub fn fix(&mut self, id: i64, at: At) {
        self.pending.push(Pending {
            at,
            kind: VarKind::Pose,
            id,
            truth: None,
        });
    }

    /// The true value of variable `(kind, id)`, resolved at the end.
    pub fn truth(&mut self, kind: VarKind, id: i64, value: [f64; 3], at: At) {
        self.has_truth = true;
        self.pending.push(Pending {
            at,
            kind,
            id,
            truth: Some(value),
        });
    }

    /// The problem has ground truth even when no variable has a true value.
    pub fn expect_truth(&mut self) {
        self.has_truth = true;
    }

    pub fn lab_noise(&mut self, noise: LabNoise, at: At) -> Result<(), ReadError> {
        if let Some((_, line)) = self.lab_noise {
            let msg = format!("a second {} line (the first is on line {line})", at.tag);
            return Err(self.error(at, msg));
        }
        self.lab_noise = Some((noise, at.src.line as usize));
        Ok(())
    }

    /// Handle a tag the reader does not model: skip and count it, or fail with `message`.
    pub fn unknown(
        &mut self,
        opts: &ReadOptions,
        line: usize,
        tag: &str,
        message: String,
    ) -> Result<(), ReadError> {
        if !opts.skip_unknown {
            return Err(ReadError::new(&self.files[0], line, "tag", message));
        }
        match self.report.skipped.iter_mut().find(|s| s.tag == tag) {
            Some(s) => s.count += 1,
            None => self.report.skipped.push(SkippedTag {
                tag: tag.to_string(),
                count: 1,
                first_line: line,
            }),
        }
        Ok(())
    }

    /// Check every reference, map slots to dense indices, and build the problem (initialising implied
    /// variables).
    pub fn finish(mut self) -> Result<(Problem, ReadReport), ReadError> {
        if self.slots.is_empty() && self.factors.is_empty() {
            return Err(ReadError::new(
                &self.files[0],
                0,
                "",
                "file is empty: no vertices and no edges",
            ));
        }
        let no_vertices = !self
            .slots
            .iter()
            .any(|s| s.declared.is_some() && s.kind != VarKind::Bias);
        self.check_slots(no_vertices)?;
        let (order, dense) = self.dense_indices();
        self.finish_anonymous(&dense)?;
        for f in &mut self.factors {
            let vars: VarList = f.vars();
            let mut idx = [0usize; MAX_VARS];
            for (o, v) in idx.iter_mut().zip(vars) {
                *o = dense[v.index()];
            }
            f.set_vars(&idx[..vars.len()]);
        }
        let (fixed, truth) = self.resolve_pending(&dense, &order)?;
        drop(dense);
        let known = self.known(&order);
        self.report.lab_noise = self.lab_noise.map(|(n, _)| n);
        let mut problem = self.problem(&order, fixed, truth);
        if known.iter().flatten().any(|k| !k) {
            // Only where each variable was first named is still needed (for an error).
            self.index = IdIndex::default();
            let first: Vec<Vec<At>> = order
                .iter()
                .map(|o| o.iter().map(|&k| self.slots[k].first).collect())
                .collect();
            self.slots = Vec::new();
            self.initialize(&mut problem, &known, &first, no_vertices)?;
        }
        Ok((problem, self.report))
    }

    /// Every slot declared where that is required, of one kind per id in a shared space, and placeable.
    fn check_slots(&self, no_vertices: bool) -> Result<(), ReadError> {
        let any_bias = self
            .slots
            .iter()
            .any(|s| s.kind == VarKind::Bias && s.declared.is_some());
        for (k, s) in self.slots.iter().enumerate() {
            if s.declared.is_some() {
                continue;
            }
            if let Some(o) = self.other(s.kind, s.id) {
                // Two references of different kinds: the later one is at fault.
                let o_later = o.declared.is_none()
                    && self.index.get(o.kind, o.id).expect("a slot's own id") as usize > k;
                if !o_later {
                    return Err(self.error(s.first, self.kind_conflict(s, o)));
                }
            }
            let strict = match s.kind {
                VarKind::Bias => any_bias,
                _ => self.implied == Implied::WhenNoVertices && !no_vertices,
            };
            if strict {
                return Err(self.error(s.first, self.undeclared(s)));
            }
        }
        self.check_placeable()
    }

    fn kind_conflict(&self, s: &Slot, o: &Slot) -> String {
        match o.declared {
            Some(d) => format!(
                "vertex {} is a {} ({} on line {}), but field '{}' of {} needs a {}",
                s.id,
                o.kind.name(),
                d.tag,
                d.src.line,
                s.first.field,
                s.first.tag,
                s.kind.name()
            ),
            None => format!(
                "vertex {} is used as a {} on line {} ({}) and as a {} on line {}: poses and landmarks share one \
                 id space",
                s.id,
                o.kind.name(),
                o.first.src.line,
                o.first.tag,
                s.kind.name(),
                s.first.src.line
            ),
        }
    }

    fn undeclared(&self, s: &Slot) -> String {
        match s.kind {
            VarKind::Bias => format!(
                "{} refers to bias {}, which no GRAPHSLAM_BIAS line declares",
                s.first.tag, s.id
            ),
            _ => format!(
                "{} refers to vertex {}, which no {} line declares",
                s.first.tag, s.id, self.vertex_tags
            ),
        }
    }

    /// A pose without a vertex line that no relative pose measurement links and no prior places.
    fn check_placeable(&self) -> Result<(), ReadError> {
        let mut placed = vec![false; self.slots.len()];
        for f in &self.factors {
            match f.pose_hint() {
                PoseHint::Link(i, j) => {
                    placed[i] = true;
                    placed[j] = true;
                }
                PoseHint::Prior(i, _) => placed[i] = true,
                PoseHint::None => {}
            }
        }
        let lonely = self
            .slots
            .iter()
            .enumerate()
            .find(|(k, s)| s.kind == VarKind::Pose && s.declared.is_none() && !placed[*k]);
        match lonely {
            Some((_, s)) => Err(self.error(
                s.first,
                format!(
                    "pose {} has no {} line and no relative pose measurement links it to another pose, so it \
                     cannot be placed",
                    s.id, self.vertex_tags
                ),
            )),
            None => Ok(()),
        }
    }

    /// Slots of each kind in ascending id order (`order[kind]`), and each slot's index within its kind.
    fn dense_indices(&self) -> ([Vec<usize>; 3], Vec<usize>) {
        let mut order: [Vec<usize>; 3] = Default::default();
        for (k, s) in self.slots.iter().enumerate() {
            order[s.kind as usize].push(k);
        }
        let mut dense = vec![0; self.slots.len()];
        for o in &mut order {
            o.sort_by_key(|&k| self.slots[k].id);
            for (i, &k) in o.iter().enumerate() {
                dense[k] = i;
            }
        }
        (order, dense)
    }

    /// The fixed poses and the ground truth, from the FIX and truth references.
    fn resolve_pending(
        &self,
        dense: &[usize],
        order: &[Vec<usize>; 3],
    ) -> Result<(Vec<bool>, Option<GroundTruth>), ReadError> {
        let mut fixed = vec![false; order[0].len()];
        let mut truth = GroundTruth {
            poses: vec![None; order[0].len()],
            landmarks: vec![None; order[1].len()],
        };
        for p in &self.pending {
            let Some(k) = self.index.get(p.kind, p.id) else {
                return Err(self.error(p.at, self.unresolved(p)));
            };
            let (i, v) = (dense[k as usize], p.truth);
            let dup = match (p.kind, v) {
                (_, None) => {
                    fixed[i] = true;
                    false
                }
                (VarKind::Pose, Some(v)) => truth.poses[i]
                    .replace(Pose2::new(v[0], v[1], v[2]))
                    .is_some(),
                (_, Some(v)) => truth.landmarks[i]
                    .replace(Point2::new(v[0], v[1]))
                    .is_some(),
            };
            if dup {
                let msg = format!("second truth line for {} {}", p.kind.name(), p.id);
                return Err(self.error(p.at, msg));
            }
        }
        Ok((fixed, self.has_truth.then_some(truth)))
    }

    fn unresolved(&self, p: &Pending) -> String {
        if let Some(o) = self.other(p.kind, p.id) {
            let (tag, line) = o
                .declared
                .map_or((o.first.tag, o.first.src.line), |d| (d.tag, d.src.line));
            return format!(
                "vertex {} is a {} ({tag} on line {line}), but field '{}' of {} needs a {}",
                p.id,
                o.kind.name(),
                p.at.field,
                p.at.tag,
                p.kind.name()
            );
        }
        if self.slots.iter().all(|s| s.declared.is_none()) {
            format!(
                "{} refers to vertex {}, which no edge of the file implies",
                p.at.tag, p.id
            )
        } else {
            format!(
                "{} refers to vertex {}, which no {} line declares",
                p.at.tag, p.id, self.vertex_tags
            )
        }
    }

    /// Which poses and landmarks have a value from the file.
    fn known(&self, order: &[Vec<usize>; 3]) -> [Vec<bool>; 2] {
        let known = |o: &Vec<usize>| {
            o.iter()
                .map(|&k| self.slots[k].declared.is_some())
                .collect::<Vec<bool>>()
        };
        [known(&order[0]), known(&order[1])]
    }

    fn problem(
        &mut self,
        order: &[Vec<usize>; 3],
        fixed: Vec<bool>,
        truth: Option<GroundTruth>,
    ) -> Problem {
        let slots = &self.slots;
        let ids = |o: &Vec<usize>| o.iter().map(|&k| slots[k].id).collect::<Vec<i64>>();
        let at = |o: &Vec<usize>| {
            o.iter()
                .map(|&k| slots[k].declared.unwrap_or(slots[k].first).src)
                .collect::<Vec<Source>>()
        };
        let initial = Values {
            poses: order[0]
                .iter()
                .map(|&k| {
                    let v = slots[k].value;
                    Pose2::new(v[0], v[1], v[2])
                })
                .collect(),
            landmarks: order[1]
                .iter()
                .map(|&k| Point2::new(slots[k].value[0], slots[k].value[1]))
                .collect(),
            biases: order[2].iter().map(|&k| self.bias_start(k)).collect(),
        };
        let bias_names = order[2]
            .iter()
            .map(|&k| self.bias_names.remove(&(k as u32)).unwrap_or_default())
            .collect();
        Problem {
            pose_times: Vec::new(),
            name: self
                .name
                .take()
                .unwrap_or_else(|| super::file_stem(&self.files[0])),
            origin: Origin {
                files: self.files.clone(),
                factors: take_exact(&mut self.sources),
                poses: at(&order[0]),
                landmarks: at(&order[1]),
            },
            initial,
            pose_ids: ids(&order[0]),
            landmark_ids: ids(&order[1]),
            bias_names,
            fixed,
            factors: take_exact(&mut self.factors),
            truth,
        }
    }

    /// A declared bias starts at its value; an implied offset at 0, an implied scale at 1.
    fn bias_start(&self, k: usize) -> f64 {
        let s = &self.slots[k];
        match s.declared {
            Some(_) => s.value[0],
            None if s.first.field == "scale" => 1.0,
            None => 0.0,
        }
    }

    /// Initial values for the variables no line gave, its failure citing the line that first named the
    /// variable at fault.
    fn initialize(
        &mut self,
        problem: &mut Problem,
        known: &[Vec<bool>; 2],
        first: &[Vec<At>],
        no_vertices: bool,
    ) -> Result<(), ReadError> {
        if no_vertices {
            self.report.implied_vertices = true;
        } else if self.implied == Implied::Always {
            let missing = known[0].iter().filter(|k| !**k).count();
            if missing > 0 {
                self.report.notes.push(format!(
                    "{missing} pose(s) have no {} line: initialised by composing the edges from the others",
                    self.vertex_tags
                ));
            }
        }
        crate::init::initialize_missing(problem, &known[0], &known[1]).map_err(|e| {
            let at = e.var().map(|v| first[v.kind() as usize][v.index()]);
            let prefix = if no_vertices {
                "the file has no vertex lines, so initial values come from its edges, but "
            } else {
                "initial values: "
            };
            let msg = format!("{prefix}{e}");
            match at {
                Some(at) => self.error(at, msg),
                None => ReadError::new(&self.files[0], 0, "", msg),
            }
        })
    }
}

/// The vector, its spare capacity returned: a read problem holds its factors for the whole solve, and a
/// vector grown by doubling holds up to twice what it uses (shrinking a large allocation moves no data).
fn take_exact<T>(v: &mut Vec<T>) -> Vec<T> {
    let mut v = std::mem::take(v);
    v.shrink_to_fit();
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The index answers as a hash map of every `(kind, id)` inserted would, whatever the ids: dense
        /// from 0, shuffled, negative, huge, or small ones met after large ones (which move from the table
        /// into the vector as it grows over them).
        #[test]
        fn id_index_is_a_map(ops in proptest::collection::vec(
            (0usize..3, prop_oneof![0i64..50, 0i64..20_000, -5i64..5, Just(i64::MAX), Just(i64::MIN)]),
            0..400,
        )) {
            let kinds = [VarKind::Pose, VarKind::Landmark, VarKind::Bias];
            let mut index = IdIndex::default();
            let mut reference = std::collections::HashMap::new();
            for (n, &(k, id)) in ops.iter().enumerate() {
                let kind = kinds[k];
                prop_assert_eq!(index.get(kind, id), reference.get(&(kind, id)).copied());
                let next = reference.len() as u32;
                let want = *reference.entry((kind, id)).or_insert(next);
                prop_assert_eq!(index.get_or_insert(kind, id, next), want, "op {}", n);
            }
            for (&(kind, id), &k) in &reference {
                prop_assert_eq!(index.get(kind, id), Some(k));
            }
        }
    }
}
