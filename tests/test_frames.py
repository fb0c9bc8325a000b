"""Frame sources: every kind docs/scene_format.md lists, grey/colour, 8/16 bit, lazy."""

import pickle
import subprocess
import sys
import tracemalloc
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from geomtrack.frames import FrameError, image_size, natural_key, open_frames, to_grey


def _frames(n, shape=(24, 32), dtype=np.uint8, seed=0):
    """n distinct random frames (RGB when shape has 3 axes)."""
    rng = np.random.default_rng(seed)
    hi = np.iinfo(dtype).max
    return [rng.integers(0, hi, size=shape, endpoint=True).astype(dtype) for _ in range(n)]


def _write_bgr(path, frame):
    img = frame[:, :, ::-1] if frame.ndim == 3 else frame  # cv2 writes BGR
    assert cv2.imwrite(str(path), np.ascontiguousarray(img))


# --- natural sort, folders and globs -------------------------------------------------
def test_natural_key_orders_numbers_by_value():
    names = ["f10.png", "f2.png", "F1.png", "f1b.png", "f100.png", "g.png"]
    assert sorted(names, key=natural_key) == ["F1.png", "f1b.png", "f2.png", "f10.png",
                                              "f100.png", "g.png"]


@pytest.mark.parametrize("suffix,dtype,shape", [
    (".png", np.uint8, (24, 32)), (".png", np.uint16, (24, 32)),
    (".png", np.uint8, (24, 32, 3)), (".tif", np.uint16, (24, 32, 3)),
    (".bmp", np.uint8, (24, 32, 3)), (".tiff", np.uint8, (24, 32))])
def test_folder_is_read_in_natural_order_losslessly(tmp_path, suffix, dtype, shape):
    frames = _frames(12, shape, dtype)
    for i, fr in enumerate(frames):
        _write_bgr(tmp_path / f"img_{i}{suffix}", fr)
    (tmp_path / "notes.txt").write_text("not a frame")
    (tmp_path / ".hidden.png").write_bytes(b"")
    src = open_frames(tmp_path)
    assert len(src) == 12 and src.shape == shape and src.dtype == dtype
    for i, fr in enumerate(src):
        np.testing.assert_array_equal(fr, frames[i])  # RGB order, exact
    assert src.name(10) == f"frame 10 (img_10{suffix})"
    src.check_shapes()


def test_jpeg_folder_keeps_its_size_and_content_roughly(tmp_path):
    y, x = np.mgrid[:40, :60]
    frames = [((x * 4 + k * 10) % 256).astype(np.uint8) for k in range(3)]
    for i, fr in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"{i}.jpg"), fr, [cv2.IMWRITE_JPEG_QUALITY, 95])
    src = open_frames(tmp_path)
    assert src.shape == (40, 60) and src.dtype == np.uint8
    assert np.abs(src[2].astype(int) - frames[2]).mean() < 3
    src.check_shapes()


def test_glob_selects_and_sorts(tmp_path):
    frames = _frames(11)
    for i, fr in enumerate(frames):
        _write_bgr(tmp_path / f"a{i}.png", fr)
        _write_bgr(tmp_path / f"b{i}.png", fr[::-1])
    src = open_frames(str(tmp_path / "a*.png"))
    assert len(src) == 11
    np.testing.assert_array_equal(src[10], frames[10])
    np.testing.assert_array_equal(src[-1], frames[10])
    assert "glob" in src.describe()


def test_a_single_image_is_a_sequence_of_one(tmp_path):
    fr = _frames(1)[0]
    _write_bgr(tmp_path / "one.png", fr)
    src = open_frames(tmp_path / "one.png")
    assert len(src) == 1
    np.testing.assert_array_equal(src[0], fr)


# --- multi-page TIFF, video, HDF5, memory -----------------------------------------------
_TIFF_COMPRESSION = {"lzw": cv2.IMWRITE_TIFF_COMPRESSION_LZW,  # OpenCV's default: via cv2
                     "none": cv2.IMWRITE_TIFF_COMPRESSION_NONE,  # via tifffile
                     "deflate": cv2.IMWRITE_TIFF_COMPRESSION_ADOBE_DEFLATE}


