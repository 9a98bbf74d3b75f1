//! From records to a [`Problem`]: vertex declarations and edges keyed by file ids, checked (duplicates,
//! undeclared ids, kinds), mapped to dense indices in ascending id order, and missing vertices initialised.

use super::*;

/// The kind of a vertex.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum VertexKind {
    Pose,
    Landmark,
}

impl VertexKind {
    fn name(self) -> &'static str {
        match self {
            VertexKind::Pose => "pose",
            VertexKind::Landmark => "landmark",
        }
    }
}

/// A vertex id named by an edge, with the field that named it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EndRef {
    pub id: i64,
    pub field: &'static str,
}

/// A measurement as read, before ids are mapped to indices.
#[derive(Debug, Clone)]
pub(crate) enum Measurement {
    Between(Pose2),
    Point(Point2),
    PosePrior(Pose2),
    LandmarkPrior(Point2),
    Odometry(Control),
    RangeBearing {
        range: f64,
        bearing: f64,
    },
    Gps(Point2),
    Compass(f64),
    Gyro {
        rate: f64,
        dt: f64,
    },
    /// A range, with the offset and scale variables it includes if any.
    Range {
        range: f64,
        bias: Option<EndRef>,
        scale: Option<EndRef>,
    },
    Bearing(f64),
}

impl Measurement {
    /// The kinds of the first and (for binary factors) second vertex.
    fn kinds(&self) -> (VertexKind, Option<VertexKind>) {
        use VertexKind::*;
        match self {
            Measurement::Between(_) | Measurement::Odometry(_) | Measurement::Gyro { .. } => {
                (Pose, Some(Pose))
            }
            Measurement::Point(_)
            | Measurement::RangeBearing { .. }
            | Measurement::Range { .. }
            | Measurement::Bearing(_) => (Pose, Some(Landmark)),
            Measurement::PosePrior(_) | Measurement::Gps(_) | Measurement::Compass(_) => {
                (Pose, None)
            }
            Measurement::LandmarkPrior(_) => (Landmark, None),
        }
    }
}

struct RawEdge {
    line: usize,
    tag: String,
    a: EndRef,
    b: Option<EndRef>,
    m: Measurement,
    info: Information,
}

struct Decl {
    kind: VertexKind,
    line: usize,
    tag: String,
}

/// Collects what a reader parsed and turns it into a [`Problem`], checking ids and kinds.
pub(crate) struct Builder<'a> {
    file: &'a Path,
    /// How error messages name this format's vertex lines, e.g. "VERTEX_SE2 or VERTEX_XY".
    vertex_tags: &'static str,
    decls: HashMap<i64, Decl>,
    poses: Vec<(i64, Pose2)>,
    landmarks: Vec<(i64, Point2)>,
    edges: Vec<RawEdge>,
    fix: Vec<(usize, EndRef)>,
    truth_poses: Vec<(usize, EndRef, Pose2)>,
    truth_landmarks: Vec<(usize, EndRef, Point2)>,
    lab_noise: Option<LabNoise>,
    lab_noise_line: usize,
    /// Sensor biases: their own id space, declared by `GRAPHSLAM_BIAS` (id → line).
    bias_decls: HashMap<i64, usize>,
    biases: Vec<(i64, f64, String)>,
    pub report: ReadReport,
}

impl<'a> Builder<'a> {
    pub fn new(file: &'a Path, format: Format, vertex_tags: &'static str) -> Self {
        Self {
            file,
            vertex_tags,
            decls: HashMap::new(),
            poses: Vec::new(),
            landmarks: Vec::new(),
            edges: Vec::new(),
            fix: Vec::new(),
            truth_poses: Vec::new(),
            truth_landmarks: Vec::new(),
            lab_noise: None,
            lab_noise_line: 0,
            bias_decls: HashMap::new(),
            biases: Vec::new(),
            report: ReadReport {
                format,
                ..Default::default()
            },
        }
    }

