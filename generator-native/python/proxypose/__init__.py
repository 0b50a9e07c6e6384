"""ProxyPose: 6-DoF tracking of a coloured proxy cube in a video.

A proxy video shows a coloured cube that moves like the surface under one
marked pixel of a source video; :func:`track` finds the cube's faces in every
frame, solves its pose and smooths the sequence. This package is a thin shell
over the project's Rust solver: videos are decoded in-process by the
``proxypose`` command line's decoder (FFmpeg), and tracking, the track files,
bundle adjustment, metrics and rendering are the solver's, so a track made
here is the command line's track, byte for byte.

Conventions (docs/conventions.md): OpenCV camera (x right, y down, z forward),
pixel centres at integer coordinates, poses map cube to camera coordinates
(``X_cam = R @ X_cube + t``), lengths in scene units (frame 1's cube centre at
depth 1), angles in degrees unless a name says otherwise.

Five lines that track a video::

    import proxypose
    track = proxypose.track("proxy.mp4", query=(300, 200))
    print(track.R.shape, track.t[-1], track.suspect.sum())
    track.to_json("track.json")
    track.to_tum("track.tum")

Errors are Python exceptions with the command line's messages:
``FileNotFoundError`` for a missing input, ``OSError`` for a failed read or
write, ``TypeError`` for an unknown option or a frame of the wrong type,
``ValueError`` for everything else (a bad option value, a file that is not a
video, a first frame without a cube, ...). The GIL is released while the
solver works, so other Python threads keep running.
"""

from __future__ import annotations

import json
import os
import warnings
from typing import Any, Dict, Iterable, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native

__all__ = [
    "Track",
    "Tracker",
    "FrameReader",
    "track",
    "read_track",
    "read_frames",
    "bundle",
    "evaluate",
    "render",
    "canonical_pose",
    "camera",
    "options",
    "__version__",
]

__version__: str = _native.version()

PathLike = Union[str, "os.PathLike[str]"]

# `proxypose track` options that are outputs of the command line, not
# settings of a track: a Track writes its own files.
_OUTPUT_OPTIONS = {"out", "csv", "tum", "fps", "timing", "vis", "source", "source_query"}

# Depth maps (docs/depth.md): track() and Tracker take them as arguments of
# their own; anywhere else (resmooth, bundle) they mean nothing.
_DEPTH_OPTIONS = {"depth", "da3"}


def _option_argv(options: Dict[str, Any]) -> List[str]:
    """Keyword options in command-line form: ``w_at=2e5`` is ``--w-at 2e5``,
    ``keep_border=True`` is ``--keep-border`` (``False`` or ``None``: left
    out), a pixel ``(u, v)`` is ``U,V``. The command line's own parser then
    checks them, so each is refused with the message its option gets."""
    argv: List[str] = []
    for key, value in options.items():
        if key in _DEPTH_OPTIONS:
            raise TypeError(
                f"{key!r}: a depth map is taken by track() and Tracker "
                f"(proxypose.track(video, {key}=FILE.npz)), not here"
            )
        if key in _OUTPUT_OPTIONS:
            raise TypeError(
                f"{key!r} is an output of the command line, not a tracking option "
                "(use Track.to_json/to_csv/to_tum)"
            )
        flag = "--" + key.replace("_", "-")
        if value is None or value is False:
            continue
        if value is True:
            argv.append(flag)
        elif isinstance(value, (tuple, list, np.ndarray)):
            argv.extend([flag, ",".join(repr(float(v)) for v in value)])
        elif isinstance(value, (bool, np.bool_)):
            if value:
                argv.append(flag)
        elif isinstance(value, (float, np.floating)):
            argv.extend([flag, repr(float(value))])
        elif isinstance(value, (int, np.integer)):
            argv.extend([flag, str(int(value))])
        else:
            argv.extend([flag, str(value)])
    return argv


def _depth_file(depth: Optional[PathLike], da3: Optional[PathLike]) -> Optional[Tuple[str, str]]:
    """``(option, path)`` of the depth map asked for, if any."""
    if depth is not None and da3 is not None:
        raise ValueError("give depth or da3, not both")
    if depth is None and da3 is None:
        return None
    key, value = ("depth", depth) if depth is not None else ("da3", da3)
    return key, os.fsdecode(value) if isinstance(value, bytes) else os.fspath(value)