def _write_tiff(path, frames, compression="lzw"):
    assert cv2.imwritemulti(str(path), [f[:, :, ::-1] if f.ndim == 3 else f for f in frames],
                            [cv2.IMWRITE_TIFF_COMPRESSION, _TIFF_COMPRESSION[compression]])


@pytest.mark.parametrize("compression", ["lzw", "none", "deflate"])
@pytest.mark.parametrize("dtype,shape", [(np.uint8, (20, 30)), (np.uint16, (20, 30, 3)),
                                         (np.uint8, (20, 30, 3)), (np.uint16, (20, 30))])
def test_multipage_tiff_pages_are_frames(tmp_path, dtype, shape, compression):
    frames = _frames(9, shape, dtype)
    _write_tiff(tmp_path / "s.tif", frames, compression)
    src = open_frames(tmp_path / "s.tif")
    assert len(src) == 9 and src.shape == shape and src.dtype == dtype
    for i in (0, 8, 4):  # out of order on purpose
        np.testing.assert_array_equal(src[i], frames[i])
    assert src.name(3) == "page 3 of s.tif"
    src.check_shapes()


def test_multipage_tiff_with_a_page_of_another_size_is_refused(tmp_path):
    pages = [np.zeros((20, 30), np.uint8)] * 3 + [np.zeros((22, 30), np.uint8)]
    _write_tiff(tmp_path / "s.tif", pages, "none")
    src = open_frames(tmp_path / "s.tif")
    with pytest.raises(FrameError, match=r"page 3 of s.tif is 22 x 30 px .* page 0 of s.tif"
                                         r" is 20 x 30 px"):
        src.check_shapes()
    with pytest.raises(FrameError, match="22 x 30"):
        src[3]


def test_video_frames_are_read_in_order_and_by_seeking(tmp_path):
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (48, 32))
    assert w.isOpened()
    levels = [20 * k + 10 for k in range(12)]
    for v in levels:
        w.write(np.full((32, 48, 3), v, np.uint8))
    w.release()
    src = open_frames(path)
    assert len(src) == 12 and src.shape == (32, 48, 3)
    got = [float(to_grey(f).mean()) for f in src]
    np.testing.assert_allclose(got, levels, atol=3)  # MJPG is lossy
    assert abs(float(src.grey(7).mean()) - levels[7]) < 3  # seek back
    assert abs(float(src.grey(2).mean()) - levels[2]) < 3
    assert "video" in src.describe() and "12 frames" in src.describe()


@pytest.mark.parametrize("spec_suffix", [":/grp/frames", ":grp/frames"])
def test_hdf5_dataset_spec(tmp_path, spec_suffix):
    frames = np.stack(_frames(7, (16, 20), np.uint16))
    with h5py.File(tmp_path / "s.h5", "w") as f:
        f.create_dataset("grp/frames", data=frames)
    src = open_frames(f"{tmp_path / 's.h5'}{spec_suffix}")
    assert len(src) == 7 and src.shape == (16, 20) and src.dtype == np.uint16
    np.testing.assert_array_equal(src[5], frames[5])
    assert src.spec.endswith("s.h5:/grp/frames")


def test_bare_hdf5_file_means_the_frames_dataset(tmp_path):
    frames = np.stack(_frames(3, (8, 9, 3)))
    with h5py.File(tmp_path / "stack.h5", "w") as f:
        f["frames"] = frames
    src = open_frames(tmp_path / "stack.h5")
    np.testing.assert_array_equal(src[2], frames[2])  # HDF5 colour is taken as RGB


def test_hdf5_errors_name_the_dataset(tmp_path):
    with h5py.File(tmp_path / "s.h5", "w") as f:
        f["flat"] = np.zeros((4, 5))
        f.create_group("g")
        f["none"] = np.zeros((0, 4, 5))
    for ds, msg in (("/nope", "no dataset '/nope'"), ("/g", "is a group"),
                    ("/flat", r"has shape \(4, 5\)"), ("/none", "no frames")):
        with pytest.raises(FrameError, match=msg):
            open_frames(f"{tmp_path / 's.h5'}:{ds}")
    with pytest.raises(FrameError, match="does not exist"):
        open_frames(f"{tmp_path / 'missing.h5'}:/frames")


def test_in_memory_frames():
    frames = np.stack(_frames(4, (6, 7, 3)))
    src = open_frames(frames)
    assert src.spec is None and len(src) == 4
    np.testing.assert_array_equal(src[1], frames[1])