    fn declare(
        &mut self,
        rec: &Record,
        field: &str,
        id: i64,
        kind: VertexKind,
    ) -> Result<(), ReadError> {
        if let Some(d) = self.decls.get(&id) {
            let msg = if d.kind == kind {
                format!(
                    "duplicate id {id}: already declared as a {} by {} on line {}",
                    d.kind.name(),
                    d.tag,
                    d.line
                )
            } else {
                format!(
                    "id {id} is already a {} ({} on line {}): poses and landmarks share one id space",
                    d.kind.name(),
                    d.tag,
                    d.line
                )
            };
            return Err(rec.err(field, msg));
        }
        self.decls.insert(
            id,
            Decl {
                kind,
                line: rec.line,
                tag: rec.tag.to_string(),
            },
        );
        Ok(())
    }

    pub fn pose_vertex(
        &mut self,
        rec: &Record,
        id_field: usize,
        pose: Pose2,
    ) -> Result<(), ReadError> {
        let id = rec.id(id_field)?;
        self.declare(rec, rec.names[id_field], id, VertexKind::Pose)?;
        self.poses.push((id, pose));
        Ok(())
    }

    pub fn landmark_vertex(
        &mut self,
        rec: &Record,
        id_field: usize,
        p: Point2,
    ) -> Result<(), ReadError> {
        let id = rec.id(id_field)?;
        self.declare(rec, rec.names[id_field], id, VertexKind::Landmark)?;
        self.landmarks.push((id, p));
        Ok(())
    }

    pub fn edge(
        &mut self,
        rec: &Record,
        a: EndRef,
        b: Option<EndRef>,
        m: Measurement,
        info: Information,
    ) -> Result<(), ReadError> {
        if let Some(b) = b
            && b.id == a.id
        {
            return Err(rec.err(b.field, format!("edge from vertex {} to itself", a.id)));
        }
        self.edges.push(RawEdge {
            line: rec.line,
            tag: rec.tag.to_string(),
            a,
            b,
            m,
            info,
        });
        Ok(())
    }

    /// A sensor bias variable: its id (own id space), initial value and name.
    pub fn bias(
        &mut self,
        rec: &Record,
        e: EndRef,
        value: f64,
        name: String,
    ) -> Result<(), ReadError> {
        if let Some(line) = self.bias_decls.insert(e.id, rec.line) {
            return Err(rec.err(
                e.field,
                format!(
                    "duplicate bias id {}: already declared on line {line}",
                    e.id
                ),
            ));
        }
        self.biases.push((e.id, value, name));
        Ok(())
    }

    pub fn fix(&mut self, rec: &Record, e: EndRef) {
        self.fix.push((rec.line, e));
    }

    pub fn truth_pose(&mut self, rec: &Record, e: EndRef, p: Pose2) {
        self.truth_poses.push((rec.line, e, p));
    }

    pub fn truth_landmark(&mut self, rec: &Record, e: EndRef, p: Point2) {
        self.truth_landmarks.push((rec.line, e, p));
    }

