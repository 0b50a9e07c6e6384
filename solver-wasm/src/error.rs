//! Errors of the solver's public API.

use std::fmt;

/// Why a solver call could not produce a result.
///
/// `Display` is one line a user can act on. The structured variants
/// ([`SolveError::InvalidSetting`], [`SolveError::FirstFrame`],
/// [`SolveError::Track`]) carry what a shell needs to say it in its own terms
/// (a command-line option, an HTML attribute, a file name) instead of the
/// solver's key names.
#[derive(Debug, Clone, PartialEq)]
pub enum SolveError {
    /// The frame buffer does not match its declared size or format.
    InvalidFrame(String),
    /// The camera intrinsics are unusable.
    InvalidIntrinsics(String),
    /// Another input (query pixel, options, track data) is out of range.
    InvalidInput(String),
    /// One user setting is unusable. `field` is its key in
    /// [`crate::session::TrackSettings`] (`"fov_deg"`, `"focal_px"`,
    /// `"principal_point"`, `"cube_edge"`, `"query"`), so that each shell can
    /// name it its own way (`--fov-deg`, the `fov-deg` attribute, ...).
    InvalidSetting {
        /// The setting's key.
        field: &'static str,
        /// What is wrong with its value, naming the value.
        reason: String,
    },
    /// Frame 1 does not show the cube the way tracking needs: every later
    /// pose hangs on frame 1's, so a track is not made up from a guess.
    FirstFrame {
        /// Faces the detector found in frame 1 (0: no cube at all).
        faces: usize,
        /// The query pixel in use: the one given, or the corner found in
        /// frame 1 when none was given and one was found.
        query: Option<[f64; 2]>,
        /// Whether the caller gave the query (rather than the tracker
        /// looking for it).
        query_given: bool,
    },
    /// An error about one of several tracks (0-based `index` in the order
    /// given), e.g. in bundle adjustment; shells replace "track i" by the
    /// track's file name.
    Track {
        /// Which track.
        index: usize,
        /// What is wrong with it.
        error: Box<SolveError>,
    },
}

impl SolveError {
    /// The message without its category prefix ("invalid input: " etc.), for
    /// shells that put their own context (a file name) in front.
    pub fn reason(&self) -> String {
        match self {
            SolveError::InvalidFrame(m)
            | SolveError::InvalidIntrinsics(m)
            | SolveError::InvalidInput(m) => m.clone(),
            SolveError::InvalidSetting { field, reason } => format!("{field}: {reason}"),
            SolveError::FirstFrame { .. } => self.to_string(),
            SolveError::Track { index, error } => format!("track {index}: {}", error.reason()),
        }
    }

    /// Wraps `self` as the error of track `index`.
    pub fn in_track(self, index: usize) -> SolveError {
        SolveError::Track {
            index,
            error: Box::new(self),
        }
    }
}

impl fmt::Display for SolveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SolveError::InvalidFrame(m) => write!(f, "invalid frame: {m}"),
            SolveError::InvalidIntrinsics(m) => write!(f, "invalid intrinsics: {m}"),
            SolveError::InvalidInput(m) => write!(f, "invalid input: {m}"),
            SolveError::InvalidSetting { field, reason } => write!(f, "{field}: {reason}"),
            SolveError::FirstFrame { faces: 0, .. } => {
                write!(f, "no cube face found in frame 1 (is this a proxy video?)")
            }
            SolveError::FirstFrame {
                faces,
                query,
                query_given,
            } => {
                write!(
                    f,
                    "the {faces} face(s) found in frame 1 do not match the canonical cube"
                )?;
                match (query, query_given) {
                    (Some(q), true) => write!(
                        f,
                        " of query ({}, {}); check the query and the camera",
                        q[0], q[1]
                    ),
                    (Some(q), false) => write!(
                        f,
                        " of the corner found at ({:.2}, {:.2}); give the query and check the camera",
                        q[0], q[1]
                    ),
                    (None, _) => write!(f, "; give the query and check the camera"),
                }
            }
            SolveError::Track { index, error } => write!(f, "track {index}: {error}"),
        }
    }
}

impl std::error::Error for SolveError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_one_line_and_name_what_is_wrong() {
        let e = SolveError::InvalidSetting {
            field: "fov_deg",
            reason: "must be between 0.5 and 160 degrees, got 200".into(),
        };
        assert_eq!(
            e.to_string(),
            "fov_deg: must be between 0.5 and 160 degrees, got 200"
        );
        let none = SolveError::FirstFrame {
            faces: 0,
            query: Some([1.0, 2.0]),
            query_given: true,
        };
        assert_eq!(
            none.to_string(),
            "no cube face found in frame 1 (is this a proxy video?)"
        );
        let found = SolveError::FirstFrame {
            faces: 2,
            query: Some([38.5, 47.0]),
            query_given: false,
        };
        let m = found.to_string();
        assert!(m.contains("(38.50, 47.00)") && !m.contains("NaN"), "{m}");
        let t = SolveError::InvalidInput("no corners".into()).in_track(2);
        assert_eq!(t.to_string(), "track 2: invalid input: no corners");
        assert_eq!(t.reason(), "track 2: no corners");
        for e in [e, none, found, t] {
            assert_eq!(e.to_string().lines().count(), 1);
        }
    }
}