# --- grey conversion ---------------------------------------------------------------
# OpenCV's fixed-point weights: within half a level at 8 bit, within 2 levels of 65535
# (3e-5 of full scale) at 16 bit; float32 to its precision; float64 through numpy.
@pytest.mark.parametrize("dtype,atol", [(np.uint8, 0.51), (np.uint16, 2.0),
                                        (np.float32, 0.02), (np.float64, 1e-9)])
def test_grey_is_bt601_luma(dtype, atol):
    rgb16 = _frames(1, (10, 12, 3), np.uint16, seed=3)[0]
    rgb = (rgb16 // 257).astype(dtype) if dtype == np.uint8 else rgb16.astype(dtype)
    expected = 0.299 * rgb[..., 0] + 0.587 * rgb[..., 1] + 0.114 * rgb[..., 2]
    grey = to_grey(rgb)
    assert grey.dtype == dtype and grey.shape == (10, 12)
    np.testing.assert_allclose(grey.astype(float), expected, rtol=0, atol=atol)
    np.testing.assert_allclose(to_grey(np.ascontiguousarray(rgb[..., ::-1]), order="BGR")
                               .astype(float), grey.astype(float), rtol=0, atol=atol)


def test_source_grey_matches_to_grey_of_the_rgb_frame(tmp_path):
    fr = _frames(1, (10, 12, 3))[0]
    _write_bgr(tmp_path / "a.png", fr)
    src = open_frames(tmp_path)
    np.testing.assert_array_equal(src.grey(0), to_grey(fr))
    grey = _frames(1, (10, 12))[0]
    assert to_grey(grey) is grey


def test_alpha_is_dropped(tmp_path):
    bgra = np.dstack([np.full((5, 6), v, np.uint8) for v in (10, 20, 30, 255)])
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    src = open_frames(tmp_path)
    assert src.shape == (5, 6, 3)
    np.testing.assert_array_equal(src[0][0, 0], [30, 20, 10])


# --- errors --------------------------------------------------------------------------
def test_empty_folder_and_empty_glob_are_errors(tmp_path):
    with pytest.raises(FrameError, match="no frames"):
        open_frames(tmp_path)
    with pytest.raises(FrameError, match="no frames"):
        open_frames(str(tmp_path / "*.png"))


def test_missing_path_is_an_error_naming_it(tmp_path):
    with pytest.raises(FrameError, match="nothere"):
        open_frames(tmp_path / "nothere")


def test_unreadable_frame_names_the_file(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.zeros((8, 8), np.uint8))
    (tmp_path / "f1.png").write_bytes(b"garbage")
    src = open_frames(tmp_path)
    with pytest.raises(FrameError, match=r"frame 1 \(f1.png\)"):
        src[1]
    np.testing.assert_array_equal(src[2], 0)
    src.check_shapes()  # an unreadable header is left to the frame's own read


def test_mixed_sizes_name_both_sizes(tmp_path):
    for i, shape in enumerate([(20, 30), (20, 30), (20, 31)]):
        cv2.imwrite(str(tmp_path / f"f{i}.jpg"), np.zeros(shape, np.uint8))
    src = open_frames(tmp_path)
    with pytest.raises(FrameError, match=r"frame 2 \(f2.jpg\) is 20 x 31 px .*frame 0 "
                                         r"\(f0.jpg\) is 20 x 30 px"):
        src.check_shapes()
    with pytest.raises(FrameError, match="20 x 31"):
        src[2]


@pytest.mark.parametrize("suffix", [".png", ".bmp", ".jpg", ".tif"])
def test_header_sizes_agree_with_decoding(tmp_path, suffix):
    # check_shapes relies on header parsing; a wrong parser would make it useless.
    for shape in ((17, 29), (33, 8, 3)):
        p = tmp_path / f"x{len(shape)}{suffix}"
        cv2.imwrite(str(p), np.zeros(shape, np.uint8))
        assert image_size(p) == cv2.imread(str(p), cv2.IMREAD_UNCHANGED).shape[:2]
    assert image_size(tmp_path / "missing.png") is None
    (tmp_path / "text.png").write_text("not an image")
    assert image_size(tmp_path / "text.png") is None


def test_index_errors():
    src = open_frames(np.zeros((3, 4, 4), np.uint8))
    with pytest.raises(IndexError):
        src[3]
    with pytest.raises(TypeError):
        src[1.0]


# --- laziness and reopening in another process ----------------------------------------
def _peak_iterating(src):
    tracemalloc.start()
    try:
        for i in range(len(src)):
            src.grey(i)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("kind", ["hdf5", "tiff-none", "tiff-lzw"])
def test_reading_is_lazy(tmp_path, kind):
    shape = (100, 200)  # 20 kB a frame
    # 12 MB in all; fewer pages through OpenCV, whose page k costs O(k): 120 pages
    # (2.4 MB) are still 12 times the bound below, and a quarter of 250's time
    n = 120 if kind == "tiff-lzw" else 600
    frame = np.arange(shape[0] * shape[1], dtype=np.uint8).reshape(shape)
    if kind == "hdf5":
        with h5py.File(tmp_path / "s.h5", "w") as f:
            ds = f.create_dataset("frames", (n, *shape), np.uint8, chunks=(1, *shape))
            for i in range(n):
                ds[i] = frame
        spec = f"{tmp_path / 's.h5'}:/frames"
    else:
        _write_tiff(tmp_path / "s.tif", [frame] * n, kind.split("-")[1])
        spec = tmp_path / "s.tif"
    short = _peak_iterating(open_frames(spec))  # the source object is opened untraced
    src = open_frames(spec)
    tracemalloc.start()
    try:
        for i in range(0, 10):
            src.grey(i)
        peak_10 = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert short < 10 * frame.nbytes, short  # all n frames: a few frames' worth at most
    assert short < peak_10 + 5 * frame.nbytes


def test_a_source_is_picklable_and_reopens_from_its_spec_in_another_process(tmp_path):
    frames = np.stack(_frames(5, (6, 7)))
    with h5py.File(tmp_path / "s.h5", "w") as f:
        f["frames"] = frames
    src = open_frames(f"{tmp_path / 's.h5'}:/frames")
    src[0]  # file now open: pickling must drop the handle
    again = pickle.loads(pickle.dumps(src))
    np.testing.assert_array_equal(again[3], frames[3])
    code = (f"from geomtrack.frames import open_frames; s = open_frames({src.spec!r}); "
            "print(int(s[4].sum()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert int(out.stdout) == int(frames[4].sum())


def test_workers_reopen_a_folder_by_its_exact_file_list(tmp_path):
    frames = _frames(3)
    for i, fr in enumerate(frames):
        _write_bgr(tmp_path / f"f{i + 1}.png", fr)
    src = open_frames(tmp_path)
    spec = src.worker_spec
    _write_bgr(tmp_path / "f0.png", frames[2])  # a file that sorts first appears mid-run
    again = open_frames(spec)
    assert len(again) == 3
    for i in range(3):
        np.testing.assert_array_equal(again[i], frames[i])
    assert open_frames(np.stack(frames)).worker_spec is None


def test_an_unreadable_first_frame_is_an_error_naming_it(tmp_path):
    # frame 0 fixes the size and the view of the sequence: without it there is no run
    (tmp_path / "f0.png").write_bytes(b"not a png")
    cv2.imwrite(str(tmp_path / "f1.png"), np.zeros((8, 8), np.uint8))
    with pytest.raises(FrameError, match=r"frame 0 \(f0.png\)"):
        open_frames(tmp_path)


def test_uncompressed_tiff_pages_are_read_directly_not_by_walking_pages(tmp_path, monkeypatch):
    # cv2.imreadmulti(path, k, 1) walks k directories per call: O(N^2) over a run
    frames = _frames(5, (10, 12, 3), np.uint16)
    _write_tiff(tmp_path / "s.tif", frames, "none")
    src = open_frames(tmp_path / "s.tif")

    def refuse(*args, **kwargs):
        raise AssertionError("cv2.imreadmulti called for an uncompressed page")

    monkeypatch.setattr(cv2, "imreadmulti", refuse)
    np.testing.assert_array_equal(src[4], frames[4])
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(src))[3], frames[3])


