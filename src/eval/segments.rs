//! Evaluation segment maps: which marker labels form which segment of a
//! shared capture, and the parent of each segment where the topology is
//! known. Stored as JSON in `tests/data/segments/<file stem>.json` and read
//! by the one map parser (`crate::segments::map`, either layout); an
//! evaluation map must also name its capture (`"file"`).

use crate::body::SegmentSpec;
use crate::capture::Capture;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SegmentDef {
    pub name: String,
    pub markers: Vec<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SegmentMap {
    /// Path of the capture relative to the shared data directory.
    pub file: String,
    #[serde(default)]
    pub notes: String,
    pub segments: Vec<SegmentDef>,
    /// (parent, child) pairs where the topology is known, as `fit_body`
    /// takes them.
    #[serde(default)]
    pub parents: Option<Vec<(String, String)>>,
}

impl SegmentMap {
    pub fn load(path: &Path) -> Result<SegmentMap> {
        let map = crate::segments::SegmentMap::load(path)?;
        let Some(file) = map.file else {
            return Err(Error::format(
                path,
                "no 'file': an evaluation map names its capture (relative to the data folder)",
            ));
        };
        Ok(SegmentMap {
            file,
            notes: map.notes.unwrap_or_default(),
            segments: map
                .segments
                .into_iter()
                .map(|(name, markers)| SegmentDef { name, markers })
                .collect(),
            parents: (!map.parents.is_empty()).then_some(map.parents),
        })
    }

    /// Every `*.json` map of a directory, sorted by file name.
    pub fn load_dir(dir: &Path) -> Result<Vec<SegmentMap>> {
        let rd = std::fs::read_dir(dir).map_err(|source| Error::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let mut paths: Vec<_> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect();
        paths.sort();
        paths.iter().map(|p| SegmentMap::load(p)).collect()
    }

    /// File name of the capture (for tables).
    pub fn file_name(&self) -> &str {
        self.file.rsplit('/').next().unwrap_or(&self.file)
    }

    pub fn segment(&self, name: &str) -> Option<&SegmentDef> {
        self.segments.iter().find(|s| s.name == name)
    }

    /// Marker column indices of each segment in `capture`; an unknown label
    /// is an error naming the file, segment and label.
    pub fn columns(&self, capture: &Capture) -> Result<Vec<(String, Vec<usize>)>> {
        self.segments
            .iter()
            .map(|s| {
                let idx = s
                    .markers
                    .iter()
                    .map(|l| {
                        capture.index_of(l).ok_or_else(|| {
                            Error::invalid(format!(
                                "{}: segment {:?}: no marker labelled {l:?}",
                                self.file, s.name
                            ))
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                Ok((s.name.clone(), idx))
            })
            .collect()
    }

    /// The segments as a body specification.
    pub fn spec(&self) -> SegmentSpec {
        SegmentSpec::Explicit(
            self.segments
                .iter()
                .map(|s| (s.name.clone(), s.markers.clone()))
                .collect(),
        )
    }
}