def _track_argv(
    query: Optional[Sequence[float]],
    fov_deg: Optional[float],
    focal_px: Optional[float],
    principal_point: Optional[Sequence[float]],
    smooth: bool,
    options: Dict[str, Any],
    depth: Optional[Tuple[str, str]] = None,
) -> List[str]:
    """The command line of a tracking run with these settings; ``depth``:
    ``(option, path)`` of a depth map (``"depth"`` or ``"da3"``), whose
    intrinsics are the camera when neither ``fov_deg`` nor ``focal_px`` is
    given, as on the command line."""
    o: Dict[str, Any] = {}
    if query is not None:
        o["query"] = tuple(query)
    if focal_px is not None:
        if fov_deg is not None and float(fov_deg) != 45.0:
            raise ValueError("give fov_deg or focal_px, not both")
        o["focal"] = focal_px
        if principal_point is not None:
            o["principal_point"] = tuple(principal_point)
    else:
        if principal_point is not None:
            raise ValueError("principal_point needs focal_px (a principal point with a field of view is ambiguous)")
        if fov_deg is not None or depth is None:
            o["fov_deg"] = 45.0 if fov_deg is None else fov_deg
    if not smooth:
        o["no_smooth"] = True
    for k, v in options.items():
        if k in ("focal", "no_smooth"):
            raise TypeError(f"{k!r}: use {'focal_px' if k == 'focal' else 'smooth=False'} instead")
        if k in o:
            raise TypeError(f"option {k!r} is given twice")
        o[k] = v
    argv = _option_argv(o)
    if depth is not None:
        argv.extend([f"--{depth[0]}", depth[1]])
    return argv