_FIXTURES = sorted(p.parent for p in
                   (Path(__file__).parent.parent / "fixtures").glob("*/stack.h5"))


@pytest.mark.parametrize("stack", _FIXTURES, ids=[p.name for p in _FIXTURES])
def test_fixture_stacks_open_as_their_scene_says(stack):
    from geomtrack.scene import load_scene

    scene = load_scene(stack / "scene.toml")
    src = open_frames(stack / "stack.h5")
    r = scene.render
    assert len(src) == len(scene.angles_deg())
    assert src.shape[:2] == (r.height_px, r.width_px) or r.height_px is None
    assert src.dtype == (np.uint16 if r.bit_depth == 16 else np.uint8)
    assert src.grey(len(src) - 1).shape == src.shape[:2]


# --- bad inputs: links, integer dtypes, files cut short ------------------------------
@pytest.mark.parametrize("as_glob", [False, True])
@pytest.mark.parametrize("target", ["f2.png", "nowhere.png"])
def test_a_link_loop_or_dangling_link_among_frames_names_its_path(tmp_path, as_glob, target):
    for i in range(2):
        _write_bgr(tmp_path / f"f{i}.png", _frames(1)[0])
    (tmp_path / "f2.png").symlink_to(target)
    spec = str(tmp_path / "*.png") if as_glob else tmp_path
    what = "loop" if target == "f2.png" else "cannot be followed"
    with pytest.raises(FrameError, match=rf"f2\.png is a symbolic link.*{what}"):
        open_frames(spec)
    # a link that leads to a frame is a frame; links not named like frames are ignored
    (tmp_path / "f2.png").unlink()
    (tmp_path / "f2.png").symlink_to(tmp_path / "f0.png")
    (tmp_path / "notes.txt").symlink_to("notes.txt")
    src = open_frames(spec)
    assert len(src) == 3
    np.testing.assert_array_equal(src[2], src[0])


