"""End-to-end baseline: ResNet-18 architecture, GPS encoding, overfitting, determinism, I/O."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from PIL import Image

from meshtwin.baselines import end_to_end as e2e
from meshtwin.baselines.end_to_end import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    E2EConfig,
    E2EModel,
    EndToEndNet,
    ResNet18,
    gps_encoding,
    prepare_images,
    train_end_to_end,
)
from meshtwin.beams import angle_grid_deg

H, W = 32, 48
GRID = angle_grid_deg()
CENTRES_DEG = np.array([-60.0, -35.0, -10.0, 15.0, 40.0, 65.0])


def _num_params(module):
    return sum(p.numel() for p in module.parameters())


def _bumps(centres_deg, width_deg=5.0, scale=1.0):
    d = (GRID[None, :] - np.asarray(centres_deg)[:, None]) / width_deg
    return np.exp(-0.5 * d * d) * np.reshape(scale, (-1, 1))


def _data(n, seed=1):
    rng = np.random.default_rng(seed)
    images = rng.standard_normal((n, 3, H, W)).astype(np.float32)
    centres = np.linspace(-60.0, 60.0, n)
    return images, centres, _bumps(centres, scale=rng.uniform(0.5, 3.0, n))


@pytest.fixture(scope="module")
def overfit():
    """6 random images, distinct targets, one constant azimuth: only the image branch can tell
    the samples apart. 150 full-batch Adam steps."""
    rng = np.random.default_rng(1)
    images = rng.standard_normal((6, 3, H, W)).astype(np.float32)
    targets = _bumps(CENTRES_DEG, scale=rng.uniform(0.5, 3.0, 6))  # not unit peak on purpose
    azimuth = np.zeros(6)
    config = E2EConfig(image_size=(H, W), epochs=150, batch_size=8, seed=0)
    model = train_end_to_end(images, azimuth, targets, config)
    return model, images, azimuth, targets


# --- architecture ---------------------------------------------------------------------------


def test_resnet18_shapes_and_parameter_count():
    torch.manual_seed(0)
    imagenet = ResNet18(num_outputs=1000)
    n = _num_params(imagenet)
    assert abs(n - 11_689_512) <= 0.01 * 11_689_512  # torchvision's resnet18
    net = ResNet18()  # 180 head
    assert _num_params(net) == n - (512 + 1) * 1000 + (512 + 1) * 180
    net.eval()
    with torch.inference_mode():
        assert net(torch.zeros(4, 3, H, W)).shape == (4, 180)
        assert net(torch.zeros(2, 3, 128, 224)).shape == (2, 180)
    # four stages of two basic blocks, 64-128-256-512 channels, BatchNorm throughout
    blocks = [m for m in net.modules() if isinstance(m, e2e.BasicBlock)]
    assert [b.conv2.out_channels for b in blocks] == [64, 64, 128, 128, 256, 256, 512, 512]
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())


def test_end_to_end_net_shapes():
    net = EndToEndNet(image_size=(H, W), hidden=32).eval()
    with torch.inference_mode():
        out = net(torch.zeros(3, 3, H, W), torch.tensor([-30.0, 0.0, 45.0]))
    assert out.shape == (3, 180)
    assert net.head[0].in_features == 360 and net.head[0].out_features == 32
    assert net.head[2].out_features == 180
    with pytest.raises(ValueError, match="images"):
        net(torch.zeros(3, 3, H + 1, W), torch.zeros(3))
    with pytest.raises(ValueError, match="azimuth_deg"):
        net(torch.zeros(3, 3, H, W), torch.zeros(2))


def test_gps_encoding_peaks_at_the_azimuth():
    az = np.array([-90.0, -42.0, 0.0, 17.0, 89.0])
    enc = gps_encoding(az, sigma_deg=2.0)
    assert enc.shape == (5, 180)
    np.testing.assert_array_equal(GRID[np.argmax(enc, axis=1)], az)
    np.testing.assert_allclose(enc.max(axis=1), 1.0)
    j = int(np.flatnonzero(GRID == 17.0)[0])
    np.testing.assert_allclose(enc[3, j + 2], np.exp(-0.5), rtol=1e-12)  # one sigma away
    # off-grid azimuth: the peak is the nearest bin; the torch encoding agrees
    net = EndToEndNet(image_size=(H, W), gps_sigma_deg=3.0)
    enc_t = net.encode_azimuth(torch.tensor([12.3, -70.6])).numpy()
    np.testing.assert_allclose(enc_t, gps_encoding([12.3, -70.6], 3.0), atol=1e-6)
    np.testing.assert_array_equal(GRID[np.argmax(enc_t, axis=1)], [12.0, -71.0])


# --- training -------------------------------------------------------------------------------


def test_overfits_a_handful_of_samples(overfit):
    model, images, azimuth, targets = overfit
    curve = model.loss_curve
    assert len(curve) == 150 and all(np.isfinite(curve))
    assert curve[-1] <= curve[0] / 10
    pred = model.predict(images, azimuth)
    assert pred.shape == (6, 180) and pred.dtype == np.float64
    assert np.all(np.abs(np.argmax(pred, axis=1) - np.argmax(targets, axis=1)) <= 3)
    # trained on unit-peak targets: predicted peaks near 1 whatever the targets' scale
    np.testing.assert_allclose(pred.max(axis=1), 1.0, atol=0.3)
    s = model.summary
    assert s["num_trained"] == 6 and s["num_skipped_nonfinite"] == 0 and s["steps"] == 150
    assert s["final_loss"] == curve[-1]
    assert not model.module.training


def test_same_seed_same_predictions_and_save_load_round_trip(tmp_path):
    images, centres, targets = _data(5)
    config = E2EConfig(image_size=(H, W), epochs=2, batch_size=2, hidden=16, seed=3)
    seen = []
    a = train_end_to_end(images, centres, targets, config, progress=lambda *x: seen.append(x))
    b = train_end_to_end(images, centres, targets, config)
    assert [x[:2] for x in seen] == [(1, 2), (2, 2)]
    assert a.summary["steps"] == 4  # 2 + 2 + 1 -> the lone last sample joins the second batch
    assert a.loss_curve == b.loss_curve
    pa, pb = a.predict(images, centres), b.predict(images, centres)
    np.testing.assert_array_equal(pa, pb)
    # another batch size gives the same predictions up to float32 rounding (torch's CPU kernels
    # may pick another algorithm per batch size)
    np.testing.assert_allclose(a.predict(images, centres, batch_size=2), pa, rtol=1e-5, atol=1e-6)
    c = train_end_to_end(images, centres, targets, E2EConfig(**{**config.to_dict(), "seed": 4}))
    assert not np.array_equal(c.predict(images, centres), pa)

    path = a.save(tmp_path / "sub" / "e2e.pt")
    assert path.is_file() and (tmp_path / "sub" / "e2e.pt.json").is_file()
    assert sorted(p.name for p in path.parent.iterdir()) == ["e2e.pt", "e2e.pt.json"]
    loaded = E2EModel.load(path)
    assert loaded.config == config
    assert loaded.loss_curve == a.loss_curve and loaded.summary == a.summary
    np.testing.assert_array_equal(loaded.predict(images, centres), pa)
    meta = json.loads((tmp_path / "sub" / "e2e.pt.json").read_text())
    assert meta["config"]["image_size"] == [H, W]
    (tmp_path / "sub" / "e2e.pt.json").unlink()
    with pytest.raises(FileNotFoundError, match="metadata"):
        E2EModel.load(path)


def test_non_finite_and_empty_targets_are_skipped():
    images, centres, targets = _data(6)
    targets[1, 10] = np.nan
    targets[2] = 0.0
    centres = centres.copy()
    centres[3] = np.nan
    config = E2EConfig(image_size=(H, W), epochs=1, batch_size=8, hidden=8)
    model = train_end_to_end(images, centres, targets, config)
    s = model.summary
    assert (s["num_samples"], s["num_trained"]) == (6, 3)
    assert s["num_skipped_nonfinite"] == 2 and s["num_skipped_zero_peak"] == 1
    pred = model.predict(images, centres)
    assert np.all(np.isnan(pred[3])) and np.all(np.isfinite(np.delete(pred, 3, axis=0)))
    with pytest.raises(ValueError, match="target_profiles"):
        train_end_to_end(images, centres, np.full_like(targets, np.nan), config)


def test_torch_global_state_is_restored():
    images, centres, targets = _data(2)
    threads = torch.get_num_threads()
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    train_end_to_end(images, centres, targets, E2EConfig(image_size=(H, W), epochs=1, hidden=8))
    np.testing.assert_array_equal(torch.rand(3), expected)
    assert torch.get_num_threads() == threads


# --- inputs ---------------------------------------------------------------------------------


def test_bad_shapes_raise_value_errors_naming_the_argument(overfit):
    model, images, azimuth, targets = overfit
    config = model.config
    with pytest.raises(
        ValueError, match=r"images: expected shape \(N, 3, 32, 48\), got \(6, 3, 48, 32\)"
    ):
        train_end_to_end(images.transpose(0, 1, 3, 2), azimuth, targets, config)
    with pytest.raises(ValueError, match=r"images.*got \(3, 32, 48\)"):
        train_end_to_end(images[0], azimuth, targets, config)
    with pytest.raises(ValueError, match=r"azimuth_deg: expected shape \(6,\), got \(5,\)"):
        train_end_to_end(images, azimuth[:5], targets, config)
    with pytest.raises(
        ValueError, match=r"target_profiles: expected shape \(6, 180\), got \(6, 64\)"
    ):
        train_end_to_end(images, azimuth, targets[:, :64], config)
    with pytest.raises(ValueError, match="images: expected floating-point"):
        train_end_to_end(images.astype(np.uint8), azimuth, targets, config)
    with pytest.raises(ValueError, match="images: contains non-finite"):
        train_end_to_end(np.full_like(images, np.nan), azimuth, targets, config)
    with pytest.raises(ValueError, match="images"):
        model.predict(np.zeros((2, 3, 128, 224), np.float32), np.zeros(2))
    with pytest.raises(ValueError, match="azimuth_deg"):
        model.predict(images, np.zeros((6, 1)))
    with pytest.raises(ValueError, match="batch_size"):
        model.predict(images, azimuth, batch_size=0)
    with pytest.raises(ValueError, match="config"):
        train_end_to_end(images, azimuth, targets, {"epochs": 1})
    for bad in (
        {"image_size": (16, 48)},
        {"image_size": (32,)},
        {"epochs": 0},
        {"learning_rate": -1.0},
        {"gps_sigma_deg": 0.0},
        {"batch_size": 2.5},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            E2EConfig(**bad)
    with pytest.raises(ValueError, match="azimuth_deg"):
        gps_encoding(np.zeros((2, 2)))


def test_config_defaults_and_dict_round_trip():
    c = E2EConfig()
    assert (c.image_size, c.epochs, c.batch_size, c.learning_rate) == ((128, 224), 15, 32, 1e-3)
    assert (c.seed, c.hidden, c.gps_sigma_deg, c.num_threads) == (0, 256, 2.0, 2)
    assert E2EConfig.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    with pytest.raises(ValueError, match="unknown"):
        E2EConfig.from_dict({"epochz": 3})


def test_prepare_images(tmp_path):
    a = np.zeros((20, 30, 3), np.uint8)
    a[..., 0] = 255  # pure red
    Image.fromarray(a).save(tmp_path / "red.png")
    Image.fromarray(np.full((10, 12), 128, np.uint8)).save(tmp_path / "grey.png")  # mode L
    x = prepare_images([tmp_path / "red.png", str(tmp_path / "grey.png")], (H, W))
    assert x.shape == (2, 3, H, W) and x.dtype == np.float32
    mean, std = np.array(IMAGENET_MEAN), np.array(IMAGENET_STD)
    np.testing.assert_allclose(x[0, :, 5, 7], (np.array([1.0, 0.0, 0.0]) - mean) / std, atol=1e-5)
    np.testing.assert_allclose(x[1, :, 0, 0], (128 / 255 - mean) / std, atol=1e-5)
    assert prepare_images([], (H, W)).shape == (0, 3, H, W)
    with pytest.raises(ValueError, match="image_size"):
        prepare_images([tmp_path / "red.png"], (H, 8))
    with pytest.raises(ValueError, match="paths"):
        prepare_images(tmp_path / "red.png", (H, W))


def test_imports_without_torch_and_names_the_extra():
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import meshtwin.baselines.end_to_end as m\n"
        "assert m.gps_encoding([0.0]).shape == (1, 180)\n"
        "try:\n"
        "    m.ResNet18\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "e2e" in out.stdout and "pip install -e .[e2e]" in out.stdout