class Track:
    """A finished track: one pose per frame of the proxy video, and what it
    was made with.

    Arrays (NumPy, one entry per frame, built once and cached):

    - ``R``: ``(N, 3, 3)`` float64, rotation cube → camera.
    - ``t``: ``(N, 3)`` float64, translation, scene units (frame 1's cube
      centre at depth 1).
    - ``status``: ``(N,)`` str, ``"detected"`` (posed from the frame's faces)
      or ``"predicted"`` (constant-velocity prediction, no usable face).
    - ``suspect``: ``(N,)`` bool, the pose should not be trusted.
    - ``faces``: ``(N,)`` int, faces used.
    - ``rms_px``: ``(N,)`` float64, reprojection RMS of the used corners, px
      (NaN where predicted).
    - ``rot_std_deg``: ``(N,)`` float64, 1-σ rotation uncertainty, degrees
      (NaN where unknown).

    Also ``intrinsics`` (dict ``fx, fy, cx, cy`` px, ``width, height`` px),
    ``query`` (``(u, v)`` px or ``None``), ``cube_edge`` (scene units),
    ``fps`` (frames per second of the TUM timestamps), ``settings`` (dict, as
    the track file records them, or ``None``), ``bundle`` (dict, for a
    bundle-adjusted track, else ``None``).
    """

    def __init__(self, native: "_native.Track") -> None:
        self._native = native
        self._cache: Dict[str, Any] = {}

    def _cached(self, name: str, make: Any) -> Any:
        if name not in self._cache:
            a = make()
            if isinstance(a, np.ndarray):
                a.flags.writeable = False
            self._cache[name] = a
        return self._cache[name]

    @property
    def R(self) -> np.ndarray:
        """Rotations cube → camera, ``(N, 3, 3)``."""
        return self._cached("R", lambda: np.asarray(self._native.rotations(), dtype=np.float64).reshape(-1, 3, 3))

    @property
    def t(self) -> np.ndarray:
        """Translations, scene units, ``(N, 3)``."""
        return self._cached("t", lambda: np.asarray(self._native.translations(), dtype=np.float64).reshape(-1, 3))

    @property
    def status(self) -> np.ndarray:
        """``"detected"`` or ``"predicted"``, ``(N,)``."""
        return self._cached("status", lambda: np.asarray(self._native.statuses(), dtype=str))

    @property
    def suspect(self) -> np.ndarray:
        """Whether each pose should not be trusted, ``(N,)`` bool."""
        return self._cached("suspect", lambda: np.asarray(self._native.suspect(), dtype=bool))

    @property
    def faces(self) -> np.ndarray:
        """Faces used per frame, ``(N,)`` int."""
        return self._cached("faces", lambda: np.asarray(self._native.faces(), dtype=np.int64))

    @property
    def rms_px(self) -> np.ndarray:
        """Reprojection RMS, px, ``(N,)`` (NaN where predicted)."""
        return self._cached("rms_px", lambda: np.asarray(self._native.rms_px(), dtype=np.float64))

    @property
    def rot_std_deg(self) -> np.ndarray:
        """1-σ rotation uncertainty, degrees, ``(N,)`` (NaN where unknown)."""
        return self._cached("rot_std_deg", lambda: np.asarray(self._native.rot_std_deg(), dtype=np.float64))

    @property
    def intrinsics(self) -> Dict[str, float]:
        """The proxy camera: ``fx, fy, cx, cy`` (px), ``width, height`` (px)."""
        fx, fy, cx, cy, w, h = self._native.intrinsics()
        return {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": w, "height": h}

    @property
    def query(self) -> Optional[Tuple[float, float]]:
        """The query pixel ``(u, v)``, px, or ``None`` when unknown."""
        q = self._native.query()
        return None if q is None else (q[0], q[1])

    @property
    def cube_edge(self) -> float:
        """The cube's edge, scene units."""
        return self._native.cube_edge()

    @property
    def fps(self) -> float:
        """Frames per second of the TUM timestamps (the video's, snapped to a
        nominal rate; 24 for frames that had none)."""
        return self._native.fps()

    @property
    def smoothed(self) -> bool:
        """Whether temporal smoothing ran."""
        return self._native.smoothed()

    @property
    def settings(self) -> Optional[Dict[str, Any]]:
        """The settings the track was made with (the track file's
        ``settings`` block), or ``None`` when unknown."""
        s = self._native.settings()
        return None if s is None else json.loads(s)

    @property
    def bundle(self) -> Optional[Dict[str, Any]]:
        """The ``bundle`` block of a bundle-adjusted track, else ``None``."""
        b = self._native.bundle()
        return None if b is None else json.loads(b)

    def __len__(self) -> int:
        return len(self._native.faces())

    def __repr__(self) -> str:
        n = len(self)
        k = self.intrinsics
        return (
            f"<proxypose.Track: {n} frames, {int((self.status == 'detected').sum())} detected, "
            f"{int(self.suspect.sum())} suspect, {k['width']}x{k['height']}, query {self.query}>"
        )

    @staticmethod
    def _out(text: str, path: Optional[PathLike]) -> str:
        if path is not None:
            _native.Track.write(os.fspath(path), text)
        return text

    def to_json(self, path: Optional[PathLike] = None) -> str:
        """The ``proxypose.track/1`` JSON text, the same bytes as ``proxypose
        track --out`` writes; also written to ``path`` when given (under a
        temporary name, then renamed, as the command line writes)."""
        return self._out(self._native.json(), path)

    def to_csv(self, path: Optional[PathLike] = None) -> str:
        """The CSV text (``proxypose track --csv``): one row a frame,
        ``index,status,suspect,faces,rms_px,tx,ty,tz,qx,qy,qz,qw,rx,ry,rz,rot_std_deg``
        (translation in scene units, axis-angle in radians, rms in px, σ in
        degrees); also written to ``path`` when given."""
        return self._out(self._native.csv(), path)

    def to_tum(self, path: Optional[PathLike] = None, fps: Optional[float] = None) -> str:
        """The TUM trajectory text (``proxypose track --tum``,
        ``timestamp tx ty tz qx qy qz qw``, timestamps in seconds) that
        ``evo_traj tum`` reads; ``fps`` (frames per second) overrides the
        track's frame rate as ``--fps`` does. Also written to ``path`` when
        given."""
        return self._out(self._native.tum(fps), path)

    def resmooth(self, **weights: Any) -> "Track":
        """A new track: this one's temporal smoothing run again with other
        settings on the kept corners, without detecting again (the page's
        re-solve; equal to a fresh :func:`track` with them). Keywords are the
        smoothing options of :func:`track`, e.g. ``w_at`` (px² per scene
        unit²·frame⁴), ``w_ar`` (px² per rad²·frame⁴), ``w_t``, ``w_r``,
        ``smooth_loss`` (``"l2"``, ``"huber"``, ``"cauchy"``), ``huber_px``
        (px), ``smooth_iterations``, ``free_first``; ``smooth=False`` gives
        the per-frame poses. Unset options keep the track's values."""
        smooth = weights.pop("smooth", True)
        argv = _option_argv(weights)
        if not smooth:
            argv.append("--no-smooth")
        return Track(self._native.resmooth(argv))


def _check_frame(frame: Any, index: int) -> np.ndarray:
    """A frame as the solver takes it: ``(H, W, 3)`` RGB or ``(H, W, 4)``
    RGBA uint8, C-contiguous."""
    a = np.asarray(frame)
    if a.dtype != np.uint8:
        raise TypeError(f"frame {index}: frames must be uint8 RGB (H, W, 3), got dtype {a.dtype}")
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise ValueError(f"frame {index}: frames must have shape (H, W, 3) (RGB) or (H, W, 4) (RGBA), got {a.shape}")
    return np.ascontiguousarray(a)


class Tracker:
    """A streaming tracker: :meth:`push` each frame (it is tracked at once and
    dropped; only corners and poses are kept), then :meth:`finish` for the
    track. The arguments are those of :func:`track`; ``fps`` (frames per
    second) sets the TUM timestamps (default 24)."""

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
    ) -> None:
        argv = _track_argv(query, fov_deg, focal_px, principal_point, smooth, options, _depth_file(depth, da3))
        self._native = _native.Tracker(argv, fps)

    def push(self, frame: np.ndarray) -> Dict[str, Any]:
        """Tracks one ``(H, W, 3)`` uint8 RGB frame (or ``(H, W, 4)`` RGBA);
        every frame has frame 1's size. Returns ``{"index", "status",
        "faces", "rms_px"}`` (rms in px, ``None`` when predicted). Frame 1
        must show the cube: otherwise ``ValueError`` (e.g. "no cube face
        found in frame 1 (is this a proxy video?)") and the tracker takes no
        more frames."""
        a = _check_frame(frame, self.frames)
        h, w, c = a.shape
        index, status, faces, rms = self._native.push(a.tobytes(), w, h, c)
        return {"index": index, "status": status, "faces": faces, "rms_px": rms}

    @property
    def frames(self) -> int:
        """Frames pushed so far."""
        return self._native.frames()

    def finish(self) -> Track:
        """Smooths the track (unless ``smooth=False``), flags suspect frames,
        applies the depth map if one was given, and returns it."""
        track = Track(self._native.finish())
        for w in self._native.warnings():
            warnings.warn(w, stacklevel=2)
        return track


