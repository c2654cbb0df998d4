"""The networks rgbt-label pre-labels with, in PyTorch, with the authors' state-dict key names so that
their checkpoints load unchanged and a trained model loads back into rgbt-label (src/predict/network/)
and into the authors' own code.

MFNet (Ha et al., IROS 2017): two encoders (RGB [16, 48, 48, 96, 96], thermal [16, 16, 16, 36, 36]
channels) of 3x3 conv + BN + LeakyReLU(0.2) blocks and mini-inception blocks, fused by
concatenation, decoded with nearest x2 upsampling and skip additions. Input N x 4 x H x W (R, G, B, T
in [0, 1]); output class logits at that size (the last block keeps its BN + LeakyReLU, as the authors'
`decode1` does).

PSTNet (Shivakumar et al., ICRA 2020), ../shared/reference/pstnet-architecture.md: the RGB stream
`RGBNet` (a ResNet-18 U-Net; its two fixed upsampling sizes are those of a 360x640 input) and the
fusion stream `FusionNet` (ERFNet-style, fed with the RGB stream's min-max normalised logits, the
thermal channel and the RGB image: 9 channels). Keys as the authors' `pstnet_thermal.py` (the RGB
stream under `rgb_net.`; their DataParallel `module.` prefixes are what rgbt-label strips and adds).
"""

import torch
from torch import nn
import torch.nn.functional as F

MFNET_RGB = (16, 48, 48, 96, 96)
MFNET_THERMAL = (16, 16, 16, 36, 36)


class ConvBnLeakyRelu2d(nn.Module):
    """3x3 conv (padding = dilation) + BN + LeakyReLU(0.2): keys `conv.*`, `bn.*`."""

    def __init__(self, cin: int, cout: int, dilation: int = 1):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, 3, padding=dilation, dilation=dilation)
        self.bn = nn.BatchNorm2d(cout)

    def forward(self, x):
        return F.leaky_relu(self.bn(self.conv(x)), negative_slope=0.2)


class MiniInception(nn.Module):
    """Three stages of a plain and a dilated (2) branch, each half the output channels, concatenated."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        half = cout // 2
        self.conv1_left = ConvBnLeakyRelu2d(cin, half)
        self.conv1_right = ConvBnLeakyRelu2d(cin, half, dilation=2)
        self.conv2_left = ConvBnLeakyRelu2d(cout, half)
        self.conv2_right = ConvBnLeakyRelu2d(cout, half, dilation=2)
        self.conv3_left = ConvBnLeakyRelu2d(cout, half)
        self.conv3_right = ConvBnLeakyRelu2d(cout, half, dilation=2)

    def forward(self, x):
        x = torch.cat((self.conv1_left(x), self.conv1_right(x)), dim=1)
        x = torch.cat((self.conv2_left(x), self.conv2_right(x)), dim=1)
        return torch.cat((self.conv3_left(x), self.conv3_right(x)), dim=1)


class MFNet(nn.Module):
    """MFNet with the authors' module names (`conv1_rgb`, ..., `conv5_inf`, `decode4` ... `decode1`)."""

    def __init__(self, classes: int):
        super().__init__()
        self.classes = classes
        for stream, cin, c in (("rgb", 3, MFNET_RGB), ("inf", 1, MFNET_THERMAL)):
            setattr(self, f"conv1_{stream}", ConvBnLeakyRelu2d(cin, c[0]))
            setattr(self, f"conv2_1_{stream}", ConvBnLeakyRelu2d(c[0], c[1]))
            setattr(self, f"conv2_2_{stream}", ConvBnLeakyRelu2d(c[1], c[1]))
            setattr(self, f"conv3_1_{stream}", ConvBnLeakyRelu2d(c[1], c[2]))
            setattr(self, f"conv3_2_{stream}", ConvBnLeakyRelu2d(c[2], c[2]))
            setattr(self, f"conv4_{stream}", MiniInception(c[2], c[3]))
            setattr(self, f"conv5_{stream}", MiniInception(c[3], c[4]))
        r, t = MFNET_RGB, MFNET_THERMAL
        self.decode4 = ConvBnLeakyRelu2d(r[3] + t[3], r[2] + t[2])
        self.decode3 = ConvBnLeakyRelu2d(r[2] + t[2], r[1] + t[1])
        self.decode2 = ConvBnLeakyRelu2d(r[1] + t[1], r[0] + t[0])
        self.decode1 = ConvBnLeakyRelu2d(r[0] + t[0], classes)

    def _encode(self, x, stream: str):
        layer = lambda name: getattr(self, f"{name}_{stream}")  # noqa: E731
        x = F.max_pool2d(layer("conv1")(x), 2, 2)
        p2 = layer("conv2_2")(layer("conv2_1")(x))
        p3 = layer("conv3_2")(layer("conv3_1")(F.max_pool2d(p2, 2, 2)))
        p4 = layer("conv4")(F.max_pool2d(p3, 2, 2))
        x5 = layer("conv5")(F.max_pool2d(p4, 2, 2))
        return x5, p2, p3, p4

    def forward(self, x):
        a5, a2, a3, a4 = self._encode(x[:, :3], "rgb")
        b5, b2, b3, b4 = self._encode(x[:, 3:4], "inf")
        x = torch.cat((a5, b5), dim=1)
        for decode, skips in ((self.decode4, (a4, b4)), (self.decode3, (a3, b3)), (self.decode2, (a2, b2))):
            x = decode(F.interpolate(x, scale_factor=2, mode="nearest") + torch.cat(skips, dim=1))
        return self.decode1(F.interpolate(x, scale_factor=2, mode="nearest"))

    def last_layers(self):
        """The state-dict prefixes that depend on the class count (re-initialised for another class set)."""
        return ["decode1."]


