"""Read a frame sequence lazily, whatever it is stored in.

A *frame source* is any of the sequences of ``docs/scene_format.md``:

- a folder of image files (PNG, TIFF, BMP, JPEG), taken in the natural sort
  order of their names (``f2.png`` before ``f10.png``);
- a glob pattern (``"run3/img_*.tif"``), naturally sorted the same way;
- a multi-page TIFF (one page per frame; uncompressed, deflate and packbits
  pages are read through tifffile in constant time per page, others through
  OpenCV, whose page k costs a walk over k directories);
- a video file that OpenCV reads (``.avi``, ``.mp4``, ...);
- an HDF5 dataset ``file.h5:/path`` of shape (frames, height, width[, 3]); a
  bare ``file.h5`` means ``file.h5:/frames``, the layout of
  :mod:`geomtrack.synth`;
- an array already in memory, shape (frames, height, width[, 3]).

Every source is *lazy*: it keeps file names or an open file handle, never the
pixels, and decodes one frame when asked, so memory does not grow with the
length of the sequence. Sources that live in files carry a :attr:`FrameSource.spec`
from which a worker process reopens them (:func:`open_frames` of the spec), so
frames need not be pickled from one process to another.

Frames come back in their native dtype (uint8, uint16 or float) as 2-D grey
arrays or (H, W, 3) arrays in RGB order; an alpha channel is dropped. Frames of
another integer dtype (int64 from numpy, int16 or int32 from HDF5 or TIFF) hold
grey levels with no bit depth of their own: the source takes the depth from
frame 0's levels, 8 bit (uint8) when they lie in 0..255, else 16 bit (uint16) when
they lie in 0..65535, and returns every frame in that dtype with its levels
unchanged (not rescaled: a level of 200 stays 200, so saturation at 255 is still
seen). Negative levels, or levels beyond 16 bit, are a :class:`FrameError`; so is
a later frame whose levels leave the depth frame 0 chose.

A file that was cut short (a partial copy or write) is a :class:`FrameError` for
that frame, not a frame with a grey band: a JPEG, also each frame of a
Motion-JPEG video, must have its end-of-image marker (FF D9) after its image data,
a PNG its IEND chunk, and a decoded image the size its header states. For
measurement :meth:`FrameSource.grey` converts colour to grey with the ITU-R
BT.601 luma weights, ``Y = 0.299 R + 0.587 G + 0.114 B`` (OpenCV's
``cvtColor``, the dtype unchanged: its fixed-point weights round to within
half a grey level at 8 bit and within 2 levels of 65535 at 16 bit; float64
goes through numpy).
"""

from __future__ import annotations

import errno
import glob as _glob
import io
import os
import re
import struct

import cv2
import numpy as np
from .errors import GeomtrackError
from .tone import decode

__all__ = ["FrameError", "FrameSource", "open_frames", "to_grey", "natural_key",
           "image_size", "IMAGE_SUFFIXES", "HDF5_SUFFIXES"]

#: File suffixes (lower case) taken as frames in a folder.
IMAGE_SUFFIXES = (".png", ".tif", ".tiff", ".bmp", ".jpg", ".jpeg")
#: File suffixes (lower case) taken as HDF5 files in a ``file.h5:/dataset`` spec.
HDF5_SUFFIXES = (".h5", ".hdf5", ".hdf", ".he5")
_TIFF_SUFFIXES = (".tif", ".tiff")
_DEFAULT_DATASET = "/frames"

# BT.601 luma, the weights of cv2.cvtColor(..., COLOR_RGB2GRAY).
_LUMA_RGB = np.array([0.299, 0.587, 0.114])
#: What :func:`to_grey` can make of a colour frame: the luma, or one of the
#: camera's own channels (the one in which the filaments stand out best, chosen
#: on the first frame by :func:`geomtrack.view.find_view`).
CHANNELS = ("luma", "red", "green", "blue")


class FrameError(GeomtrackError, ValueError):
    """A frame sequence, or one of its frames, that cannot be read as expected."""


def natural_key(name):
    """Sort key that orders embedded numbers by value: ``f2`` < ``f10``.

    Parameters
    ----------
    name : str

    Returns
    -------
    key : tuple
        Alternating text (lower case) and int parts; ``re.split`` with a
        capturing group always starts with text, so keys compare part by part.
    """
    parts = re.split(r"(\d+)", str(name))
    return tuple(int(p) if i % 2 else p.lower() for i, p in enumerate(parts))