class FrameReader:
    """The frames of a video file or a folder of numbered PNG/JPEG frames,
    decoded one at a time by the command line's decoder (FFmpeg in-process,
    4:2:0 planes converted by the solver, display rotation applied): the
    pixels :func:`track` tracks. Iterate for ``(H, W, 3)`` uint8 RGB frames.

    ``info``: ``width, height`` (px), ``fps`` (frames per second or ``None``),
    ``frame_count`` (a hint, or ``None``), ``rotation`` (degrees clockwise),
    ``format``, ``warnings``."""

    def __init__(self, path: PathLike) -> None:
        self._native = _native.FrameReader(os.fspath(path))
        w, h, fps, count, rot, fmt, warns = self._native.info()
        self.info: Dict[str, Any] = {
            "width": w,
            "height": h,
            "fps": fps,
            "frame_count": count,
            "rotation": rot,
            "format": fmt,
            "warnings": list(warns),
        }

    def __iter__(self) -> Iterator[np.ndarray]:
        return self

    def __next__(self) -> np.ndarray:
        f = self._native.next()
        if f is None:
            raise StopIteration
        data, w, h = f
        return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3)


def read_frames(path: PathLike) -> FrameReader:
    """The frames of a video or frame folder as ``(H, W, 3)`` uint8 RGB
    arrays, one at a time (see :class:`FrameReader`)."""
    return FrameReader(path)