# PSTNet

def convrelu(i, o, k, p):
    """k x k conv + ReLU, as the authors' `convrelu`."""
    return nn.Sequential(nn.Conv2d(i, o, k, padding=p), nn.ReLU(inplace=True))


class BasicBlock(nn.Module):
    def __init__(self, i, o, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(i, o, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(o)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(o, o, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(o)
        self.downsample = None
        if stride != 1 or i != o:
            self.downsample = nn.Sequential(nn.Conv2d(i, o, 1, stride, bias=False), nn.BatchNorm2d(o))

    def forward(self, x):
        idt = x if self.downsample is None else self.downsample(x)
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return self.relu(y + idt)


class ResNet18(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.layer1 = nn.Sequential(BasicBlock(64, 64, 1), BasicBlock(64, 64, 1))
        self.layer2 = nn.Sequential(BasicBlock(64, 128, 2), BasicBlock(128, 128, 1))
        self.layer3 = nn.Sequential(BasicBlock(128, 256, 2), BasicBlock(256, 256, 1))
        self.layer4 = nn.Sequential(BasicBlock(256, 512, 2), BasicBlock(512, 512, 1))
        self.avgpool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Linear(512, 1000)


class RGBNet(nn.Module):
    def __init__(self, n_class=5):
        super().__init__()
        self.base_model = ResNet18()
        b = self.base_model
        self.layer0 = nn.Sequential(b.conv1, b.bn1, b.relu)
        self.layer0_1x1 = convrelu(64, 64, 1, 0)
        self.layer1 = nn.Sequential(b.maxpool, b.layer1)
        self.layer1_1x1 = convrelu(64, 64, 1, 0)
        self.layer2 = b.layer2
        self.layer2_1x1 = convrelu(128, 128, 1, 0)
        self.layer3 = b.layer3
        self.layer3_1x1 = convrelu(256, 256, 1, 0)
        self.layer4 = b.layer4
        self.layer4_1x1 = convrelu(512, 512, 1, 0)
        self.upsample = nn.Upsample(scale_factor=2, mode="bilinear", align_corners=True)
        self.upsample_360_23 = nn.Upsample(size=[23, 40], mode="bilinear", align_corners=True)
        self.upsample_360_45 = nn.Upsample(size=[45, 80], mode="bilinear", align_corners=True)
        self.conv_up3 = convrelu(256 + 512, 512, 3, 1)
        self.conv_up2 = convrelu(128 + 512, 256, 3, 1)
        self.conv_up1 = convrelu(64 + 256, 256, 3, 1)
        self.conv_up0 = convrelu(64 + 256, 128, 3, 1)
        self.conv_original_size0 = convrelu(3, 64, 3, 1)
        self.conv_original_size1 = convrelu(64, 64, 3, 1)
        self.conv_original_size2 = convrelu(64 + 128, 64, 3, 1)
        self.conv_last = nn.Conv2d(64, n_class, 1)

    def forward(self, x):
        xo = self.conv_original_size1(self.conv_original_size0(x))
        l0 = self.layer0(x)
        l1 = self.layer1(l0)
        l2 = self.layer2(l1)
        l3 = self.layer3(l2)
        l4 = self.layer4(l3)
        u = self.upsample_360_23(self.upsample(self.layer4_1x1(l4)))
        u = self.conv_up3(torch.cat([u, self.layer3_1x1(l3)], 1))
        u = self.upsample_360_45(self.upsample(u))
        u = self.conv_up2(torch.cat([u, self.layer2_1x1(l2)], 1))
        u = self.conv_up1(torch.cat([self.upsample(u), self.layer1_1x1(l1)], 1))
        u = self.conv_up0(torch.cat([self.upsample(u), self.layer0_1x1(l0)], 1))
        u = self.conv_original_size2(torch.cat([self.upsample(u), xo], 1))
        return self.conv_last(u)


class Downsampler(nn.Module):
    def __init__(self, i, o):
        super().__init__()
        self.conv = nn.Conv2d(i, o - i, 3, 2, 1)
        self.pool = nn.MaxPool2d(2, 2)
        self.bn = nn.BatchNorm2d(o, eps=1e-3)

    def forward(self, x):
        return F.relu(self.bn(torch.cat([self.conv(x), self.pool(x)], 1)))


class NonBottleneck1d(nn.Module):
    def __init__(self, c, p, d):
        super().__init__()
        self.conv3x1_1 = nn.Conv2d(c, c, (3, 1), 1, (1, 0))
        self.conv1x3_1 = nn.Conv2d(c, c, (1, 3), 1, (0, 1))
        self.bn1 = nn.BatchNorm2d(c, eps=1e-3)
        self.conv3x1_2 = nn.Conv2d(c, c, (3, 1), 1, (d, 0), dilation=(d, 1))
        self.conv1x3_2 = nn.Conv2d(c, c, (1, 3), 1, (0, d), dilation=(1, d))
        self.bn2 = nn.BatchNorm2d(c, eps=1e-3)
        self.dropout = nn.Dropout2d(p)

    def forward(self, x):
        y = F.relu(self.conv3x1_1(x))
        y = F.relu(self.bn1(self.conv1x3_1(y)))
        y = F.relu(self.conv3x1_2(y))
        y = self.bn2(self.conv1x3_2(y))
        return F.relu(self.dropout(y) + x)


class Upsampler(nn.Module):
    def __init__(self, i, o):
        super().__init__()
        self.conv = nn.Sequential(nn.Upsample(scale_factor=2, mode="bilinear", align_corners=True), nn.Conv2d(i, o, 3, 1, 1))
        self.bn = nn.BatchNorm2d(o, eps=1e-3)

    def forward(self, x):
        return F.relu(self.bn(self.conv(x)))


class FusionNet(nn.Module):
    def __init__(self, n_class=5):
        super().__init__()
        self.rgb_net = RGBNet(n_class)
        self.initial_block_enc = Downsampler(9, 32)
        enc = [Downsampler(32, 64)] + [NonBottleneck1d(64, 0.03, 1) for _ in range(5)] + [Downsampler(64, 128)]
        enc += [NonBottleneck1d(128, 0.3, d) for d in (2, 4, 8, 16, 2, 4, 8, 16)]
        self.layers_enc = nn.ModuleList(enc)
        dec = [Upsampler(128, 64), NonBottleneck1d(64, 0, 1), NonBottleneck1d(64, 0, 1), Upsampler(64, 16)]
        dec += [NonBottleneck1d(16, 0, 1), NonBottleneck1d(16, 0, 1)]
        self.layers_dec = nn.ModuleList(dec)
        self.output_conv = nn.Sequential(
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=True), nn.Conv2d(16, n_class, 3, 1, 1)
        )

    def rgb_features(self, x):
        """What the fusion stream takes from the RGB stream: its logits, min-max normalised per frame."""
        r = self.rgb_net(x[:, 0:3])
        lo = r.amin(dim=(1, 2, 3), keepdim=True)
        hi = r.amax(dim=(1, 2, 3), keepdim=True)
        return (r - lo) / (hi - lo)

    def forward(self, x, r=None):
        """Logits of `x` (R, G, B, thermal); `r`: the RGB stream's normalised logits when they are already
        known (cached while the RGB stream is frozen), else computed here."""
        if r is None:
            r = self.rgb_features(x)
        y = self.initial_block_enc(torch.cat([r, x[:, 3:4], x[:, 0:3]], 1))
        for layer in self.layers_enc:
            y = layer(y)
        for layer in self.layers_dec:
            y = layer(y)
        return self.output_conv(y)