def _grey_args(view):
    """:func:`to_grey`'s keywords for the frames of a measurement's view: its
    ``channel`` and the camera's ``tone`` (a stand-in view without them: linear luma)."""
    return {"channel": getattr(view, "channel", "luma"), "tone": getattr(view, "tone", "linear")}


def to_grey(frame, *, order="RGB", channel="luma", tone="linear"):
    """Convert one frame to grey, keeping its dtype (linear frames).

    Parameters
    ----------
    frame : (H, W) or (H, W, 3) ndarray
        A 2-D frame is returned unchanged (not copied).
    order : {"RGB", "BGR"}, keyword-only
        Channel order of a colour frame.
    channel : {"luma", "red", "green", "blue"}, keyword-only
        What grey is: the luma, or one colour channel (a copy).
    tone : {"linear", "srgb"}, keyword-only
        The camera's tone curve (:mod:`geomtrack.tone`): an sRGB frame is decoded
        to light, channel by channel, before the luma is taken.

    Returns
    -------
    grey : (H, W) ndarray, same dtype as ``frame``; float32 in [0, 1] (light) for "srgb"
        ``0.299 R + 0.587 G + 0.114 B`` (ITU-R BT.601) for the luma. uint8,
        uint16 and float32 go through ``cv2.cvtColor`` (fixed point: within 0.5
        level at 8 bit, 2 levels at 16 bit); other dtypes through numpy, rounded
        for integers.
    """
    if channel not in CHANNELS:
        raise FrameError(f"channel = {channel!r}: expected one of {', '.join(CHANNELS)}")
    if tone != "linear":
        frame = decode(frame, tone)
    frame = np.asarray(frame)
    if frame.ndim == 2:
        return frame
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise FrameError(f"a frame of shape {frame.shape}: expected (H, W) or (H, W, 3)")
    if order not in ("RGB", "BGR"):
        raise FrameError(f"order = {order!r}: expected 'RGB' or 'BGR'")
    if channel != "luma":
        k = CHANNELS.index(channel) - 1
        return np.ascontiguousarray(frame[:, :, k if order == "RGB" else 2 - k])
    if frame.dtype in (np.uint8, np.uint16, np.float32):
        code = cv2.COLOR_RGB2GRAY if order == "RGB" else cv2.COLOR_BGR2GRAY
        return cv2.cvtColor(np.ascontiguousarray(frame), code)
    w = _LUMA_RGB if order == "RGB" else _LUMA_RGB[::-1]
    grey = frame @ w
    if np.issubdtype(frame.dtype, np.integer):
        info = np.iinfo(frame.dtype)
        grey = np.clip(np.rint(grey), info.min, info.max)
    return grey.astype(frame.dtype)


def _normalise_channels(img, order):
    """cv2 / user array -> (H, W) or (H, W, 3) in ``order``; alpha dropped."""
    if img.ndim == 3:
        c = img.shape[2]
        if c == 1:
            img = img[:, :, 0]
        elif c == 2:  # grey + alpha
            img = img[:, :, 0]
        elif c == 4:
            img = img[:, :, :3]
        elif c != 3:
            raise FrameError(f"a frame with {c} channels: expected 1, 3 or 4")
    return img


def _shape_text(shape):
    if len(shape) == 2:
        return f"{shape[0]} x {shape[1]} px (rows x columns)"
    return f"{shape[0]} x {shape[1]} x {shape[2]} (rows x columns x channels)"