@pytest.mark.parametrize("dtype, top, expect", [
    (dtype, top, expect)
    for dtype in (np.int64, np.int32, np.int16, np.uint32, np.uint64)
    for top, expect in ((255, np.uint8), (4095, np.uint16), (65535, np.uint16))
    if top <= np.iinfo(dtype).max])
def test_integer_frames_of_other_dtypes_keep_their_levels_at_8_or_16_bit(dtype, top, expect):
    rng = np.random.default_rng(1)
    frames = rng.integers(0, top, size=(3, 10, 12), endpoint=True)
    frames[0, 0, 0] = top                       # frame 0 spans the whole range
    src = open_frames(frames.astype(dtype))
    assert src.dtype == expect
    for i in range(3):
        assert src[i].dtype == expect and src.grey(i).dtype == expect
        np.testing.assert_array_equal(src[i], frames[i])   # levels unchanged


def test_integer_frames_out_of_8_or_16_bit_are_errors_naming_the_frame():
    with pytest.raises(FrameError, match=r"frame 0 is int64 with grey levels down to -1"):
        open_frames(np.full((2, 8, 8), -1, np.int64))
    with pytest.raises(FrameError, match=r"frame 0 is int64 .* up to 70000.*16 bit"):
        open_frames(np.full((2, 8, 8), 70000, np.int64))
    frames = np.zeros((3, 8, 8), np.int64)
    frames[0, 0, 0], frames[2, 0, 0] = 200, 300
    src = open_frames(frames)
    np.testing.assert_array_equal(src[1], 0)
    with pytest.raises(FrameError, match=r"frame 2 has grey levels 0 to 300, outside the "
                                         r"8-bit range 0\.\.255"):
        src[2]


def test_int64_frames_are_measured_like_the_same_uint8_frames():
    from geomtrack.segment import as_gray
    rng = np.random.default_rng(2)
    frame = rng.integers(0, 255, size=(1, 16, 16), endpoint=True)
    a, b = open_frames(frame.astype(np.uint8)), open_frames(frame.astype(np.int64))
    # the measurement's own scaling to [0, 1] sees the same image
    np.testing.assert_array_equal(as_gray(a.grey(0)), as_gray(b.grey(0)))
    assert as_gray(b.grey(0)).max() == pytest.approx(frame.max() / 255)


def _encoded(suffix, shape=(40, 56)):
    img = cv2.GaussianBlur(_frames(1, shape)[0], (0, 0), 2)
    ok, buf = cv2.imencode(suffix, img)
    assert ok
    return buf.tobytes()


