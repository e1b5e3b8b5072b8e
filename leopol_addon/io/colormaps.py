"""Colour maps for the PNG previews as 256-entry uint8 lookup tables (no matplotlib needed).

The tables are matplotlib's maps sampled once and stored here as hex (``tests/test_previews.py``
checks them against matplotlib where it is installed). They were made with::

    x = np.arange(256) / 256 if cyclic else np.linspace(0, 1, 256)
    np.rint(matplotlib.colormaps[name](x)[:, :3] * 255).astype(np.uint8).tobytes().hex()

* ``viridis`` (DOP): perceptually uniform, luminance rising from 0 to 1;
* ``twilight`` (AoP): cyclic; sampled at i/256 so that entry 256 would be entry 0 again —
  :func:`apply_cyclic` maps −90° and +90° (one orientation) to the same colour;
* ``magma``: luminance rising, for intensity-like data where grey is not wanted;
* ``gray``: computed (entry i = (i, i, i)).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

_VIRIDIS_HEX = (
    "44015444025645045745055946075a46085c460a5d460b5e470d60470e61471063471164471365481467481668481769"
    "48186a481a6c481b6d481c6e481d6f481f70482071482173482374482475482576482677482878482979472a7a472c7a"
    "472d7b472e7c472f7d46307e46327e46337f463480453581453781453882443983443a83443b84433d84433e85423f85"
    "4240864241864142874144874045884046883f47883f48893e49893e4a893e4c8a3d4d8a3d4e8a3c4f8a3c508b3b518b"
    "3b528b3a538b3a548c39558c39568c38588c38598c375a8c375b8d365c8d365d8d355e8d355f8d34608d34618d33628d"
    "33638d32648e32658e31668e31678e31688e30698e306a8e2f6b8e2f6c8e2e6d8e2e6e8e2e6f8e2d708e2d718e2c718e"
    "2c728e2c738e2b748e2b758e2a768e2a778e2a788e29798e297a8e297b8e287c8e287d8e277e8e277f8e27808e26818e"
    "26828e26828e25838e25848e25858e24868e24878e23888e23898e238a8d228b8d228c8d228d8d218e8d218f8d21908d"
    "21918c20928c20928c20938c1f948c1f958b1f968b1f978b1f988b1f998a1f9a8a1e9b8a1e9c891e9d891f9e891f9f88"
    "1fa0881fa1881fa1871fa28720a38620a48621a58521a68522a78522a88423a98324aa8325ab8225ac8226ad8127ad81"
    "28ae8029af7f2ab07f2cb17e2db27d2eb37c2fb47c31b57b32b67a34b67935b77937b87838b9773aba763bbb753dbc74"
    "3fbc7340bd7242be7144bf7046c06f48c16e4ac16d4cc26c4ec36b50c46a52c56954c56856c66758c7655ac8645cc863"
    "5ec96260ca6063cb5f65cb5e67cc5c69cd5b6ccd5a6ece5870cf5773d05675d05477d1537ad1517cd2507fd34e81d34d"
    "84d44b86d54989d5488bd6468ed64590d74393d74195d84098d83e9bd93c9dd93ba0da39a2da37a5db36a8db34aadc32"
    "addc30b0dd2fb2dd2db5de2bb8de29bade28bddf26c0df25c2df23c5e021c8e020cae11fcde11dd0e11cd2e21bd5e21a"
    "d8e219dae319dde318dfe318e2e418e5e419e7e419eae51aece51befe51cf1e51df4e61ef6e620f8e621fbe723fde725"
)
_TWILIGHT_HEX = (
    "e2d9e2e1d9e2e0d9e2dfd9e1ded9e1dcd9e0dbd8dfd9d8ded7d7ddd5d6dcd3d6dbd1d5daced3d9ccd2d8c9d1d7c7d0d5"
    "c4ced4c1cdd3beccd2bbcad1b8c9d0b5c7cfb2c6ceafc4cdacc2cca9c1cba6bfcaa3becaa0bcc99dbac89ab8c897b7c7"
    "95b5c792b3c68fb1c68db0c58aaec588acc486aac484a8c481a6c37fa5c37da3c37ba1c2799fc2779dc2769bc17499c1"
    "7297c17195c06f93c06e91c06c8fbf6b8dbf6a8bbf6989be6887be6785be6683bd6580bd647ebc647cbc637abb6278bb"
    "6276ba6173ba6171b9616fb9606db8606ab76068b66066b65f64b55f61b45f5fb35f5db25f5ab15f58b05f55af5e53ae"
    "5e51ad5e4eab5e4caa5e49a95e47a75e45a65d42a45d40a25d3da15d3b9f5c389d5c369b5c34995b31965b2f945a2d92"
    "592a8f59288d58268a572487562284552081541e7e531d7a511b77501a744f19704d176d4c16694a156648156347145f"
    "45135c4313594112564012533e11503d114d3b114a3a114838114537114336114134113f33113d32123b31123a301338"
    "2f14363014373113373312373412383511383611393811393a113a3b113b3d113c3f123d41123d43123e461240481341"
    "4a13424d14434f14445215455415465716475916485c17495f174a61184b64194b67194c691a4d6c1b4e6f1c4e711d4f"
    "741e4f761f4f7920507b21507e22508023508325508526508727508a29508c2a508e2c50902e50922f50943150963350"
    "9835509a37509c39509e3b50a03d50a13f50a34150a54350a64550a84750a94950ab4b50ac4d51ae5051af5251b15452"
    "b25652b35953b55b53b65d54b75f55b86255b96456ba6657bb6958bc6b59bd6e5abe705bbf725dc0755ec1775fc27a61"
    "c27c63c37f64c48166c58468c5866ac6896cc68b6ec78e71c89073c89275c99578c9977bca9a7dca9c80cb9f83cca186"
    "cca389cda68ccda88fceab92cfad96cfaf99d0b29cd1b4a0d1b6a3d2b8a7d3baaad4bdadd5bfb1d6c1b4d7c3b8d8c5bb"
    "d8c7bed9c9c2dacbc5dbccc8dccecbddd0ceddd1d1ded3d3dfd4d6dfd5d8e0d6dae0d7dbe1d8dde1d8dfe2d9e0e2d9e1"
)
_MAGMA_HEX = (
    "00000401000501010601010802010902020b02020d03030f03031204041405041606051806051a07061c08071e090720"
    "0a08220b09240c09260d0a290e0b2b100b2d110c2f120d31130d34140e36150e38160f3b180f3d19103f1a10421c1044"
    "1d11471e114920114b21114e22115024125325125527125829115a2a115c2c115f2d11612f1163311165331067341069"
    "36106b38106c390f6e3b0f703d0f713f0f72400f74420f75440f764510774710784910784a10794c117a4e117b4f127b"
    "51127c52137c54137d56147d57157e59157e5a167e5c167f5d177f5f187f601880621980641a80651a80671b80681c81"
    "6a1c816b1d816d1d816e1e81701f81721f817320817521817621817822817922827b23827c23827e2482802582812581"
    "8326818426818627818827818928818b29818c29818e2a81902a81912b81932b80942c80962c80982d80992d809b2e7f"
    "9c2e7f9e2f7fa02f7fa1307ea3307ea5317ea6317da8327daa337dab337cad347cae347bb0357bb2357bb3367ab5367a"
    "b73779b83779ba3878bc3978bd3977bf3a77c03a76c23b75c43c75c53c74c73d73c83e73ca3e72cc3f71cd4071cf4070"
    "d0416fd2426fd3436ed5446dd6456cd8456cd9466bdb476adc4869de4968df4a68e04c67e24d66e34e65e44f64e55064"
    "e75263e85362e95462ea5661eb5760ec5860ed5a5fee5b5eef5d5ef05f5ef1605df2625df2645cf3655cf4675cf4695c"
    "f56b5cf66c5cf66e5cf7705cf7725cf8745cf8765cf9785df9795df97b5dfa7d5efa7f5efa815ffb835ffb8560fb8761"
    "fc8961fc8a62fc8c63fc8e64fc9065fd9266fd9467fd9668fd9869fd9a6afd9b6bfe9d6cfe9f6dfea16efea36ffea571"
    "fea772fea973feaa74feac76feae77feb078feb27afeb47bfeb67cfeb77efeb97ffebb81febd82febf84fec185fec287"
    "fec488fec68afec88cfeca8dfecc8ffecd90fecf92fed194fed395fed597fed799fed89afdda9cfddc9efddea0fde0a1"
    "fde2a3fde3a5fde5a7fde7a9fde9aafdebacfcecaefceeb0fcf0b2fcf2b4fcf4b6fcf6b8fcf7b9fcf9bbfcfbbdfcfdbf"
)


def _table(hex_rows: tuple[str, ...]) -> NDArray[np.uint8]:
    table = np.frombuffer(bytes.fromhex("".join(hex_rows)), dtype=np.uint8).reshape(256, 3)
    table.setflags(write=False)
    return table


#: name -> (256, 3) uint8 read-only table.
LUTS: dict[str, NDArray[np.uint8]] = {
    "viridis": _table(_VIRIDIS_HEX),
    "twilight": _table(_TWILIGHT_HEX),
    "magma": _table(_MAGMA_HEX),
    "gray": np.repeat(np.arange(256, dtype=np.uint8)[:, None], 3, axis=1),
}
LUTS["gray"].setflags(write=False)
#: The maps whose first and last colours are one (sampled at i/256, see the module docstring).
CYCLIC = frozenset({"twilight"})


def lut(name: str) -> NDArray[np.uint8]:
    """The (256, 3) uint8 table of colour map ``name`` (KeyError names the known ones)."""
    try:
        return LUTS[name]
    except KeyError:
        raise KeyError(f"unknown colour map {name!r} (known: {sorted(LUTS)})") from None


def linear_index(values: ArrayLike, vmin: float, vmax: float) -> NDArray[np.intp]:
    """Table entries of ``values`` on a linear map: vmin → 0, vmax → 255 (rounded), clipped
    outside; NaN → 0 (mask it yourself)."""
    v = np.asarray(values, dtype=np.float32)
    span = float(vmax) - float(vmin)
    scale = np.float32(255.0 / span if span > 0 else 0.0)
    idx = np.atleast_1d((v - np.float32(vmin)) * scale + np.float32(0.5))
    np.clip(idx, 0.0, 255.0, out=idx)  # NaN stays NaN ...
    idx[np.isnan(idx)] = 0.0  # ... and goes to entry 0
    return idx.astype(np.intp).reshape(v.shape)


def cyclic_index(values: ArrayLike, vmin: float, vmax: float) -> NDArray[np.intp]:
    """Table entries of ``values`` on a cyclic map of period vmax − vmin (vmin and vmax give
    entry 0, so one orientation has one colour); NaN → 0 (mask it yourself)."""
    v = np.asarray(values, dtype=np.float64)
    idx = np.atleast_1d(np.floor((v - float(vmin)) * (256.0 / (float(vmax) - float(vmin))) + 0.5))
    idx[np.isnan(idx)] = 0.0
    return np.mod(idx, 256.0).astype(np.intp).reshape(v.shape)


def apply_linear(values: ArrayLike, name: str, vmin: float, vmax: float) -> NDArray[np.uint8]:
    """(..., 3) uint8 colours of ``values`` on linear map ``name`` (:func:`linear_index`)."""
    return lut(name)[linear_index(values, vmin, vmax)]


def apply_cyclic(values: ArrayLike, name: str, vmin: float, vmax: float) -> NDArray[np.uint8]:
    """(..., 3) uint8 colours of ``values`` on cyclic map ``name`` (:func:`cyclic_index`)."""
    return lut(name)[cyclic_index(values, vmin, vmax)]