class FrameSource:
    """A lazy, indexable sequence of frames.

    Subclasses read from files (folder or glob, multi-page TIFF, video, HDF5)
    or from an array in memory; build one with :func:`open_frames`.

    Attributes
    ----------
    shape : tuple
        ``(H, W)`` or ``(H, W, 3)``, the shape of every frame (that of frame 0).
    dtype : numpy.dtype
        The frames' native dtype.
    spec : str or None
        What :func:`open_frames` takes to reopen the same source (in a worker
        process); None for an in-memory source, whose frames must be sent.

    Notes
    -----
    ``source[i]`` decodes frame ``i`` (negative indices count from the end);
    iteration decodes one frame at a time. A frame that cannot be decoded, or
    whose shape or dtype differs from frame 0's, raises :class:`FrameError`
    naming it.
    """

    spec = None
    _order = "RGB"  # channel order of _read's colour frames

    _cast = None       # the unsigned dtype other integer frames are returned in
    _raw_dtype = None  # the dtype such frames are decoded in

    def __init__(self):
        first = self._checked_read(0, check=False)
        self.shape = first.shape
        self.dtype = first.dtype
        if first.dtype.kind in "iu" and first.dtype not in (np.uint8, np.uint16):
            self._raw_dtype = first.dtype
            self._cast = _depth_of(first, self.name(0))
            self.dtype = np.dtype(self._cast)

    # --- to be provided by subclasses -------------------------------------
    def __len__(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def _read(self, i):  # pragma: no cover - abstract
        """Frame ``i`` as decoded, channels in ``self._order``; FrameError if unreadable."""
        raise NotImplementedError

    def name(self, i):
        """A human name for frame ``i``: its file name, or ``"frame i"``."""
        return f"frame {self._index(i)}"

    def describe(self):  # pragma: no cover - abstract
        """One line saying what the source is, for provenance."""
        raise NotImplementedError

    @property
    def worker_spec(self):
        """What a worker process passes to :func:`open_frames` to read these very frames.

        The :attr:`spec`, except for file sequences, whose exact file list is
        sent so that a folder that gains files during a run cannot shift the
        frames; None for frames in memory.
        """
        return self.spec

    def _sizes(self):
        """Yield (index, (H, W)) for frames whose size is known without decoding."""
        return iter(())

    # --- public -------------------------------------------------------------
    def __getitem__(self, i):
        img = self._checked_read(i)
        if img.ndim == 3 and self._order == "BGR":
            img = np.ascontiguousarray(img[:, :, ::-1])
        return img

    def grey(self, i, *, channel="luma", tone="linear"):
        """Frame ``i`` converted to grey (see :func:`to_grey`), native dtype.

        Parameters
        ----------
        i : int
        channel : {"luma", "red", "green", "blue"}, keyword-only
            See :func:`to_grey`; a grey frame is the same whatever the channel.
        tone : {"linear", "srgb"}, keyword-only
            See :func:`to_grey`.

        Returns
        -------
        grey : (H, W) ndarray
        """
        return to_grey(self._checked_read(i), order=self._order, channel=channel, tone=tone)

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def check_shapes(self):
        """Check that every frame has frame 0's size, before any work.

        Only sizes that can be known cheaply (image file headers, TIFF
        directories) are checked; an unreadable header is left for the frame's
        own read to report.

        Raises
        ------
        FrameError
            Naming the first frame of another size, both sizes and frame 0.
        """
        hw = tuple(self.shape[:2])
        for i, size in self._sizes():
            if tuple(size) != hw:
                raise FrameError(
                    f"{self.name(i)} is {size[0]} x {size[1]} px (rows x columns) but "
                    f"{self.name(0)} is {hw[0]} x {hw[1]} px: every frame of a sequence "
                    "must have the same size")

    def close(self):
        """Release any open file handle (reopened on the next read)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"<{type(self).__name__} {self.describe()}>"

    # --- helpers --------------------------------------------------------
    def _index(self, i):
        n = len(self)
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"frame index must be an integer, not {i!r}")
        j = int(i) + n if i < 0 else int(i)
        if not 0 <= j < n:
            raise IndexError(f"frame index {i} out of range for {n} frames")
        return j

    def _checked_read(self, i, *, check=True):
        j = self._index(i)
        img = _normalise_channels(self._read(j), self._order)
        if not check:
            return img
        dtype = self.dtype if self._cast is None else self._raw_dtype
        if (img.shape != self.shape or img.dtype != dtype):
            raise FrameError(
                f"{self.name(j)} is {_shape_text(img.shape)} {img.dtype} but {self.name(0)} "
                f"is {_shape_text(self.shape)} {dtype}: every frame of a sequence must "
                "have the same size and type")
        if self._cast is not None:
            top = np.iinfo(self._cast).max
            lo, hi = (int(img.min()), int(img.max())) if img.size else (0, 0)
            if lo < 0 or hi > top:
                raise FrameError(
                    f"{self.name(j)} has grey levels {lo} to {hi}, outside the "
                    f"{8 * np.dtype(self._cast).itemsize}-bit range 0..{top} that "
                    f"{self.name(0)}'s levels set for these {self._raw_dtype} frames")
            img = img.astype(self._cast)
        return img


def _depth_of(first, name):
    """uint8 or uint16: the depth that holds frame 0's integer grey levels."""
    lo, hi = (int(first.min()), int(first.max())) if first.size else (0, 0)
    if lo < 0:
        raise FrameError(f"{name} is {first.dtype} with grey levels down to {lo}: expected "
                         "non-negative grey levels (0..255 or 0..65535)")
    if hi > 65535:
        raise FrameError(f"{name} is {first.dtype} with grey levels up to {hi}: expected "
                         "grey levels of at most 16 bit (0..65535)")
    return np.uint8 if hi <= 255 else np.uint16


# --- folder, glob, list of files --------------------------------------------------
class _FileSequence(FrameSource):
    _order = "BGR"

    def __init__(self, paths, *, spec, what):
        self._paths = [str(p) for p in paths]
        self.spec = spec
        self._what = what
        if not self._paths:
            raise FrameError(f"{what}: no frames (no {', '.join(IMAGE_SUFFIXES)} files)")
        super().__init__()

    def __len__(self):
        return len(self._paths)

    @property
    def worker_spec(self):
        return tuple(self._paths)

    def name(self, i):
        j = self._index(i)
        return f"frame {j} ({os.path.basename(self._paths[j])})"

    def describe(self):
        return (f"{self._what}: {len(self)} image files, "
                f"{os.path.basename(self._paths[0])} ... {os.path.basename(self._paths[-1])}, "
                f"{_shape_text(self.shape)} {self.dtype}")

    def _read(self, i):
        path = self._paths[i]
        try:
            data = np.fromfile(path, dtype=np.uint8)
        except OSError as exc:
            raise FrameError(f"cannot read {self.name(i)}: {exc.strerror or exc}") from None
        reason = _truncation(data.tobytes()) if data.size else None
        if reason is not None:
            raise FrameError(f"cannot decode {self.name(i)} at {path}: truncated, {reason}")
        img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
        if img is None:
            raise FrameError(f"cannot decode {self.name(i)} at {path}: not a readable "
                             "image (corrupt or truncated?)")
        size = _size_from(io.BytesIO(data.tobytes()))
        if size is not None and tuple(size) != img.shape[:2]:
            # a decoder that filled in part of the image: its header knows better
            raise FrameError(f"cannot decode {self.name(i)} at {path}: decoded "
                             f"{img.shape[0]} x {img.shape[1]} px but its header says "
                             f"{size[0]} x {size[1]} px (truncated?)")
        return img

    def _sizes(self):
        for i, path in enumerate(self._paths):
            size = image_size(path)
            if size is not None:
                yield i, size


def _folder_files(folder):
    names = []
    for e in os.scandir(folder):
        if e.name.startswith(".") or os.path.splitext(e.name)[1].lower() not in IMAGE_SUFFIXES:
            continue
        path = os.path.join(folder, e.name)
        if e.is_symlink():
            _check_link(path)
        if e.is_file():
            names.append(e.name)
    names.sort(key=natural_key)
    return [os.path.join(folder, n) for n in names]


def _glob_files(pattern):
    paths = []
    for p in _glob.glob(pattern):
        if os.path.islink(p) and os.path.splitext(p)[1].lower() in IMAGE_SUFFIXES:
            _check_link(p)
        if os.path.isfile(p):
            paths.append(p)
    paths.sort(key=natural_key)
    return paths


def _check_link(path):
    """A symbolic link named like a frame must lead to a file: a loop or a dangling
    link would drop a frame silently and shift every later frame's angle."""
    try:
        os.stat(path)
    except OSError as exc:
        what = ("a symbolic link loop" if exc.errno == errno.ELOOP
                else f"a symbolic link that cannot be followed ({exc.strerror})")
        raise FrameError(f"{path} is {what}: remove it or point it at the frame's "
                         "image file") from None


# --- multi-page TIFF ---------------------------------------------------------
class _MultiPageTiff(FrameSource):
    """Pages of a TIFF file as frames.

    ``cv2.imreadmulti(path, k, 1)`` walks the k directories before page k on
    every call, which makes a run over N pages cost O(N^2) directory reads
    (about 0.05 ms each: 100 s over 2,000 pages). Pages that tifffile
    decodes without extra codecs -- uncompressed,
    deflate, packbits; grey or RGB, contiguous -- are therefore read through
    it, from an open file with the directory offsets known: O(1) per page.
    Others (LZW, JPEG, ... without imagecodecs) go through OpenCV.
    """
    _order = "RGB"
    _TIFFFILE_COMPRESSION = (1, 8, 32946, 32773)  # none, deflate, deflate (old), packbits
    _TIFFFILE_PHOTOMETRIC = (1, 2)                # min-is-black, RGB

    def __init__(self, path):
        self._path = str(path)
        self.spec = self._path
        self._tf = None
        n = cv2.imcount(self._path, cv2.IMREAD_UNCHANGED)
        if n <= 0:
            raise FrameError(f"{self._path}: not a TIFF file OpenCV can read")
        self._n = int(n)
        super().__init__()

    def __len__(self):
        return self._n

    def name(self, i):
        return f"page {self._index(i)} of {os.path.basename(self._path)}"

    def describe(self):
        return (f"multi-page TIFF {self._path}: {len(self)} pages, "
                f"{_shape_text(self.shape)} {self.dtype}")

    def _read(self, i):
        img = self._read_tifffile(i)
        if img is not None:
            return img
        try:
            ok, mats = cv2.imreadmulti(self._path, i, 1, flags=cv2.IMREAD_UNCHANGED)
        except cv2.error as exc:
            raise FrameError(f"cannot decode {self.name(i)}: {exc}") from None
        if not ok or not mats:
            raise FrameError(f"cannot decode {self.name(i)} of {self._path}")
        img = mats[0]
        if img.ndim == 3 and img.shape[2] >= 3:  # OpenCV's BGR(A) to RGB
            img = np.ascontiguousarray(img[:, :, 2::-1])
        return img

    def _read_tifffile(self, i):
        """Page i through tifffile, or None when tifffile is missing or cannot decode it."""
        if self._tf is False:
            return None
        try:
            if self._tf is None:
                import tifffile

                self._tf = tifffile.TiffFile(self._path)
                self._tf.pages.cache = False  # keep offsets only: memory flat in N
            if self._n != len(self._tf.pages):
                raise ValueError("page counts differ")
            page = self._tf.pages[i]
            if (int(page.compression) not in self._TIFFFILE_COMPRESSION
                    or int(page.photometric) not in self._TIFFFILE_PHOTOMETRIC
                    or int(page.planarconfig) != 1):
                return None
            return page.asarray()
        except ImportError:
            self._tf = False
            return None
        except Exception:  # noqa: BLE001 - any tifffile trouble: let OpenCV try
            return None

    def _sizes(self):
        try:
            sizes = _tiff_sizes(self._path)
        except (OSError, ValueError, struct.error):
            return
        yield from enumerate(sizes[: self._n])

    def close(self):
        if self._tf:
            self._tf.close()
        self._tf = None

    def __del__(self):  # a source dropped unclosed must not leak its file handle
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_tf"] = None
        return state


# --- video ------------------------------------------------------------------
class _Video(FrameSource):
    """A video through cv2.VideoCapture, read sequentially, seeking when asked out of order.

    The frame count is the container's (CAP_PROP_FRAME_COUNT); a frame past
    the real end of a damaged file raises FrameError when read. A Motion-JPEG
    frame cut short is decoded by FFmpeg as far as it goes, with the rest made
    up, and returned as if whole: for these codecs a second capture reads each
    frame's encoded bytes as they are (CAP_PROP_FORMAT = -1, no decoding) and a
    frame without its end-of-image marker raises FrameError.
    """
    _order = "BGR"
    _MJPEG_FOURCC = ("MJPG", "mjpg", "AVI1", "JPEG", "jpeg", "dmb1", "MJPA", "MJPB")

    def __init__(self, path):
        self._path = str(path)
        self.spec = self._path
        self._cap = self._raw = None
        cap = self._open()
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self._fps = float(cap.get(cv2.CAP_PROP_FPS))
        code = int(cap.get(cv2.CAP_PROP_FOURCC))
        self._mjpeg = code.to_bytes(4, "little").decode("latin-1") in self._MJPEG_FOURCC
        if n <= 0:
            self.close()
            raise FrameError(f"{self._path}: OpenCV reports no frames in this video")
        self._n = n
        super().__init__()

    def _open(self):
        if self._cap is None:
            cap = cv2.VideoCapture(self._path)
            if not cap.isOpened():
                raise FrameError(f"{self._path}: not a video file OpenCV can open")
            self._cap = cap
            self._next = 0
        return self._cap

    def __len__(self):
        return self._n

    @property
    def worker_spec(self):
        # Workers given every other frame would seek on every read, and a seek
        # in an inter-frame codec decodes from the last key frame: the parent
        # reads the video once, in order, and sends the frames instead.
        return None

    def name(self, i):
        return f"frame {self._index(i)} of {os.path.basename(self._path)}"

    def describe(self):
        return (f"video {self._path}: {len(self)} frames at {self._fps:g} frames/s, "
                f"{_shape_text(self.shape)} {self.dtype}")

    def _read(self, i):
        cap = self._open()
        if i != self._next:
            cap.set(cv2.CAP_PROP_POS_FRAMES, i)
        ok, img = cap.read()
        if not ok or img is None:
            self._next = -1  # position unknown: seek next time
            raise FrameError(f"cannot decode {self.name(i)} of {self._path}")
        self._next = i + 1
        reason = self._packet_truncation(i)
        if reason is not None:
            raise FrameError(f"cannot decode {self.name(i)} of {self._path}: truncated, "
                             f"{reason}")
        return img

    def _packet_truncation(self, i):
        """Why Motion-JPEG frame i's encoded bytes are cut short, or None."""
        if not self._mjpeg:
            return None
        if self._raw is not None and i < self._raw_next:
            self._raw.release()  # behind: start again (a packet costs no decoding)
            self._raw = None
        if self._raw is None:
            raw = cv2.VideoCapture(self._path)
            if not raw.isOpened() or not raw.set(cv2.CAP_PROP_FORMAT, -1):
                raw.release()
                self._mjpeg = False  # this backend cannot hand out packets: no check
                return None
            self._raw, self._raw_next = raw, 0
        # FFmpeg's seek in this raw mode lands on another packet than asked (tried
        # with OpenCV 5.1): the packets before i are read and dropped instead
        while self._raw_next <= i:
            ok, packet = self._raw.read()
            if not ok or packet is None:
                self._raw.release()
                self._raw = None
                return None  # the decoded read succeeded: nothing to say against it
            self._raw_next += 1
        return _truncation(np.asarray(packet, np.uint8).tobytes())

    def close(self):
        for name in ("_cap", "_raw"):
            cap = getattr(self, name, None)
            if cap is not None:
                cap.release()
                setattr(self, name, None)

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_cap"] = state["_raw"] = None
        return state


# --- HDF5 -------------------------------------------------------------------
class _HDF5(FrameSource):
    def __init__(self, path, dataset):
        self._path = str(path)
        self._dataset = dataset
        self.spec = f"{self._path}:{dataset}"
        self._file = self._ds = None
        ds = self._open()
        if ds.ndim not in (3, 4) or (ds.ndim == 4 and ds.shape[3] not in (1, 3, 4)):
            shape = ds.shape
            self.close()
            raise FrameError(f"{self.spec} has shape {shape}: expected (frames, height, "
                             "width) or (frames, height, width, 3)")
        self._n = int(ds.shape[0])
        if self._n == 0:
            self.close()
            raise FrameError(f"{self.spec}: no frames (the dataset's first axis is empty)")
        super().__init__()

    def _open(self):
        if self._ds is None:
            import h5py

            try:
                f = h5py.File(self._path, "r")
            except OSError as exc:
                raise FrameError(f"cannot open {self._path} as HDF5: {exc}") from None
            try:
                ds = f[self._dataset]
            except KeyError:
                f.close()
                raise FrameError(f"{self._path} has no dataset {self._dataset!r}") from None
            if not isinstance(ds, h5py.Dataset):
                f.close()
                raise FrameError(f"{self.spec} is a group, not a dataset of frames")
            self._file, self._ds = f, ds
        return self._ds

    def __len__(self):
        return self._n

    def describe(self):
        return (f"HDF5 dataset {self.spec}: {len(self)} frames, "
                f"{_shape_text(self.shape)} {self.dtype}")

    def _read(self, i):
        try:
            return self._open()[i]
        except (OSError, ValueError) as exc:
            raise FrameError(f"cannot read {self.name(i)} of {self.spec}: {exc}") from None

    def close(self):
        if self._file is not None:
            self._file.close()
        self._file = self._ds = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_file"] = state["_ds"] = None
        return state


# --- in memory ----------------------------------------------------------------
class _ArraySource(FrameSource):
    """Frames already in memory: (N, H, W[, 3]) array or a sequence of equal frames."""

    def __init__(self, frames):
        if isinstance(frames, np.ndarray):
            if frames.ndim not in (3, 4):
                raise FrameError(f"an array of frames of shape {frames.shape}: expected "
                                 "(frames, height, width) or (frames, height, width, 3)")
        self._frames = frames
        if len(frames) == 0:
            raise FrameError("an empty array: no frames")
        super().__init__()

    def __len__(self):
        return len(self._frames)

    def describe(self):
        return f"{len(self)} frames in memory, {_shape_text(self.shape)} {self.dtype}"

    def _read(self, i):
        img = np.asarray(self._frames[i])
        if img.ndim not in (2, 3):
            raise FrameError(f"{self.name(i)} has shape {img.shape}: expected 2-D or (H, W, 3)")
        return img


# --- dispatch ----------------------------------------------------------------
_H5_SPEC = re.compile(r"^(?P<file>.+?\.(?:" + "|".join(x[1:] for x in HDF5_SUFFIXES)
                      + r"))(?::(?P<ds>.*))?$", re.IGNORECASE)


def open_frames(spec):
    """Open a frame sequence lazily.

    Parameters
    ----------
    spec : str, path-like, FrameSource, ndarray or sequence of ndarray
        A folder, a glob pattern (``*``, ``?`` or ``[``), a multi-page TIFF, a
        single image, a video file, ``file.h5:/dataset`` (``file.h5`` alone
        means ``file.h5:/frames``), or frames in memory of shape
        (N, H, W[, 3]). A FrameSource is returned as is.

    Returns
    -------
    source : FrameSource

    Raises
    ------
    FrameError
        The spec names nothing readable, or names no frames; the message says
        which and why.
    TypeError
        ``spec`` is none of the types above (a number, None...).
    """
    if isinstance(spec, FrameSource):
        return spec
    if isinstance(spec, np.ndarray) or (isinstance(spec, (list, tuple)) and spec
                                        and isinstance(spec[0], np.ndarray)):
        return _ArraySource(spec)
    if isinstance(spec, (list, tuple)):
        if not spec:
            raise FrameError("an empty list of frames")
        return _FileSequence(spec, spec=None, what=f"list of {len(spec)} files")
    if not isinstance(spec, (str, os.PathLike)):
        raise TypeError(f"frames is a {type(spec).__name__} ({spec!r}): expected a str or "
                        "path-like (folder, glob, TIFF, video, file.h5:/dataset), a "
                        "FrameSource, an ndarray or a sequence of ndarrays")
    text = os.fspath(spec)
    m = _H5_SPEC.match(text)
    if m and os.path.isfile(m["file"]):
        ds = m["ds"] or _DEFAULT_DATASET
        return _HDF5(m["file"], ds if ds.startswith("/") else "/" + ds)
    if os.path.isdir(text):
        return _FileSequence(_folder_files(text), spec=text, what=f"folder {text}")
    if os.path.isfile(text):
        suffix = os.path.splitext(text)[1].lower()
        if suffix in _TIFF_SUFFIXES:
            return _MultiPageTiff(text)
        if suffix in IMAGE_SUFFIXES:
            return _FileSequence([text], spec=text, what=f"image {text}")
        return _Video(text)
    if any(c in text for c in "*?["):
        return _FileSequence(_glob_files(text), spec=text, what=f"glob {text!r}")
    if m:
        raise FrameError(f"frames = {text!r}: HDF5 file {m['file']} does not exist")
    raise FrameError(f"frames = {text!r}: no such folder or file, and not a glob pattern")


# --- image sizes from file headers (for check_shapes, without decoding) ------------
def image_size(path):
    """Size of an image file from its header, without decoding the pixels.

    What :meth:`FrameSource.check_shapes` compares across a folder, cheaply.

    Parameters
    ----------
    path : path-like
        A PNG, BMP, JPEG or TIFF file (the first page of a multi-page TIFF).

    Returns
    -------
    size : (int, int) or None
        (height, width) in pixels; None for another format, a damaged header or
        a file that cannot be read.
    """
    try:
        with open(path, "rb") as f:
            size = _size_from(f)
            if size is not None:
                return size
            f.seek(0)
            if f.read(4) in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
                sizes = _tiff_sizes(path, first_only=True)
                return sizes[0] if sizes else None
    except (OSError, ValueError, struct.error):
        return None
    return None


def _size_from(f):
    """(height, width) from the header of a PNG, BMP or JPEG in the open binary
    file ``f`` (a file or io.BytesIO), or None for another format or a damaged one."""
    try:
        head = f.read(32)
        if head.startswith(b"\x89PNG\r\n\x1a\n") and head[12:16] == b"IHDR":
            w, h = struct.unpack(">II", head[16:24])
            return h, w
        if head[:2] == b"BM" and len(head) >= 26:
            dib = struct.unpack("<I", head[14:18])[0]
            if dib == 12:
                w, h = struct.unpack("<HH", head[18:22])
            else:
                w, h = struct.unpack("<ii", head[18:26])
            return abs(h), abs(w)
        if head[:2] == b"\xff\xd8":
            return _jpeg_size(f)
    except (OSError, ValueError, struct.error):
        return None
    return None


def _truncation(data):
    """Why the encoded image ``data`` (bytes) is cut short, or None if it is whole.

    A JPEG must hold an end-of-image marker FF D9 after its first start-of-scan:
    FF in the entropy-coded data is always followed by 00 or a restart marker, so
    FF D9 cannot occur by chance there, and an EXIF thumbnail's own FF D9 lies
    before the main image's scan. A PNG must hold its IEND chunk. Other formats:
    None (their decoders fail on a short file).
    """
    if data[:2] == b"\xff\xd8":
        sos = _jpeg_scan_start(data)
        if sos is None:
            return "the JPEG ends before its image data"
        if data.find(b"\xff\xd9", sos) < 0:
            return ("the JPEG has no end-of-image marker (FF D9): it ends inside its "
                    "image data")
        return None
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        if data.rfind(b"IEND") < 16:
            return "the PNG has no IEND chunk: it ends inside its image data"
    return None


def _jpeg_scan_start(data):
    """Offset of the first start-of-scan (FF DA) segment's data, or None."""
    k, n = 2, len(data)
    while k + 4 <= n:
        if data[k] != 0xFF:
            return None                  # not at a marker: a damaged header
        marker = data[k + 1]
        if marker == 0xFF:               # fill byte
            k += 1
            continue
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            k += 2
            continue
        length = struct.unpack(">H", data[k + 2:k + 4])[0]
        if marker == 0xDA:
            return k + 2 + length if k + 2 + length <= n else None
        k += 2 + length
    return None


def _jpeg_size(f):
    f.seek(2)
    while True:
        b = f.read(1)
        while b and b != b"\xff":
            b = f.read(1)
        while b == b"\xff":
            b = f.read(1)
        if not b:
            return None
        marker = b[0]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            continue  # markers without a length
        length = struct.unpack(">H", f.read(2))[0]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            _, h, w = struct.unpack(">BHH", f.read(5))
            return h, w
        f.seek(length - 2, 1)


def _tiff_sizes(path, *, first_only=False):
    """(H, W) of every page of a TIFF (classic or BigTIFF), from its directories."""
    sizes = []
    with open(path, "rb") as f:
        head = f.read(16)
        e = "<" if head[:2] == b"II" else ">"
        big = struct.unpack(e + "H", head[2:4])[0] == 43
        if big:
            offset = struct.unpack(e + "Q", head[8:16])[0]
            n_fmt, entry, off_fmt = "Q", 20, "Q"
        else:
            offset = struct.unpack(e + "I", head[4:8])[0]
            n_fmt, entry, off_fmt = "H", 12, "I"
        n_size = struct.calcsize(n_fmt)
        seen = set()
        while offset and offset not in seen:
            seen.add(offset)
            f.seek(offset)
            (count,) = struct.unpack(e + n_fmt, f.read(n_size))
            table = f.read(count * entry)
            tags = {}
            for k in range(count):
                ent = table[k * entry:(k + 1) * entry]
                tag, typ = struct.unpack(e + "HH", ent[:4])
                if tag in (256, 257):
                    value = ent[12:] if big else ent[8:]
                    if typ == 3:
                        tags[tag] = struct.unpack(e + "H", value[:2])[0]
                    elif typ == 4:
                        tags[tag] = struct.unpack(e + "I", value[:4])[0]
                    elif typ == 16:
                        tags[tag] = struct.unpack(e + "Q", value[:8])[0]
            (offset,) = struct.unpack(e + off_fmt, f.read(struct.calcsize(off_fmt)))
            if 256 in tags and 257 in tags:
                sizes.append((tags[257], tags[256]))
            if first_only:
                break
    return sizes
