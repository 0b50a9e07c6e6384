"""Type stubs of the `proxypose` package (the docstrings, with every argument
and its unit, are in `proxypose/__init__.py`: `help(proxypose.track)`)."""

import os
from typing import Any, Dict, Iterable, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from . import _native

__version__: str
PathLike = Union[str, "os.PathLike[str]"]

class Track:
    """A finished track; arrays are one entry per frame."""

    def __init__(self, native: _native.Track) -> None: ...
    @property
    def R(self) -> npt.NDArray[np.float64]:
        """(N, 3, 3) rotations cube → camera."""
    @property
    def t(self) -> npt.NDArray[np.float64]:
        """(N, 3) translations, scene units."""
    @property
    def status(self) -> npt.NDArray[np.str_]:
        """(N,) "detected" or "predicted"."""
    @property
    def suspect(self) -> npt.NDArray[np.bool_]:
        """(N,) whether each pose should not be trusted."""
    @property
    def faces(self) -> npt.NDArray[np.int64]:
        """(N,) faces used."""
    @property
    def rms_px(self) -> npt.NDArray[np.float64]:
        """(N,) reprojection RMS, px (NaN where predicted)."""
    @property
    def rot_std_deg(self) -> npt.NDArray[np.float64]:
        """(N,) 1-σ rotation uncertainty, degrees (NaN where unknown)."""
    @property
    def intrinsics(self) -> Dict[str, float]:
        """fx, fy, cx, cy (px), width, height (px)."""
    @property
    def query(self) -> Optional[Tuple[float, float]]:
        """The query pixel (u, v), px."""
    @property
    def cube_edge(self) -> float:
        """Cube edge, scene units."""
    @property
    def fps(self) -> float:
        """Frames per second of the TUM timestamps."""
    @property
    def smoothed(self) -> bool: ...
    @property
    def settings(self) -> Optional[Dict[str, Any]]: ...
    @property
    def bundle(self) -> Optional[Dict[str, Any]]: ...
    def __len__(self) -> int: ...
    def to_json(self, path: Optional[PathLike] = None) -> str:
        """The proxypose.track/1 JSON text (the command line's bytes)."""
    def to_csv(self, path: Optional[PathLike] = None) -> str:
        """The CSV text (the command line's bytes)."""
    def to_tum(self, path: Optional[PathLike] = None, fps: Optional[float] = None) -> str:
        """The TUM text (the command line's bytes); fps in frames per second."""
    def resmooth(self, **weights: Any) -> "Track":
        """Smoothing run again with other options, without detecting again."""

class Tracker:
    """A streaming tracker: push(frame) each frame, then finish()."""

    def __init__(
        self,
        query: Optional[Sequence[float]] = None,
        fov_deg: Optional[float] = None,
        focal_px: Optional[float] = None,
        principal_point: Optional[Sequence[float]] = None,
        smooth: bool = True,
        fps: Optional[float] = None,
        depth: Optional[PathLike] = None,
        da3: Optional[PathLike] = None,
        **options: Any,
    ) -> None: ...
    def push(self, frame: npt.NDArray[np.uint8]) -> Dict[str, Any]:
        """Tracks one (H, W, 3) uint8 RGB frame."""
    @property
    def frames(self) -> int: ...
    def finish(self) -> Track: ...

class FrameReader:
    """Frames of a video or frame folder, decoded as the command line decodes."""

    info: Dict[str, Any]
    def __init__(self, path: PathLike) -> None: ...
    def __iter__(self) -> Iterator[npt.NDArray[np.uint8]]: ...
    def __next__(self) -> npt.NDArray[np.uint8]: ...

def read_frames(path: PathLike) -> FrameReader:
    """(H, W, 3) uint8 RGB frames of a video or frame folder, one at a time."""

def track(
    source: Union[PathLike, npt.NDArray[np.uint8], Iterable[npt.NDArray[np.uint8]]],
    query: Optional[Sequence[float]] = None,
    fov_deg: Optional[float] = None,
    focal_px: Optional[float] = None,
    principal_point: Optional[Sequence[float]] = None,
    smooth: bool = True,
    depth: Optional[PathLike] = None,
    da3: Optional[PathLike] = None,
    **options: Any,
) -> Track:
    """Tracks the proxy cube through a proxy video (path, (N, H, W, 3) array or
    iterable of frames); query in px, fov_deg in degrees (default 45),
    focal_px and principal_point in px; depth/da3 a depth .npz of the
    video (a metric track); options as `proxypose track` names them."""

def read_track(path: PathLike) -> Track:
    """Reads a proxypose.track/1 file."""

def bundle(tracks: Sequence[Track], **options: Any) -> List[Track]:
    """Multi-query bundle adjustment of tracks of one rigid surface."""

def evaluate(
    track: Union[Track, PathLike], gt: Union[PathLike, Dict[str, Any]], rot_threshold_deg: float = 5.0
) -> Dict[str, Any]:
    """The metrics of `proxypose eval --json` (ATE, ARE, RPE-t, RPE-r, 2D-dist, ADD, ADD-S)."""

def camera(
    size: Tuple[int, int] = (512, 512),
    fov_deg: Optional[float] = 45.0,
    focal_px: Optional[float] = None,
    principal_point: Optional[Sequence[float]] = None,
) -> Dict[str, float]:
    """fx, fy, cx, cy, width, height (px) and the default cube_edge (scene units)."""

def canonical_pose(
    query: Sequence[float],
    size: Tuple[int, int] = (512, 512),
    fov_deg: Optional[float] = 45.0,
    focal_px: Optional[float] = None,
    principal_point: Optional[Sequence[float]] = None,
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The canonical first-frame pose (R (3, 3), t (3,)) of a query pixel (px)."""

def render(
    R: npt.ArrayLike,
    t: npt.ArrayLike,
    size: Tuple[int, int] = (512, 512),
    fov_deg: float = 45.0,
    cube_edge: Optional[float] = None,
    aa: str = "ss2",
) -> npt.NDArray[np.uint8]:
    """(N, H, W, 3) uint8 proxy frames of poses; size in px, fov_deg in degrees."""

def options() -> List[Dict[str, Any]]:
    """The solver's option table."""