def track(
    source: Union[PathLike, np.ndarray, Iterable[np.ndarray]],
    query: Optional[Sequence[float]] = None,
    fov_deg: Optional[float] = None,
    focal_px: Optional[float] = None,
    principal_point: Optional[Sequence[float]] = None,
    smooth: bool = True,
    depth: Optional[PathLike] = None,
    da3: Optional[PathLike] = None,
    **options: Any,
) -> Track:
    """Tracks the proxy cube through a proxy video.

    Arguments:

    - ``source``: a path (``str`` or path-like) to a video file (MP4/H.264,
      WebM/VP9, GIF, anything FFmpeg reads) or a folder of numbered PNG/JPEG
      frames, decoded in-process exactly as ``proxypose track`` decodes it; or
      a NumPy array ``(N, H, W, 3)`` uint8 RGB; or any iterable of ``(H, W,
      3)`` uint8 RGB frames, tracked as they come (streamed: each frame is
      dropped once tracked, so a generator is never all in memory).
    - ``query``: the marked pixel ``(u, v)`` the proxy was generated for, px
      in proxy-video pixels (x right, y down, pixel centres at integers).
      ``None``: the cube's canonical corner is found in frame 1.
    - ``fov_deg``: horizontal field of view of the proxy camera, degrees
      (default 45, the generator's, or a depth file's intrinsics). Not with
      ``focal_px``.
    - ``focal_px``: focal length, px (instead of ``fov_deg``).
    - ``principal_point``: ``(cx, cy)``, px, with ``focal_px`` (default the
      image centre).
    - ``smooth``: run temporal smoothing (``False``: the per-frame poses,
      ``--no-smooth``).
    - ``depth``: a depth map of the video, ``.npz`` with ``depth`` ``(N, H,
      W)`` in metres and optionally ``intrinsics`` ``(N, 3, 3)`` in map
      pixels (then they are the camera unless ``fov_deg`` or ``focal_px`` is
      given), as ``proxypose track --depth`` takes it (docs/depth.md): the
      track is made metric (``units`` ``"m"``, ``t`` in metres) with the
      map's depth as a soft prior; with arrays or frames, one map per frame,
      read at the first frame for its size. ``da3``: a Depth
      Anything 3 result, the same with its intrinsics required
      (``--da3``). A metric track is not re-smoothed or bundled.
    - ``**options``: the detector and smoothing options of ``proxypose
      track``, named as on the command line with ``_`` for ``-``
      (``color_threshold=60`` is ``--color-threshold 60``; a switch is
      ``True``: ``keep_border=True``). Each is checked and refused as the
      command line refuses it. The list, with units and defaults, follows.

    Returns a :class:`Track`; ``track.to_json()`` is the bytes ``proxypose
    track`` writes for the same input and options. Raises
    ``FileNotFoundError`` (no such file), ``ValueError`` (not a video, bad
    option value, no cube in frame 1, frames of another size, ...),
    ``TypeError`` (unknown option, frames not uint8).
    """
    argv = _track_argv(query, fov_deg, focal_px, principal_point, smooth, options, _depth_file(depth, da3))
    if isinstance(source, (str, bytes, os.PathLike)):
        path = os.fsdecode(source) if isinstance(source, bytes) else os.fspath(source)
        native, warns = _native.track_path(path, argv)
        for w in warns:
            warnings.warn(w, stacklevel=2)
        return Track(native)
    if isinstance(source, np.ndarray):
        if source.ndim != 4:
            raise ValueError(f"an array of frames must have shape (N, H, W, 3), got {source.shape}")
        if source.shape[0] == 0:
            raise ValueError("no frames were tracked")
    t = _native.Tracker(argv, None)
    try:
        frames = iter(source)
    except TypeError:
        raise TypeError(
            f"source must be a path, an (N, H, W, 3) uint8 array or an iterable of frames, got {type(source).__name__}"
        ) from None
    for i, frame in enumerate(frames):
        a = _check_frame(frame, i)
        h, w, c = a.shape
        t.push(a.tobytes(), w, h, c)
        del a, frame
    track = Track(t.finish())
    for w in t.warnings():
        warnings.warn(w, stacklevel=2)
    return track


