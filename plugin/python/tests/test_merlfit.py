"""Tests of the Python module `merlfit` (pytest). Run by ctest against an
installed prefix (tests/install/python_module.sh): MERLTOOL names that prefix's
merltool, whose weights the module's fit must match to float precision."""

import os
import subprocess
import threading

import numpy as np
import pytest

import merlfit

BASIS = "builtin:synth:count=12"
HELD_OUT = "synth-plastic-red-rough"
MERLTOOL = os.environ.get("MERLTOOL", "merltool")


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    """merltool renders the held-out material and fits it: map.exr, est.exr."""
    d = tmp_path_factory.mktemp("job")
    run = lambda *a: subprocess.run([MERLTOOL, "-q", "--basis", BASIS, *a], cwd=d, check=True)
    run("--probe", "builtin:sky", "--resolution", "32", "--render", HELD_OUT, "-o", "map.exr")
    run("--exclude", HELD_OUT, "-i", "map.exr", "--probe", "builtin:sky", "--estimate",
        "-o", "est.exr")
    return d


@pytest.fixture(scope="module")
def fit(job):
    basis = merlfit.Basis(BASIS, exclude=[HELD_OUT])
    sky = merlfit.Probe("builtin:sky")
    est = merlfit.estimate(merlfit.Map(str(job / "map.exr")), sky, basis)
    return basis, sky, est


def test_fit_matches_merltool(job, fit):
    basis, _, est = fit
    tool = merlfit.read_estimate(str(job / "est.exr"))
    assert tool.basis_names == basis.names == est.basis_names
    assert tool.class_name == est.class_name
    assert est.weights.shape == (3, 3 * len(basis))
    np.testing.assert_allclose(est.weights, tool.weights, rtol=1e-6, atol=1e-9)
    assert est.rmse == pytest.approx(tool.rmse, rel=1e-6)
    assert est.rmse < 0.25


def test_oiio_imagebuf_array(job, fit):
    oiio = pytest.importorskip("OpenImageIO")
    basis, sky, est = fit
    pixels = oiio.ImageBuf(str(job / "map.exr")).get_pixels(oiio.FLOAT)
    assert pixels.dtype == np.float32 and pixels.shape == (32, 32, 4)
    before = pixels.copy()
    from_array = merlfit.estimate(merlfit.Map.from_array(pixels, "map.exr"), sky, basis)
    np.testing.assert_array_equal(from_array.weights, est.weights)
    np.testing.assert_array_equal(pixels, before)  # the caller's array is not changed
    # An array of the module goes back into an ImageBuf.
    buf = oiio.ImageBuf(oiio.ImageSpec(32, 32, 4, oiio.FLOAT))
    assert buf.set_pixels(oiio.ROI(0, 32, 0, 32, 0, 1, 0, 4), est.image)
    assert buf.getpixel(16, 16)[3] == 1.0


def test_image_metadata_roundtrip(tmp_path, fit):
    basis, _, est = fit
    path = str(tmp_path / "est.exr")
    merlfit.write_image(path, est.image, estimate=est, lighting=est.probe)
    back = merlfit.read_estimate(path)
    np.testing.assert_array_equal(back.weights, est.weights)
    assert back.metadata["merlfit:basis"] == ",".join(basis.names)
    assert back.metadata["merlfit:probe"] == "builtin:sky"
    assert back.metadata["merlfit:working_space"] == merlfit.working_space()
    assert back.image is None and back.basis is None
    with pytest.raises(merlfit.UsageError, match="basis="):
        merlfit.relight(back, merlfit.Probe("builtin:indoor"))
    relit = merlfit.relight(back, merlfit.Probe("builtin:indoor"), resolution=16, basis=basis)
    assert relit.shape == (16, 16, 4) and np.isfinite(relit).all()
    other = merlfit.Basis(BASIS)
    with pytest.raises(merlfit.InputError):
        merlfit.relight(back, merlfit.Probe("builtin:indoor"), basis=other)
    # Read like every image: a FIFO is named, never waited on; the reader is
    # the one its extension names.
    os.mkfifo(tmp_path / "fifo.exr")
    with pytest.raises(merlfit.InputError, match='"[^"]*fifo.exr": is a FIFO'):
        merlfit.read_estimate(str(tmp_path / "fifo.exr"))
    (tmp_path / "no_extension").write_bytes(open(path, "rb").read())
    with pytest.raises(merlfit.InputError, match="no extension"):
        merlfit.read_estimate(str(tmp_path / "no_extension"))


