"""The end-to-end baseline's torch networks: :class:`BasicBlock`, :class:`ResNet18`,
:class:`EndToEndNet`.

This module imports torch at its top: :mod:`meshtwin.baselines.end_to_end` imports it only on
first access to one of these classes (its module ``__getattr__``), so that the baseline imports
without PyTorch. Their public home is :mod:`meshtwin.baselines.end_to_end`: the classes carry that
module as their ``__module__``, so they pickle as ``meshtwin.baselines.end_to_end.<name>``, as they
did when they were defined there.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from meshtwin.baselines._e2e_checks import _check_image_size
from meshtwin.beams.array import angle_grid_deg
from meshtwin.constants import NUM_ANGLE_BINS

__all__ = ["BasicBlock", "EndToEndNet", "ResNet18"]

#: The module the classes report (and pickle) as: their public, torch-free import path.
PUBLIC_MODULE = "meshtwin.baselines.end_to_end"


class BasicBlock(nn.Module):
    """ResNet basic block: two 3x3 convolutions with BatchNorm and an identity shortcut."""

    expansion = 1

    def __init__(self, in_channels: int, channels: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, channels, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(channels)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(channels, channels, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(channels)
        self.downsample = None
        if stride != 1 or in_channels != channels:
            self.downsample = nn.Sequential(
                nn.Conv2d(in_channels, channels, 1, stride, bias=False),
                nn.BatchNorm2d(channels),
            )

    def forward(self, x):
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNet18(nn.Module):
    """ResNet-18 (He et al. 2016), defined here because torchvision is not a dependency.

    7x7/2 stem convolution, BatchNorm, ReLU, 3x3/2 max pooling, four stages of two
    :class:`BasicBlock` each with 64, 128, 256 and 512 channels (stride 2 from the second
    stage on), global average pooling and a fully connected head to ``num_outputs``. With
    ``num_outputs=1000`` it has the 11,689,512 parameters of torchvision's ``resnet18``.

    The weights are **randomly initialised** (Kaiming-normal convolutions, BatchNorm at
    weight 1 and bias 0, the default linear initialisation): no pretrained (ImageNet)
    weights can be downloaded here. Any input of at least 32 x 32 pixels works thanks to the
    global pooling.

    Parameters
    ----------
    num_outputs : int
        Size of the final fully connected layer (180 for the angular profile).
    in_channels : int
        Input channels (3 for RGB).
    """

    def __init__(self, num_outputs: int = NUM_ANGLE_BINS, in_channels: int = 3):
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        layers, c_in = [], 64
        for c, stride in ((64, 1), (128, 2), (256, 2), (512, 2)):
            layers.append(nn.Sequential(BasicBlock(c_in, c, stride), BasicBlock(c, c, 1)))
            c_in = c
        self.layer1, self.layer2, self.layer3, self.layer4 = layers
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Linear(512, num_outputs)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def forward(self, x):
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return self.fc(torch.flatten(self.avgpool(x), 1))


class EndToEndNet(nn.Module):
    """The paper's end-to-end network: (image, UE azimuth) -> angular profile (180,).

    Parameters
    ----------
    image_size : (int, int)
        Input image height and width [px]; :meth:`forward` checks it.
    hidden : int
        Width of the fusion MLP's hidden layer.
    gps_sigma_deg : float
        Standard deviation [deg] of the Gaussian bump that encodes the azimuth.

    ``forward(images (N, 3, H, W), azimuth_deg (N,)) -> (N, 180)``: the predicted profile,
    on the scale of the unit-peak-normalised training targets.
    """

    def __init__(
        self,
        image_size: tuple[int, int] = (128, 224),
        hidden: int = 256,
        gps_sigma_deg: float = 2.0,
    ):
        super().__init__()
        self.image_size = _check_image_size(image_size)
        if int(hidden) < 1:
            raise ValueError(f"hidden: expected a positive integer, got {hidden!r}")
        if not (math.isfinite(gps_sigma_deg) and gps_sigma_deg > 0):
            raise ValueError(f"gps_sigma_deg: expected a positive number, got {gps_sigma_deg!r}")
        self.gps_sigma_deg = float(gps_sigma_deg)
        self.image_branch = ResNet18(NUM_ANGLE_BINS)
        self.gps_branch = nn.Linear(NUM_ANGLE_BINS, NUM_ANGLE_BINS)
        self.head = nn.Sequential(
            nn.Linear(2 * NUM_ANGLE_BINS, int(hidden)),
            nn.ReLU(inplace=True),
            nn.Linear(int(hidden), NUM_ANGLE_BINS),
        )
        grid = torch.as_tensor(angle_grid_deg(), dtype=torch.float32)
        self.register_buffer("grid_deg", grid, persistent=False)

    def encode_azimuth(self, azimuth_deg):
        """Gaussian bump on the angular grid, peak 1 at the azimuth: (N,) -> (N, 180)."""
        d = (self.grid_deg[None, :] - azimuth_deg.to(self.grid_deg.dtype)[:, None]) / (
            self.gps_sigma_deg
        )
        return torch.exp(-0.5 * d * d)

    def forward(self, images, azimuth_deg):
        n = images.shape[0]
        if images.ndim != 4 or tuple(images.shape[1:]) != (3, *self.image_size):
            raise ValueError(
                f"images: expected shape (N, 3, {self.image_size[0]}, {self.image_size[1]}), "
                f"got {tuple(images.shape)}"
            )
        if tuple(azimuth_deg.shape) != (n,):
            raise ValueError(f"azimuth_deg: expected shape ({n},), got {tuple(azimuth_deg.shape)}")
        f_img = self.image_branch(images)
        f_gps = self.gps_branch(self.encode_azimuth(azimuth_deg))
        return self.head(torch.cat([f_img, f_gps], dim=1))


# picklable (and shown) as meshtwin.baselines.end_to_end.<name>, which resolves them lazily
for _cls in (BasicBlock, ResNet18, EndToEndNet):
    _cls.__module__ = PUBLIC_MODULE
del _cls