@pytest.mark.parametrize("suffix, cut", [(".jpg", 2), (".jpg", 1), (".jpg", 300),
                                         (".png", 12), (".png", 40)])
def test_a_frame_file_cut_short_is_unreadable_and_the_others_are_not(tmp_path, suffix, cut):
    data = _encoded(suffix)
    for i in range(3):
        (tmp_path / f"f{i}{suffix}").write_bytes(data if i != 1 else data[:-cut])
    src = open_frames(tmp_path)
    with pytest.raises(FrameError, match=rf"frame 1 \(f1\{suffix}\).*truncated"):
        src[1]
    np.testing.assert_array_equal(src[2], src[0])


def test_a_whole_jpeg_with_trailing_bytes_or_a_thumbnail_is_not_truncated(tmp_path):
    data = _encoded(".jpg")
    thumb = _encoded(".jpg", (8, 8))              # holds an FF D9 of its own
    app1 = b"\xff\xe1" + (len(thumb) + 2).to_bytes(2, "big") + thumb
    (tmp_path / "a.jpg").write_bytes(data[:2] + app1 + data[2:])
    (tmp_path / "b.jpg").write_bytes(data + b"\x00" * 64)
    src = open_frames(tmp_path)
    np.testing.assert_array_equal(src[0], src[1])
    # the same thumbnail in a JPEG whose main image is cut short: its FF D9 does not count
    (tmp_path / "b.jpg").write_bytes(data[:2] + app1 + data[2:-100])
    with pytest.raises(FrameError, match="no end-of-image marker"):
        open_frames(tmp_path)[1]


def test_a_decoded_size_other_than_the_header_is_unreadable(tmp_path, monkeypatch):
    # a decoder that fills in only the rows it could read (older libjpeg builds)
    for i in range(2):
        (tmp_path / f"f{i}.png").write_bytes(_encoded(".png"))
    src = open_frames(tmp_path)
    real = cv2.imdecode
    monkeypatch.setattr(cv2, "imdecode", lambda data, flags: real(data, flags)[:30])
    with pytest.raises(FrameError, match=r"frame 1 .*decoded 30 x 56 px but its header "
                                         r"says 40 x 56 px"):
        src[1]


def test_a_motion_jpeg_frame_cut_short_is_unreadable_and_the_others_are_read(tmp_path):
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    levels = [30 * k + 20 for k in range(6)]
    for v in levels:
        frame = np.full((48, 64, 3), v, np.uint8)
        frame[::7] = 255 - v                    # some detail to encode
        w.write(frame)
    w.release()
    data = bytearray(path.read_bytes())
    eoi = [k for k in range(len(data) - 1) if data[k:k + 2] == b"\xff\xd9"]
    soi = [k for k in range(len(data) - 2) if data[k:k + 3] == b"\xff\xd8\xff"]
    assert len(eoi) == len(soi) == 6
    mid = (soi[3] + eoi[3]) // 2
    data[mid:eoi[3] + 2] = bytes(eoi[3] + 2 - mid)   # frame 3 lost its second half
    path.write_bytes(bytes(data))
    src = open_frames(path)
    for i in (0, 1, 2, 4, 5, 1):                 # in order and by seeking back
        assert abs(float(src.grey(i)[1:7].mean()) - levels[i]) < 4
    with pytest.raises(FrameError, match=r"frame 3 .*truncated.*end-of-image"):
        src[3]
    path.write_bytes(bytes(data[:mid]))          # the file itself cut in frame 3
    src = open_frames(path)
    assert abs(float(src.grey(2)[1:7].mean()) - levels[2]) < 4
    with pytest.raises(FrameError, match=r"frame 3 .*truncated"):
        src[3]
    with pytest.raises(FrameError, match=r"frame 4"):
        src[4]


def test_to_grey_takes_one_channel_or_names_the_bad_one():
    from geomtrack.frames import FrameError, to_grey
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 10, 20, 30
    for ch, v in (("red", 10), ("green", 20), ("blue", 30)):
        assert np.all(to_grey(rgb, channel=ch) == v)
        assert np.all(to_grey(rgb[..., ::-1], order="BGR", channel=ch) == v)
    grey = rgb[..., 0]
    assert to_grey(grey, channel="blue") is grey          # a grey frame is itself
    with pytest.raises(FrameError, match="channel = 'purple'"):
        to_grey(rgb, channel="purple")