def test_relight_directional_and_merl(tmp_path, fit):
    basis, sky, est = fit
    again = merlfit.relight(est, sky)
    np.testing.assert_allclose(again[..., :3], est.image[..., :3], rtol=0.05, atol=0.05)
    sun = merlfit.directional(est, [0.5, 1, 1], resolution=24)
    assert sun.shape == (24, 24, 4) and (sun[..., :3] >= 0).all()
    assert sun[..., 3].max() == 1.0 and sun[0, 0, 3] == 0.0
    merl = str(tmp_path / "est.binary")
    counts = merlfit.write_merl(est, merl)
    assert os.path.getsize(merl) == 12 + 3 * 90 * 90 * 180 * 8
    # The signed class solve keeps the mixture >= 0 at the class model's
    # lattice bins; a small share of the bins between them dips below 0.
    assert counts["clamped"] < 0.01 * 3 * 90 * 90 * 180
    # The file renders back to the estimate's own rendering.
    np.testing.assert_allclose(merlfit.render(merl, sky, resolution=32), again, rtol=1e-3, atol=1e-4)
    oiio = pytest.importorskip("OpenImageIO")
    spec = oiio.ImageInput.open(merl).spec()  # the format the module registered
    assert (spec.width, spec.height, spec.nchannels) == (180, 8100, 4)


def test_basis_images(fit):
    basis, sky, _ = fit
    images = merlfit.render_basis_images(basis, sky, merlfit.sphere(16), quality=0)
    assert images.shape == (3 * len(basis), 16, 16, 3) and images.dtype == np.float32
    assert np.isfinite(images).all() and images.max() > 0


def test_errors_carry_merltool_messages(tmp_path, fit):
    basis, sky, _ = fit
    with pytest.raises(merlfit.InputError, match='"no-such-map.exr"') as e:
        merlfit.Map("no-such-map.exr")
    assert e.value.kind == "invalid input"
    with pytest.raises(merlfit.InputError, match="nope"):
        merlfit.Basis(BASIS, exclude=["nope"])
    with pytest.raises(ValueError, match="method=best"):  # UsageError is a ValueError
        merlfit.estimate(merlfit.Map.from_array(np.ones((8, 8, 3), np.float32)), sky, basis,
                         method="best")
    ones = merlfit.Map.from_array(np.ones((8, 8, 3), np.float32))
    with pytest.raises(merlfit.UsageError, match="lambda=0.1 can affect nothing: method=lsq"):
        merlfit.estimate(ones, sky, basis, method="lsq", lambda_=0.1)
    with pytest.raises(merlfit.UsageError, match="lambda=-1 must be >= 0"):
        merlfit.estimate(ones, sky, basis, lambda_=-1)
    with pytest.raises(merlfit.UsageError, match="relative noise of the map"):
        merlfit.estimate(ones, sky, basis, noise=0)
    with pytest.raises(merlfit.NoSignalError, match="no signal"):
        merlfit.Map.from_array(np.zeros((8, 8, 3), np.float32), "black")
    with pytest.raises(merlfit.UsageError):
        merlfit.Probe("builtin:sky", layout="cube")
    with pytest.raises(merlfit.OutputError):
        merlfit.write_image(str(tmp_path / "no" / "dir" / "x.exr"), np.ones((4, 4, 3), np.float32))
    assert not os.path.exists(tmp_path / "no")


def test_threads_and_gil(fit):
    basis, sky, _ = fit
    merlfit.set_threads(1)
    assert merlfit.threads() == 1
    merlfit.set_threads(0)
    assert merlfit.threads() >= 1
    # Heavy work releases the GIL: this thread keeps running meanwhile.
    ticks, done = [0], threading.Event()
    worker = threading.Thread(target=lambda: (
        merlfit.render_basis_images(basis, sky, merlfit.sphere(48), quality=1), done.set()))
    worker.start()
    while not done.is_set():
        ticks[0] += 1
    worker.join()
    assert ticks[0] > 1000


def test_joint_fit_matches_merltool(tmp_path):
    """estimate_joint over two maps under their own probes gives merltool's
    --estimate:joint=1 weights and records both maps."""
    run = lambda *a: subprocess.run([MERLTOOL, "-q", "--basis", BASIS, *a], cwd=tmp_path,
                                    check=True)
    run("--resolution", "32", "--probe", "builtin:sky", "--render", HELD_OUT, "-o", "a.exr",
        "--probe", "builtin:indoor:exposure=-2", "--render", HELD_OUT, "-o", "b.exr")
    run("--exclude", HELD_OUT, "--probe", "builtin:sky", "-i", "a.exr",
        "--probe", "builtin:indoor:exposure=-2", "-i", "b.exr", "--estimate:joint=1",
        "-o", "joint.exr")
    basis = merlfit.Basis(BASIS, exclude=[HELD_OUT])
    views = [(merlfit.Map(str(tmp_path / "a.exr")), merlfit.Probe("builtin:sky")),
             (merlfit.Map(str(tmp_path / "b.exr")), merlfit.Probe("builtin:indoor", exposure=-2))]
    est = merlfit.estimate_joint(views, basis)
    tool = merlfit.read_estimate(str(tmp_path / "joint.exr"))
    np.testing.assert_allclose(est.weights, tool.weights, rtol=1e-6, atol=1e-9)
    assert est.metadata["merlfit:maps"] == 2
    assert est.metadata["merlfit:probes"] == tool.metadata["merlfit:probes"]
    # One view is the single fit.
    one = merlfit.estimate_joint(views[:1], basis)
    np.testing.assert_array_equal(one.weights, merlfit.estimate(*views[0], basis).weights)
    with pytest.raises(merlfit.UsageError):
        merlfit.estimate_joint([], basis)