    pub fn lab_noise(&mut self, rec: &Record, noise: LabNoise) -> Result<(), ReadError> {
        if self.lab_noise.is_some() {
            return Err(rec.err(
                "tag",
                format!(
                    "a second {} line (the first is on line {})",
                    rec.tag, self.lab_noise_line
                ),
            ));
        }
        self.lab_noise = Some(noise);
        self.lab_noise_line = rec.line;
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
            return Err(ReadError::new(self.file, line, "tag", message));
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

    /// Map ids to indices, check every reference, and build the problem (initialising implied vertices).
    pub fn finish(mut self) -> Result<(Problem, ReadReport), ReadError> {
        let file = self.file;
        if self.decls.is_empty() && self.edges.is_empty() {
            return Err(ReadError::new(
                file,
                0,
                "",
                "file is empty: no vertices and no edges",
            ));
        }
        let implied = self.decls.is_empty();
        if implied {
            self.imply_vertices()?;
        }
        let implied_biases = self.bias_decls.is_empty();
        if implied_biases {
            for e in &self.edges {
                if let Measurement::Range { bias, scale, .. } = &e.m {
                    // An implied offset starts at 0, an implied scale at 1.
                    for (r, start) in [(bias, 0.0), (scale, 1.0)] {
                        if let Some(r) = r
                            && self.bias_decls.insert(r.id, e.line).is_none()
                        {
                            self.biases.push((r.id, start, String::new()));
                        }
                    }
                }
            }
        }
        self.poses.sort_by_key(|(id, _)| *id);
        self.landmarks.sort_by_key(|(id, _)| *id);
        self.biases.sort_by_key(|(id, _, _)| *id);
        let bias_index: HashMap<i64, usize> = self
            .biases
            .iter()
            .enumerate()
            .map(|(k, (id, _, _))| (*id, k))
            .collect();
        let pose_index: HashMap<i64, usize> = self
            .poses
            .iter()
            .enumerate()
            .map(|(i, (id, _))| (*id, i))
            .collect();
        let lm_index: HashMap<i64, usize> = self
            .landmarks
            .iter()
            .enumerate()
            .map(|(i, (id, _))| (*id, i))
            .collect();

        // Resolve one reference to an index of the wanted kind, or say precisely what is wrong with it.
        let resolve =
            |line: usize, tag: &str, e: EndRef, want: VertexKind| -> Result<usize, ReadError> {
                let (own, other) = match want {
                    VertexKind::Pose => (&pose_index, &lm_index),
                    VertexKind::Landmark => (&lm_index, &pose_index),
                };
                if let Some(&i) = own.get(&e.id) {
                    return Ok(i);
                }
                let msg = if other.contains_key(&e.id) {
                    let d = &self.decls[&e.id];
                    format!(
                        "vertex {} is a {} ({} on line {}), but field '{}' of {tag} needs a {}",
                        e.id,
                        d.kind.name(),
                        d.tag,
                        d.line,
                        e.field,
                        want.name()
                    )
                } else if implied {
                    format!(
                        "{tag} refers to vertex {}, which no edge of the file implies",
                        e.id
                    )
                } else {
                    format!(
                        "{tag} refers to vertex {}, which no {} line declares",
                        e.id, self.vertex_tags
                    )
                };
                Err(ReadError::new(file, line, e.field, msg))
            };

        let mut factors = Vec::with_capacity(self.edges.len());
        for e in &self.edges {
            let (ka, kb) = e.m.kinds();
            let a = resolve(e.line, &e.tag, e.a, ka)?;
            let b = match (e.b, kb) {
                (Some(r), Some(k)) => resolve(e.line, &e.tag, r, k)?,
                _ => a,
            };
            let information = e.info;
            factors.push(match &e.m {
                Measurement::Between(z) => Factor::Between(BetweenFactor {
                    i: a,
                    j: b,
                    measurement: *z,
                    information,
                }),
                Measurement::Point(z) => Factor::Point(PointFactor {
                    pose: a,
                    landmark: b,
                    measurement: *z,
                    information,
                }),
                Measurement::PosePrior(z) => Factor::PosePrior(PosePriorFactor {
                    pose: a,
                    measurement: *z,
                    information,
                }),
                Measurement::LandmarkPrior(z) => Factor::LandmarkPrior(LandmarkPriorFactor {
                    landmark: a,
                    measurement: *z,
                    information,
                }),
                Measurement::Odometry(u) => Factor::Odometry(OdometryFactor {
                    i: a,
                    j: b,
                    control: *u,
                    information,
                }),
                Measurement::RangeBearing { range, bearing } => {
                    Factor::RangeBearing(RangeBearingFactor {
                        pose: a,
                        landmark: b,
                        range: *range,
                        bearing: *bearing,
                        information,
                    })
                }
                Measurement::Gps(z) => Factor::Gps(GpsFactor {
                    pose: a,
                    measurement: *z,
                    information,
                }),
                Measurement::Compass(z) => Factor::Compass(CompassFactor {
                    pose: a,
                    measurement: *z,
                    information,
                }),
                Measurement::Gyro { rate, dt } => Factor::Gyro(GyroFactor {
                    i: a,
                    j: b,
                    rate: *rate,
                    dt: *dt,
                    information,
                }),
                Measurement::Range { range, bias, scale } => {
                    let resolve = |r: &Option<EndRef>| -> Result<Option<usize>, ReadError> {
                        let Some(r) = r else { return Ok(None) };
                        match bias_index.get(&r.id) {
                            Some(&k) => Ok(Some(k)),
                            None => Err(ReadError::new(
                                file,
                                e.line,
                                r.field,
                                format!(
                                    "{} refers to bias {}, which no GRAPHSLAM_BIAS line declares",
                                    e.tag, r.id
                                ),
                            )),
                        }
                    };
                    Factor::Range(RangeFactor {
                        pose: a,
                        landmark: b,
                        bias: resolve(bias)?,
                        scale: resolve(scale)?,
                        range: *range,
                        information,
                    })
                }
                Measurement::Bearing(z) => Factor::Bearing(BearingFactor {
                    pose: a,
                    landmark: b,
                    bearing: *z,
                    information,
                }),
            });
        }

        let mut fixed = vec![false; self.poses.len()];
        for (line, e) in &self.fix {
            fixed[resolve(*line, "FIX", *e, VertexKind::Pose)?] = true;
        }

        let truth = if self.truth_poses.is_empty() && self.truth_landmarks.is_empty() {
            None
        } else {
            let mut t = GroundTruth {
                poses: vec![None; self.poses.len()],
                landmarks: vec![None; self.landmarks.len()],
            };
            for (line, e, p) in &self.truth_poses {
                let i = resolve(*line, "GRAPHSLAM_TRUTH_SE2", *e, VertexKind::Pose)?;
                if t.poses[i].replace(*p).is_some() {
                    return Err(ReadError::new(
                        file,
                        *line,
                        e.field,
                        format!("second truth line for pose {}", e.id),
                    ));
                }
            }
            for (line, e, p) in &self.truth_landmarks {
                let j = resolve(*line, "GRAPHSLAM_TRUTH_XY", *e, VertexKind::Landmark)?;
                if t.landmarks[j].replace(*p).is_some() {
                    return Err(ReadError::new(
                        file,
                        *line,
                        e.field,
                        format!("second truth line for landmark {}", e.id),
                    ));
                }
            }
            Some(t)
        };

        let name = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut problem = Problem {
            name,
            initial: Values {
                poses: self.poses.iter().map(|(_, p)| *p).collect(),
                landmarks: self.landmarks.iter().map(|(_, p)| *p).collect(),
                biases: self.biases.iter().map(|(_, b, _)| *b).collect(),
            },
            pose_ids: self.poses.iter().map(|(id, _)| *id).collect(),
            landmark_ids: self.landmarks.iter().map(|(id, _)| *id).collect(),
            bias_names: self.biases.iter().map(|(_, _, n)| n.clone()).collect(),
            fixed,
            factors,
            truth,
            lab_noise: self.lab_noise,
        };
        if implied {
            let known_poses = vec![false; problem.num_poses()];
            let known_landmarks = vec![false; problem.num_landmarks()];
            crate::init::initialize_missing(&mut problem, &known_poses, &known_landmarks).map_err(|e| {
                ReadError::new(
                    file,
                    0,
                    "",
                    format!("the file has no vertex lines, so initial values come from its edges, but {e}"),
                )
            })?;
            self.report.implied_vertices = true;
        }
        Ok((problem, self.report))
    }

    /// No vertex lines: every id an edge names becomes a vertex of the kind that edge needs.
    fn imply_vertices(&mut self) -> Result<(), ReadError> {
        for e in &self.edges {
            let (ka, kb) = e.m.kinds();
            let ends = [(Some(e.a), Some(ka)), (e.b, kb)];
            for (r, k) in ends {
                let (Some(r), Some(k)) = (r, k) else { continue };
                match self.decls.get(&r.id) {
                    Some(d) if d.kind != k => {
                        return Err(ReadError::new(
                            self.file,
                            e.line,
                            r.field,
                            format!(
                                "vertex {} is used as a {} on line {} ({}) and as a {} here: poses and landmarks \
                                 share one id space",
                                r.id,
                                d.kind.name(),
                                d.line,
                                d.tag,
                                k.name()
                            ),
                        ));
                    }
                    Some(_) => {}
                    None => {
                        self.decls.insert(
                            r.id,
                            Decl {
                                kind: k,
                                line: e.line,
                                tag: e.tag.clone(),
                            },
                        );
                        // Placeholders: initialize_missing overwrites every one of them.
                        match k {
                            VertexKind::Pose => self.poses.push((r.id, Pose2::identity())),
                            VertexKind::Landmark => self.landmarks.push((r.id, Point2::default())),
                        }
                    }
                }
            }
        }
        Ok(())
    }
}