def _options_doc() -> str:
    """The option list of ``help(proxypose.track)``, from the command line's
    own definitions (whose help texts and defaults come from the solver's
    option table)."""
    lines = []
    heading = None
    skip = _OUTPUT_OPTIONS | {"query", "fov_deg", "focal", "principal_point", "no_smooth", "help"}
    for name, value, help_text, head in _native.track_options():
        if name in skip:
            continue
        if head != heading:
            heading = head
            lines.append(f"\n    {head or 'Options'}:\n")
        kind = f"={value}" if value else "=True (a switch)"
        lines.append(f"    - ``{name}{kind}``: {help_text}")
    return "\n".join(lines) + "\n"


track.__doc__ = (track.__doc__ or "") + _options_doc()


def read_track(path: PathLike) -> Track:
    """Reads a ``proxypose.track/1`` file (as ``proxypose track`` writes it),
    checked as the command line checks it. Its ``settings`` block is kept;
    the frame rate of its TUM timestamps is 24 unless ``to_tum(fps=...)``
    says otherwise. Raises ``FileNotFoundError`` or ``ValueError``."""
    return Track(_native.read_track(os.fspath(path)))


def bundle(tracks: Sequence[Track], **options: Any) -> List[Track]:
    """Multi-query bundle adjustment (``proxypose bundle``) of two or more
    tracks of one rigid surface (proxies of the same source video and camera,
    different query pixels; the first sets the scale). Keywords are the
    smoothing options of :func:`track` (``w_at``, ``huber_px``, ...). Returns
    one refined track per input, each with a ``bundle`` block (its depth
    scalar ``scale`` relative to the first, and ``scale_std``)."""
    natives = []
    for i, t in enumerate(tracks):
        if not isinstance(t, Track):
            raise TypeError(f"track {i}: expected a proxypose.Track, got {type(t).__name__}")
        natives.append(t._native)
    out, _info = _native.bundle(natives, _option_argv(options))
    return [Track(n) for n in out]


def evaluate(
    track: Union[Track, PathLike],
    gt: Union[PathLike, Dict[str, Any]],
    rot_threshold_deg: float = 5.0,
) -> Dict[str, Any]:
    """The paper's metrics of a track against ground truth, the numbers of
    ``proxypose eval --json``: ``ate`` and ``rpe_t`` (scene units; ``*_mm``
    in mm where given), ``are_deg`` and ``rpe_r_deg`` (degrees),
    ``dist_2d_px`` (px), ADD and ADD-S, per-frame errors, and the suspect
    counts (``suspect_frames``, ``frames_above_threshold``,
    ``frames_above_threshold_suspect``).

    - ``track``: a :class:`Track` or the path of a track file.
    - ``gt``: the path of a ``gt.json`` (``intrinsics``, ``cube_edge``,
      ``frames[i].R``, ``frames[i].t``) or such a dict.
    - ``rot_threshold_deg``: rotation error above which a frame counts as
      failed, degrees.

    Warns (``UserWarning``) when the track was solved in another camera than
    the ground truth's, as the command line does."""
    if isinstance(track, Track):
        native, name = track._native, "track"
    else:
        native, name = _native.read_track(os.fspath(track)), os.fspath(track)
    if isinstance(gt, dict):
        text, gt_name = json.dumps(gt), "gt"
    else:
        text, gt_name = None, os.fspath(gt)
    out, warning = _native.evaluate(native, name, gt_name, text, float(rot_threshold_deg))
    if warning:
        warnings.warn(warning, stacklevel=2)
    return json.loads(out)


def camera(
    size: Tuple[int, int] = (512, 512),
    fov_deg: Optional[float] = 45.0,
    focal_px: Optional[float] = None,
    principal_point: Optional[Sequence[float]] = None,
) -> Dict[str, float]:
    """The proxy camera of a ``size = (width, height)`` px video: ``fx, fy,
    cx, cy`` (px), ``width, height`` (px) and the default ``cube_edge``
    (``0.15 * height / fy``, scene units). ``fov_deg`` is the horizontal field
    of view, degrees; or ``focal_px`` (px) with an optional
    ``principal_point`` ``(cx, cy)`` px."""
    w, h = size
    fx, fy, cx, cy, edge = _native.camera_of(
        int(w), int(h), None if focal_px is not None else fov_deg, focal_px,
        None if principal_point is None else (float(principal_point[0]), float(principal_point[1])),
    )
    return {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": int(w), "height": int(h), "cube_edge": edge}


def canonical_pose(
    query: Sequence[float],
    size: Tuple[int, int] = (512, 512),
    fov_deg: Optional[float] = 45.0,
    focal_px: Optional[float] = None,
    principal_point: Optional[Sequence[float]] = None,
) -> Tuple[np.ndarray, np.ndarray]:
    """The canonical first-frame pose ``(R (3, 3), t (3,))`` of the query
    pixel ``(u, v)`` (px) in a ``size = (width, height)`` px proxy
    (paper Sec. 3.1): the pose the generator renders in frame 1, with the
    cube's corner where its three visible faces meet exactly on the query.
    The camera as in :func:`camera`."""
    w, h = size
    r, t = _native.canonical(
        (float(query[0]), float(query[1])), int(w), int(h),
        None if focal_px is not None else fov_deg, focal_px,
        None if principal_point is None else (float(principal_point[0]), float(principal_point[1])),
    )
    return np.asarray(r, dtype=np.float64), np.asarray(t, dtype=np.float64)


def render(
    R: np.ndarray,
    t: np.ndarray,
    size: Tuple[int, int] = (512, 512),
    fov_deg: float = 45.0,
    cube_edge: Optional[float] = None,
    aa: str = "ss2",
) -> np.ndarray:
    """Proxy frames of poses, rendered by the solver's renderer as
    ``proxypose render`` renders them: flat face colours on black.

    - ``R``: ``(N, 3, 3)`` (or one ``(3, 3)``) rotations cube → camera.
    - ``t``: ``(N, 3)`` (or one ``(3,)``) translations, scene units.
    - ``size``: ``(width, height)``, px.
    - ``fov_deg``: horizontal field of view, degrees.
    - ``cube_edge``: scene units (default ``0.15 * height / f``).
    - ``aa``: anti-aliasing, ``"ss2"`` (2×2 supersampling, the released
      renderer's), ``"ss4"`` or ``"exact"`` (exact pixel-area coverage).

    Returns ``(N, H, W, 3)`` uint8 RGB."""
    Ra = np.asarray(R, dtype=np.float64)
    ta = np.asarray(t, dtype=np.float64)
    if Ra.shape == (3, 3):
        Ra = Ra[None]
    if ta.shape == (3,):
        ta = ta[None]
    if Ra.ndim != 3 or Ra.shape[1:] != (3, 3) or ta.ndim != 2 or ta.shape[1] != 3:
        raise ValueError(f"R must be (N, 3, 3) and t (N, 3), got {Ra.shape} and {ta.shape}")
    w, h = int(size[0]), int(size[1])
    data = _native.render_frames(Ra.tolist(), ta.tolist(), w, h, float(fov_deg), cube_edge, aa)
    return np.frombuffer(data, dtype=np.uint8).reshape(len(Ra), h, w, 3)


def options() -> List[Dict[str, Any]]:
    """The solver's option table: every user-facing tracking setting with its
    ``id``, ``key`` (its path in the ``settings`` block), ``cli`` option,
    ``default``, ``unit``, range and ``help`` (what ``proxypose track --help``
    and the page's settings panel are made from)."""
    return json.loads(_native.option_table_json())
